"""``corral router``: a Zenoh session in router mode that the other processes connect to.

There is no ``zenohd`` on these machines; an eclipse-zenoh session opened with
``mode = "router"`` and a listen endpoint routes between client sessions just as well.
It holds the liveliness token ``alive/router/0`` of its swarm (if given) and runs until
SIGINT or SIGTERM.

Secure mode (docs/security.md): ``users`` (a dictionary file of ``user:password`` lines)
makes every link authenticate, ``acl`` (a JSON file, the ``access_control`` object of
:func:`corral.acl.access_control`) filters every message by its user, and ``tls_cert`` /
``tls_key`` serve a ``tls/`` listen endpoint (:mod:`net.secure`).
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Optional

import zenoh

from corral import keys
from net.secure import secure_router_config
from net.session import session_config, use_loop_runtime


def main(
    *,
    listen: str,
    swarm: Optional[str] = None,
    ready_stream=sys.stdout,
    users: Optional[str] = None,
    acl: Optional[str] = None,
    tls_cert: Optional[str] = None,
    tls_key: Optional[str] = None,
) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    use_loop_runtime()
    conf = secure_router_config(
        session_config(mode="router", listen=[listen]), users=users, acl=acl, tls_cert=tls_cert, tls_key=tls_key
    )
    with zenoh.open(conf) as session:
        token = session.liveliness().declare_token(keys.alive(swarm, "router", 0)) if swarm else None
        print(f"corral router listening on {listen}", file=ready_stream, flush=True)
        stop.wait()
        if token is not None:
            token.undeclare()
    return 0

"""``corral router``: a Zenoh session in router mode that the other processes connect to.

There is no ``zenohd`` on these machines; an eclipse-zenoh session opened with
``mode = "router"`` and a listen endpoint routes between client sessions just as well.
It holds the liveliness token ``alive/router/<id>`` of its swarm (if given) and runs until
SIGINT or SIGTERM. With ``--connect`` it links to other routers (one per host, each host's
processes its clients): the routers mesh and Zenoh routes between them (docs/machines.md).

Secure mode (docs/security.md): ``users`` (a dictionary file of ``user:password`` lines)
makes every link authenticate, ``acl`` (a JSON file, the ``access_control`` object of
:func:`corral.acl.access_control`) filters every message by its user, and ``tls_cert`` /
``tls_key`` serve a ``tls/`` listen endpoint (:mod:`corral.net.secure`).

Its Zenoh runtime (:data:`ROUTER_RUNTIME`, unless ``ZENOH_RUNTIME`` is set) is the loop
processes' two threads (:data:`corral.net.session.LOOP_RUNTIME`) plus one of its own for
reception. A router forwards inside its reception task, and a forward to a client that
reads slower than the swarm writes (the recorder in a lockstep burst) blocks there until
the client's queue drains; with reception handed over to the thread that also polls the
sockets, that thread stopped polling the very socket that would drain the queue, so the
router stood still until Zenoh closed the client's link after 5 s and the recorder lost
the rest of the run (measured: 4 of 8 lockstep runs of paper-sim over network namespaces,
tests/test_multihost.py; 0 of 10 with reception on its own thread, the same speed
routed on one machine within the noise).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from typing import Optional

import zenoh

from corral import keys
from corral.flags import args as valid
from corral.net.secure import secure_router_config
from corral.net.session import DEFAULT_ENDPOINT, session_config

# The main thread wakes this often, so that a SIGTERM the kernel delivered to one of Zenoh's
# threads gets its Python handler run: an untimed wait is never woken by it (measured: 1 in 6
# routers never saw the SIGTERM of a supervisor's lifeline and were SIGKILLed 2 s later)
SIGNAL_POLL_S = 0.1
ROUTER_RUNTIME = (
    "(rx: (worker_threads: 1), acc: (handover: app), net: (handover: app), "
    "app: (worker_threads: 1), tx: (worker_threads: 1))"
)


def main(
    *,
    listen: str,
    connect: tuple[str, ...] = (),
    ident: int = 0,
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
    os.environ.setdefault("ZENOH_RUNTIME", ROUTER_RUNTIME)  # before the session opens (the docstring says why)
    conf = secure_router_config(
        session_config(mode="router", listen=[listen], connect=connect),
        users=users,
        acl=acl,
        tls_cert=tls_cert,
        tls_key=tls_key,
    )
    with zenoh.open(conf) as session:
        token = session.liveliness().declare_token(keys.alive(swarm, "router", ident)) if swarm else None
        print(f"corral router listening on {listen}", file=ready_stream, flush=True)
        while not stop.wait(SIGNAL_POLL_S):  # (not one untimed wait: see SIGNAL_POLL_S)
            pass
        if token is not None:
            token.undeclare()
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        default=DEFAULT_ENDPOINT,
        type=valid.listen_endpoint,
        metavar="ENDPOINT",
        help=f"default {DEFAULT_ENDPOINT}",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        type=valid.endpoint,
        metavar="ENDPOINT",
        help="another router to link to (repeatable): the routers of several hosts mesh",
    )
    parser.add_argument(
        "--id", type=valid.whole_number, default=0, metavar="N", help="this router's number (0; one per host)"
    )
    parser.add_argument(
        "--swarm", default=None, type=valid.swarm_id, help="hold the liveliness token alive/router/<id> of this swarm"
    )
    s = parser.add_argument_group("secure mode (docs/security.md)")
    s.add_argument(
        "--users",
        default=None,
        type=valid.existing_file,
        metavar="FILE",
        help="user:password lines; every link must log in",
    )
    s.add_argument("--acl", default=None, type=valid.existing_file, metavar="FILE", help="access_control JSON")
    s.add_argument(
        "--tls-cert", default=None, type=valid.existing_file, metavar="FILE", help="certificate, tls/ listen"
    )
    s.add_argument("--tls-key", default=None, type=valid.existing_file, metavar="FILE", help="its private key")


def run(args: argparse.Namespace) -> int:
    def path(value) -> Optional[str]:
        return None if value is None else str(value)

    return main(
        listen=args.listen,
        connect=tuple(args.connect),
        ident=args.id,
        swarm=args.swarm,
        users=path(args.users),
        acl=path(args.acl),
        tls_cert=path(args.tls_cert),
        tls_key=path(args.tls_key),
    )

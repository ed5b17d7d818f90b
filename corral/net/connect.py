"""Opening a process's Zenoh session, or saying in one line why it did not open.

``zenoh.open`` says only ``Unable to connect to any of [Single(tls/127.0.0.1:7447)]!  at
/root/.cargo/git/checkouts/.../orchestrator.rs:447.``, whatever went wrong, and a *peer* whose
router refuses it says nothing at all: Zenoh keeps a peer retrying in the background, so a
peer with a wrong password, or none for a secure router, waited silently for a plant it
could never hear. :func:`open_session` opens the session as ``zenoh.open`` does and raises
:class:`CannotConnect` with one line that names the flag to look at:

- nothing accepts a TCP connection at the endpoint: ``nothing answers at EP (--router): is the
  router running?``;
- a ``tls/`` endpoint whose certificate the client does not trust (a handshake with
  Python's ``ssl`` and the same CA tells): ``--tls-ca``;
- the router accepts connections but not this session: it refused the login of user U
  (``--credentials``: a wrong password, or another run's), or, with no credentials, it asks
  for one (``--credentials`` and ``--tls-ca``);
- any other failure of ``zenoh.open`` (a ``--listen`` port taken): Zenoh's own first line,
  without its Rust source path (:func:`zenoh_message`).

A peer is checked after it opens: if it has linked to no router and no peer within
:data:`LINK_WAIT_S` while something accepts connections at one of its endpoints, that
something refused it (a healthy peer is linked when ``zenoh.open`` returns: 7 ms here, 0.5 s
when refused). A peer whose router is not up yet starts as before and links when the router
comes (start order stays free, as ``docker-compose`` needs). A client fails in ``zenoh.open``
at once (Zenoh's client default: one try, exit on failure). Measured here: a wrong password
or no credentials on a ``tls/`` secure router fail in 0.3-0.4 s as a client and 1.5-1.9 s as a
peer (process start included), against a silent hang before.
"""

from __future__ import annotations

import json
import re
import socket
import threading
import time
from collections.abc import Sequence
from typing import Optional

import zenoh

LINK_WAIT_S = 1.0  # a peer not linked this long after zenoh.open, though its router is there, was refused
PROBE_S = 1.0  # the TCP (and TLS) probe's timeout
POLL_S = 0.05
_RUST_PATH = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")


class CannotConnect(Exception):
    """The session did not open, or opened without the link it needs; the message says why,
    on one line, naming the flag to look at (the command line prints it as it is, exit 1:
    ``one_line``, :func:`corral.commands.cli.main`)."""

    one_line = True


def zenoh_message(exc: BaseException) -> str:
    """The first line of a Zenoh error, without the Rust source path it ends with."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return _RUST_PATH.sub("", text).strip()


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(conf)``, or :class:`CannotConnect` (the module docstring says when and
    what it says)."""
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        raise CannotConnect(why_not(conf, zenoh_message(exc))) from None
    if _get(conf, "mode") == "peer" and _refused_peer(conf, session):
        session.close()
        raise CannotConnect(why_not(conf, "no link"))
    return session


def _refused_peer(conf: zenoh.Config, session: zenoh.Session) -> bool:
    """Whether a peer that opened was refused: no link after :data:`LINK_WAIT_S`, though
    something accepts connections at one of its endpoints (and still no link after that look)."""
    endpoints = _endpoints(conf)
    if not endpoints or _linked(session, LINK_WAIT_S):
        return False
    return any(_accepts(endpoint) for endpoint in endpoints) and not _linked(session, 0.0)


def why_not(conf: zenoh.Config, zenoh_said: str) -> str:
    """Why a session of ``conf`` found no router: the first of its endpoints that answers,
    probed (the module docstring's cases), or ``zenoh_said`` if none is the reason."""
    endpoints = _endpoints(conf)
    user, ca = _get(conf, "transport/auth/usrpwd/user"), _get(conf, "transport/link/tls/root_ca_certificate")
    if not endpoints:
        return f"could not open a Zenoh session: {zenoh_said}"
    answering = [e for e in endpoints if _accepts(e)]
    if not answering:
        if not zenoh_said.startswith("Unable to connect"):
            return f"could not open a Zenoh session: {zenoh_said}"
        where = ", ".join(endpoints)
        return f"nothing answers at {where} (--router): is the router running, on that address and port?"
    endpoint = answering[0]
    if endpoint.startswith("tls/"):
        untrusted = _tls_untrusted(endpoint, ca)
        if untrusted is not None:
            return untrusted
    if user is not None:
        return (
            f"the router at {endpoint} refused the login of {user} (--credentials): a wrong password, or "
            f"another run's credentials (each corral credentials or corral up --secure makes new ones)? "
            f"(--router: is it this swarm's router?)"
        )
    tls = " and --tls-ca FILE" if endpoint.startswith("tls/") else ""
    return (
        f"the router at {endpoint} refused this session: a secure swarm's router asks every process "
        f"for its login (--credentials FILE{tls}; docs/security.md)"
    )


def _get(conf: zenoh.Config, path: str) -> Optional[str]:
    try:
        value = json.loads(conf.get_json(path))
    except (zenoh.ZError, ValueError):
        return None
    return value if isinstance(value, str) else None


def _endpoints(conf: zenoh.Config) -> list[str]:
    try:
        value = json.loads(conf.get_json("connect/endpoints"))
    except (zenoh.ZError, ValueError):
        return []
    if isinstance(value, dict):  # (a mode-dependent list from a --zenoh-config file)
        value = value.get(_get(conf, "mode") or "peer", [])
    return [str(e) for e in value] if isinstance(value, Sequence) and not isinstance(value, str) else []


def _linked(session: zenoh.Session, wait_s: float) -> bool:
    """Whether ``session`` has a router or a peer, waiting up to ``wait_s`` for one."""
    deadline = time.monotonic() + wait_s
    pause = threading.Event()  # (never set: a timed wait between looks)
    while True:
        if list(session.info.routers_zid()) or list(session.info.peers_zid()):
            return True
        if time.monotonic() >= deadline:
            return False
        pause.wait(POLL_S)


def _address(endpoint: str) -> Optional[tuple[str, str, int]]:
    """(protocol, host, port) of a ``tcp/``, ``tls/`` or ``udp/`` endpoint (its ``#``/``?`` parts dropped)."""
    protocol, _, rest = endpoint.partition("/")
    host, _, port = re.split(r"[?#]", rest, maxsplit=1)[0].rpartition(":")
    if not host or not port.isdigit():
        return None
    return protocol, host.strip("[]"), int(port)


def _accepts(endpoint: str) -> bool:
    """Whether something accepts a TCP connection at ``endpoint`` (a ``tcp/`` or ``tls/`` one)."""
    address = _address(endpoint)
    if address is None or address[0] not in ("tcp", "tls"):
        return False
    try:
        with socket.create_connection(address[1:], timeout=PROBE_S):
            return True
    except OSError:
        return False


def _tls_untrusted(endpoint: str, ca: Optional[str]) -> Optional[str]:
    """Why the router's certificate at ``endpoint`` is not trusted with CA file ``ca`` (or the
    system's CAs), or None if the handshake passes (or fails for another reason)."""
    import ssl  # (here: it loads OpenSSL, which nothing on the way of a good session needs)

    _, host, port = _address(endpoint) or ("", "", 0)
    try:
        context = ssl.create_default_context(cafile=ca)
        with (
            socket.create_connection((host, port), timeout=PROBE_S) as raw,
            context.wrap_socket(raw, server_hostname=host),
        ):
            return None
    except ssl.SSLCertVerificationError as exc:
        why = exc.verify_message or "not trusted"
        if ca is not None:
            return f"the router at {endpoint} has a certificate that --tls-ca {ca} does not vouch for ({why})"
        return f"the router at {endpoint} has a certificate this machine does not trust ({why}): give --tls-ca FILE"
    except (OSError, ssl.SSLError, ValueError):
        return None

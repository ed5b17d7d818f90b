"""Who can reach the dashboard: its page edits the swarm, behind a token.

The dashboard binds loopback (127.0.0.1) unless told otherwise; bound anywhere else,
anyone who can reach the page and has its token (:mod:`corral.dashboard.page_token`) can
pause the swarm and change its graph and formation, and the page is plain HTTP: the token
crosses the network in clear. :func:`exposure_warning` is the one line ``corral dashboard``
and ``corral up`` print on stderr then; without a token (loopback only) the page is any
local user's, :func:`no_token_warning`. Pure: it looks at the address as written, it
resolves nothing.
"""

from __future__ import annotations

import ipaddress
from typing import Optional

LOOPBACK_NAMES = ("localhost",)


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``; False for everything else, 0.0.0.0 and
    :: (every interface) and any other name included."""
    if host.rstrip(".").lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str, *, prog: str = "corral dashboard", token: bool = True) -> Optional[str]:
    """The warning for a dashboard bound to ``host``, or None if only this machine reaches
    it; ``token``: whether the page needs one (off loopback it always does)."""
    if is_loopback(host):
        return None
    who = "anyone who can reach its page and has its token" if token else "anyone who can reach its page"
    return (
        f"{prog}: warning: the dashboard binds {host}, not loopback: {who} "
        "can edit the swarm (pause it, change its graph and formation); the page is plain HTTP, "
        "its token crosses the network in clear"
    )


def no_token_warning(flag: str, *, prog: str) -> str:
    """The line printed when the dashboard is told to need no token (``flag``)."""
    return (
        f"{prog}: warning: {flag}: anyone on this machine (any user, any process) can open the "
        "dashboard and edit the swarm or fault its processes"
    )

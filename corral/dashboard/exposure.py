"""Who can reach the dashboard: its page edits the swarm, and it has no login.

The dashboard binds loopback (127.0.0.1) unless told otherwise; bound anywhere else,
anyone who can reach the page can pause the swarm and change its graph and formation.
:func:`exposure_warning` is the one line ``corral dashboard`` and ``corral up`` print on
stderr then. Pure: it looks at the address as written, it resolves nothing.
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


def exposure_warning(host: str, *, prog: str = "corral dashboard") -> Optional[str]:
    """The warning for a dashboard bound to ``host``, or None if only this machine reaches it."""
    if is_loopback(host):
        return None
    return (
        f"{prog}: warning: the dashboard binds {host}, not loopback: anyone who can reach its page "
        "can edit the swarm (pause it, change its graph and formation); it has no login"
    )

"""The asking side of the supervisor's ``fault/link`` queryable: one live link fault as
JSON, the reply decoded. ``corral link`` calls :func:`request_link_fault` on a session of
its own; the dashboard's Faults tab on the dashboard's session, the same request."""

from __future__ import annotations

from typing import Optional

import zenoh

from corral import keys
from corral.codec import json_decoder
from corral.faults.link import LinkFault, LinkReply
from corral.net.edits import ask

# the first fault on an agent's link starts a proxy and restarts the agent behind it: a new
# process, and the old one may take the supervisor's 5 s grace period to stop
TIMEOUT_S = 20.0
_DECODE = json_decoder(LinkReply)


def request_link_fault(
    session: zenoh.Session, swarm: str, fault: LinkFault, *, timeout_s: float = TIMEOUT_S
) -> Optional[LinkReply]:
    """Ask the supervisor of ``swarm`` for ``fault``; its reply, or None if none came."""
    return ask(session, keys.link_fault(swarm), fault, _DECODE, timeout_s)

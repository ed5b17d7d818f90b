"""The asking side of the supervisor's ``fault/process`` queryable: one process fault as
JSON, the reply decoded. ``corral fault`` calls :func:`request_fault` on a session of its
own; a dashboard button calls it on the dashboard's session, the same request."""

from __future__ import annotations

from typing import Optional

import zenoh

from corral import keys
from corral.codec import json_decoder
from corral.messages import ProcessFault, ProcessFaultReply
from corral.net.edits import ask

# a restart is answered once the new process runs, and the old one may take the supervisor's
# 5 s grace period to stop
TIMEOUT_S = 10.0
_DECODE = json_decoder(ProcessFaultReply)


def request_fault(
    session: zenoh.Session, swarm: str, fault: ProcessFault, *, timeout_s: float = TIMEOUT_S
) -> Optional[ProcessFaultReply]:
    """Ask the supervisor of ``swarm`` to inject ``fault``; its reply, or None if none came."""
    return ask(session, keys.process_fault(swarm), fault, _DECODE, timeout_s)

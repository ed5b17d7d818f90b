"""The asking side of the supervisor's ``config/edit`` queryable (``corral edit`` and the
dashboard): one edit request as JSON, the reply decoded."""

from __future__ import annotations

from typing import Optional

import zenoh

from corral import keys
from corral.codec import encode_json, json_decoder
from corral.messages import Edit, EditReply
from net.receive import get

TIMEOUT_S = 5.0
_DECODE = json_decoder(EditReply)


def request_edit(
    session: zenoh.Session, swarm: str, edit: Edit, *, timeout_s: float = TIMEOUT_S
) -> Optional[EditReply]:
    """Send ``edit`` to the supervisor of ``swarm``; its reply, or None if none came."""
    for reply in get(session, keys.edit(swarm), _DECODE, timeout_s=timeout_s, payload=encode_json(edit)):
        return reply
    return None

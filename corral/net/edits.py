"""The asking side of the supervisor's JSON queryables (``config/edit``, ``fault/process``):
one request as JSON, the reply decoded. ``corral edit`` and ``corral fault`` call these on a
session of their own; the dashboard's controls on its session, the same requests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Optional, TypeVar

import msgspec
import zenoh

from corral import keys
from corral.codec import encode_json, json_decoder
from corral.messages import Edit, EditReply
from corral.net.receive import get

TIMEOUT_S = 5.0
R = TypeVar("R")
_DECODE = json_decoder(EditReply)


def ask(session: zenoh.Session, key: str, request: msgspec.Struct, decode: Callable, timeout_s: float) -> Optional[R]:
    """Put ``request`` as JSON to the queryable ``key``; the first decoded reply, or None."""
    for reply in get(session, key, decode, timeout_s=timeout_s, payload=encode_json(request)):
        return reply
    return None


def request_edit(
    session: zenoh.Session, swarm: str, edit: Edit, *, timeout_s: float = TIMEOUT_S
) -> Optional[EditReply]:
    """Send ``edit`` to the supervisor of ``swarm``; its reply, or None if none came."""
    return ask(session, keys.edit(swarm), edit, _DECODE, timeout_s)

"""The asking side of the plant's ``plant/states`` queryable: every UAV's current state,
for a process off the loop (the supervisor before an offset edit, the dashboard once a
frame). Asking costs the plant one reply; subscribing to ``uav/<i>/state`` would cost it a
send of every state to one more receiver.
"""

from __future__ import annotations

from typing import Callable, Optional

import msgspec
import zenoh

from corral import keys
from corral.messages import State, StateSnapshot

_DECODER = msgspec.msgpack.Decoder(StateSnapshot)


def ask_states(session: zenoh.Session, swarm: str, *, timeout_s: float,
               on_malformed: Callable[[], None]) -> Optional[list[State]]:
    """The plant's states of its current tick, in scenario order; None if no answer came
    within ``timeout_s``. An undecodable answer calls ``on_malformed`` and is dropped."""
    for reply in session.get(keys.plant_states(swarm), timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            return _DECODER.decode(reply.ok.payload.to_bytes()).states
        except (msgspec.DecodeError, msgspec.ValidationError):
            on_malformed()
    return None

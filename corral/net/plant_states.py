"""The asking side of the plant's ``plant/states`` queryable: every UAV's current state,
for a process off the loop (the supervisor before an offset edit, the dashboard once a
frame). Asking costs the plant one reply; subscribing to ``uav/<i>/state`` would cost it a
send of every state to one more receiver.
"""

from __future__ import annotations

from typing import Optional

import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import State, StateSnapshot
from corral.net.receive import Counts, get

_DECODE = decoder(StateSnapshot)


def ask_states(session: zenoh.Session, swarm: str, *, timeout_s: float, counts: Counts) -> Optional[list[State]]:
    """The plant's states of its current tick, in scenario order; None if no answer came
    within ``timeout_s``. An undecodable answer is counted in ``counts`` and dropped."""
    for snapshot in get(session, keys.plant_states(swarm), _DECODE, timeout_s=timeout_s, counts=counts):
        return snapshot.states
    return None

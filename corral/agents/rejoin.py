"""Where the reference of an agent that joins a flight under way starts (a restarted agent).

An agent whose first state is later than :data:`JOIN_AFTER_S` joins a flight under way: the supervisor started
it again after its process died (``corral up --restart on-failure``), or it was started by
hand late. Its UAV has been flying on the plant's failsafe, holding the point where its
commands stopped. Its reference p-bar_d starts at the UAV's own p-bar of that first state
(under the offset in force), and psi_d at its yaw when yaw consensus is on (else the
scenario's fixed psi_d), with zero rates, so the first command finds e = 0 and the UAV does
not jump; the scenario's p-bar_d(0) would fly it back to where the run began.

What it does to the consensus point: omega^T p-bar_d, which (3a) conserves, changes at the
rejoin by omega_i (p-bar_i - p-bar_d,i), p-bar_d,i the reference the dead agent last had;
while the agent was away, the others' updates drifted it by -omega_i times the rate agent i
would have had (docs/design.md#process-and-router-faults). After consensus both are small.

In lockstep the plant starts tick 0 only when every agent is listening and re-sends a state
until it is answered, so a first start always takes tick 0 and flies as ``corral sim``.
Pure: no I/O.
"""

from __future__ import annotations

from corral.agents.controller import Controller
from corral.messages import Share

JOIN_AFTER_S = 0.5  # a first state later than this (simulated) is a flight under way


def joins_under_way(first_share: Share) -> bool:
    """Whether the agent whose first share is ``first_share`` joins a flight already under
    way: its first state is later than :data:`JOIN_AFTER_S` (a restarted agent takes a
    second or more to start; a fresh one in realtime may miss the first tick or two, and
    must still take the scenario's reference)."""
    return first_share.t_s > JOIN_AFTER_S


def rejoin(controller: Controller, share: Share) -> None:
    """Start ``controller``'s reference at the UAV's own p-bar and yaw of ``share`` (its
    first share; axes of ``[control.fixed_reference]`` keep their fixed value)."""
    controller.pbar_d = [f if f is not None else p for f, p in zip(controller.fixed, share.pbar)]
    controller.pbar_d_rate = [0.0, 0.0, 0.0]
    if controller.control.yaw_consensus:
        controller.yaw_d = share.yaw_rad
    controller.yaw_d_rate = 0.0

"""The vehicle's watchdog in realtime: which step of its ladder a UAV is flown on.

A real vehicle counts silence, not the age of the state a set-point answers: a Crazyflie's
commander holds the last set-point, levels after 0.5 s without one and stops (corral holds
position after 0.2 s: a tilted set-point held 0.5 s drifted into a wall under link loss); PX4's
offboard mode wants set-points at 2 Hz or more and takes its failsafe (hold, land) past
``COM_OF_LOSS_T``. corral's plant (:class:`corral.plant.clock.PlantClock`) does the same per UAV and
per tick, with the times of the scenario's ``[failsafe]`` table
(:class:`corral.scenario.Failsafe`):

==================  =========================================================================
step                flown while
==================  =========================================================================
``waiting``         no valid command has arrived yet (the first ticks): hold position
``fly``             the newest command arrived within ``fresh_s`` and answers a state at most
                    ``max_age_s`` old; in torque mode also at most ``torque_age_s`` old
``onboard``         torque mode, as ``fly`` but the torque answers a state older than
                    ``torque_age_s``: the onboard attitude controller holds the thrust and
                    attitude set-point the same command carries (the attitude loop cannot
                    close over a link), back to the torque when commands are fresh
``hold-setpoint``   silent for more than ``fresh_s``: the newest command's thrust and attitude
                    set-point, held by the onboard attitude controller
``hold-position``   silent for more than ``hold_position_s``, or the newest command answers a
                    state older than ``max_age_s``: the plant's position hold
                    (:func:`corral.plant.clock.failsafe`)
``land``            silent for more than ``land_s`` (0: never): descend to the box's floor
==================  =========================================================================

A reference (``[control] tracking = "onboard"``, :class:`corral.messages.ReferenceCommand`) is
flown by the vehicle's own part of the law from its newest state, so neither its age nor a short
silence stops it: ``fly`` while the newest arrived within ``reference_horizon_s``, then
``hold-position``, then ``land``.

A step goes back up as soon as a fresh command arrives. Pure: numbers in, a name out.
"""

from __future__ import annotations

from corral.scenario import Failsafe

WAITING = "waiting"
FLY = "fly"
ONBOARD = "onboard"
HOLD_SETPOINT = "hold-setpoint"
HOLD_POSITION = "hold-position"
LAND = "land"
STEPS = (WAITING, FLY, ONBOARD, HOLD_SETPOINT, HOLD_POSITION, LAND)  # top to bottom
FLOWN = (FLY, ONBOARD)  # the law's commands; every other step is a failsafe
SLACK_S = 1e-9  # an age of exactly a bound (a whole number of periods) is within it


def step_of(
    failsafe: Failsafe,
    *,
    silence_s: float | None,
    age_s: float,
    torque: bool,
    has_setpoint: bool,
    reference: bool = False,
) -> str:
    """The step for a UAV whose newest command arrived ``silence_s`` ago (None: none yet) and
    answers a state ``age_s`` older than the one flown now; ``torque``: it is a torque command;
    ``has_setpoint``: it carries an attitude set-point (without one, the steps that hold a
    set-point become a position hold); ``reference``: it is a reference the vehicle tracks
    onboard, from its own newest state (``fly`` for as long as ``reference_horizon_s`` of
    silence, whatever its age: nothing of it closes a loop over the link)."""
    if silence_s is None:
        return WAITING
    if failsafe.land_s > 0.0 and silence_s > failsafe.land_s:
        return LAND
    if reference:
        return HOLD_POSITION if silence_s > failsafe.reference_horizon_s else FLY
    if silence_s > failsafe.hold_position_s:
        return HOLD_POSITION
    if silence_s > failsafe.fresh_s:
        return HOLD_SETPOINT if has_setpoint else HOLD_POSITION
    if age_s > failsafe.max_age_s + SLACK_S:
        return HOLD_POSITION
    if torque and age_s > failsafe.torque_age_s + SLACK_S:
        return ONBOARD if has_setpoint else HOLD_POSITION
    return FLY

"""Before flight: what each UAV's law asks for at the start, against what the vehicle can do.

At t = 0, per UAV i (beta = p - Delta, p-bar = the transform (2) of beta, c = d p-bar / d beta):

- the reference error |beta_d(0) - beta(0)| in beta-space (m);
- the speed the consensus reference (3a) asks for, |p-bar-dot_d / c| with
  p-bar-dot_d = k1 sum_j a_ij (p-bar_j - p-bar_i) (m/s, beta-space);
- per axis, the speed the position loop asks for, v = (p-bar-dot_d - lambda_p e) / c with
  e = p-bar - p-bar_d (the speed at which closing e at rate lambda_p would move the UAV),
  towards the wall it moves to, and the room to that wall;
- the largest speed from which the vehicle, at full capability (:mod:`corral.theory.envelope`),
  stops within that room: sqrt(2 a room).

A UAV *needs the governor* when some axis asks for more than it can brake from before the
wall: the paper's law would then put it through the wall (or flip it trying). The governor
is *expected to act* when some demand is over what it plans with (the cruise speed, the
planned braking).

:func:`verdict_of` says it in one line. Only the governor's scaling of the consensus
reference moves the consensus point (docs/theory.md, "The governor"), so a consensus that
asks :data:`MOVES_AT_CRUISE` times the cruise speed or more is not called feasible: the
point will move, by the shift an ideal-plant run measures
(:mod:`corral.sim.governor_shift`) where one is given. Pure: no I/O.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from corral.metrics import CONSENSUS_SPREAD_M
from corral.offsets import offset_at
from corral.scenario import Scenario
from corral.theory.envelope import Envelope, envelope
from corral.theory.prediction import initial_reference
from corral.transform import beta_of, c_of, pbar_of
from corral.vehicle import vehicle_params

AXES = "xyz"
# A consensus asking this many times the cruise speed: the governor holds that UAV's
# reference to a third of it or less while the others run faster, and the point moves
# (measured, ideal plant and MuJoCo alike: swarm-12-weighted asks up to 3.8x and lands
# 0.37 m away; paper-sim asks 1.0x and lands 1 mm away).
MOVES_AT_CRUISE = 3.0
# A measured shift at least this large is a moved point: the radius the summary calls
# consensus (a smaller one is inside the swarm's own spread at consensus), m.
MOVES_M = CONSENSUS_SPREAD_M


class AxisDemand(NamedTuple):
    axis: str  # "x", "y", "z"
    speed_m_s: float  # what the loop asks for along the axis, signed (beta-space)
    wall: Optional[str]  # "upper", "lower" (the wall it moves towards), None: unbounded axis
    room_m: Optional[float]  # distance of beta to that wall
    brake_from_m_s: Optional[float]  # full capability: the largest speed it stops from within room_m
    planned_m_s: float  # what the governor lets the loop ask for along the axis


class Demand(NamedTuple):
    uav_id: int
    reference_error_m: float
    consensus_speed_m_s: float
    axes: tuple[AxisDemand, AxisDemand, AxisDemand]
    needs_governor: bool
    governor_acts: bool


def full_brake_m_s2(env: Envelope, axis: int, towards_upper: bool) -> float:
    """The vehicle's full deceleration along ``axis`` (the envelope, without the margin)."""
    if axis < 2:
        return env.horizontal_m_s2
    return env.down_m_s2 if towards_upper else env.up_m_s2


def initial_demands(scenario: Scenario) -> tuple[Envelope, list[Demand]]:
    """The envelope of the scenario's vehicle, and every UAV's demand at t = 0."""
    env = envelope(vehicle_params(scenario.vehicle), scenario.control)
    bounds = scenario.box.bounds
    betas = {}
    for u in scenario.uav:
        delta = offset_at(u.offset, 0.0).value
        betas[u.id] = tuple(u.position[k] - delta[k] for k in range(3))
    pbars = {uid: tuple(pbar_of(b[k], bounds[k]) for k in range(3)) for uid, b in betas.items()}
    frozen = [scenario.control.fixed_reference.axis(k) is not None for k in range(3)]
    demands = []
    for u in scenario.uav:
        beta, pbar = betas[u.id], pbars[u.id]
        gains = scenario.gains_of(u)
        ref = initial_reference(scenario, u)
        rate = [0.0, 0.0, 0.0]
        for e in scenario.edge:
            if e.to == u.id:
                for k in range(3):
                    rate[k] += gains.k1 * e.weight * (pbars[e.from_][k] - pbar[k])
        rate = [0.0 if frozen[k] else rate[k] for k in range(3)]
        c = [c_of(beta[k], bounds[k]) for k in range(3)]
        beta_d = [beta_of(ref[k], bounds[k]) for k in range(3)]
        axes = []
        needs = acts = False
        consensus = math.sqrt(sum((rate[k] / c[k]) ** 2 for k in range(3)))
        if consensus > env.cruise_speed_m_s:
            acts = True
        for k in range(3):
            speed = (rate[k] - gains.lambda_p * (pbar[k] - ref[k])) / c[k]
            planned = env.cruise_speed_m_s
            wall = room = brake_from = None
            if bounds[k] is not None and speed != 0.0:
                upper = speed > 0.0
                wall = "upper" if upper else "lower"
                room = bounds[k][1] - beta[k] if upper else beta[k] - bounds[k][0]
                brake_from = math.sqrt(2.0 * full_brake_m_s2(env, k, upper) * room)
                planned = min(planned, math.sqrt(2.0 * env.brake_m_s2(k, upper) * room))
                needs = needs or abs(speed) > brake_from
            acts = acts or abs(speed) > planned
            axes.append(AxisDemand(AXES[k], speed, wall, room, brake_from, planned))
        error = math.dist(beta, beta_d)
        demands.append(Demand(u.id, error, consensus, tuple(axes), needs, acts))  # type: ignore[arg-type]
    return env, demands


def warnings_of(scenario: Scenario, demands: list[Demand]) -> list[str]:
    """One warning per UAV that needs the governor, naming the axis, the wall and the numbers."""
    out = []
    on = scenario.control.governor == "on"
    for d in demands:
        if not d.needs_governor:
            continue
        worst = max(
            (a for a in d.axes if a.brake_from_m_s is not None), key=lambda a: abs(a.speed_m_s) - a.brake_from_m_s
        )
        then = (
            "the governor will hold it to what the vehicle can brake from"
            if on
            else 'with governor = "off" expect it to leave the box'
        )
        out.append(
            f"UAV {d.uav_id}: the law asks about {abs(worst.speed_m_s):.1f} m/s towards the {worst.wall} "
            f"{worst.axis} wall in the first second (reference error {d.reference_error_m:.2f} m, consensus "
            f"{d.consensus_speed_m_s:.1f} m/s); this vehicle can brake from at most {worst.brake_from_m_s:.1f} m/s "
            f"within {worst.room_m:.2f} m of it: {then}"
        )
    return out


def _uav_list(ids: list[int]) -> str:
    return ("UAV " if len(ids) == 1 else "UAVs ") + ", ".join(str(i) for i in ids)


def verdict_of(scenario: Scenario, env: Envelope, demands: list[Demand], shift_m: Optional[float] = None) -> str:
    """The check's verdict, one line. ``shift_m``: how far an ideal-plant run lands from the
    predicted point (None: not measured; then a consensus of :data:`MOVES_AT_CRUISE` times
    the cruise or more says the point will move)."""
    needs = [d.uav_id for d in demands if d.needs_governor]
    if scenario.control.governor != "on":
        if needs:
            return f'infeasible with governor = "off": UAVs {needs} ask for more than they can brake from'
        return "feasible: every demand at the start is within what the vehicle can brake from"
    cruise = env.cruise_speed_m_s
    fast = [d for d in demands if d.consensus_speed_m_s >= MOVES_AT_CRUISE * cruise]
    moves = shift_m >= MOVES_M if shift_m is not None else bool(fast)
    if needs:
        head = f"needs the governor (UAVs {needs}); it is on"
    elif moves:
        head = "the point will move"
    elif fast:
        head = "feasible with the governor"
    else:
        head = "feasible: every demand at the start is within what the vehicle can brake from"
    parts = []
    if fast:
        top = max(d.consensus_speed_m_s for d in fast)
        parts.append(
            f"the consensus of {_uav_list([d.uav_id for d in fast])} asks up to {top:.1f} m/s, "
            f"{top / cruise:.1f}x the {cruise:.1f} m/s cruise the governor holds it to"
        )
    if shift_m is not None:
        parts.append(f"an ideal-plant run lands {shift_m:.3f} m from the predicted point")
        if scenario.resilience.f > 0:  # the prediction is the paper's law's; W-MSR's trimming moves the point
            parts.append(
                f"with [resilience] f = {scenario.resilience.f} the trimming moves it too "
                "(the omega prediction is the paper's law's, docs/theory.md#resilient-consensus)"
            )
    elif fast:
        parts.append("how far it moves: corral check without --no-shift")
    if not parts:
        return head
    return head + (": " if head in ("the point will move", "feasible with the governor") else "; ") + "; ".join(parts)

"""Before flight: where the governor lands the consensus point, from a short ideal-plant run.

The prediction (:mod:`corral.theory.prediction`) is exact only while no UAV's consensus reference
is scaled: the governor's shaping (1.) multiplies each UAV's (3a) by its own factor, and
omega^T p-bar_d moves while the factors differ (docs/theory.md, "The governor"). How far
it moves depends on the flight, so :func:`estimate` flies it: the lockstep loop of
``corral sim`` (:class:`corral.sim.runner.LockstepSim`) on the ideal plant, the same
law, governor and protocol as every run, deterministic up to floating point.

It stops early where the answer is already exact: once the spread of beta is below the
consensus radius (:data:`corral.metrics.CONSENSUS_SPREAD_M`) and no reference has been
scaled for :data:`QUIET_S`, omega^T p-bar_d is conserved from then on (nothing else moves
it: Euler's update of (3a) conserves it to rounding), so the landed point is its inverse
transform now (``"invariant"``). Where the invariant does not hold (edge faults, a dead
band) it flies the scenario's whole duration and takes the mean beta at its end, as
``corral sim --plant ideal`` reports it (``"mean"``). Without a spanning tree there is no
point to move and nothing is flown. Pure computation (the wall clock only to say how
long it took).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple, Optional

from corral.metrics import CONSENSUS_SPREAD_M
from corral.scenario import Scenario
from corral.theory.prediction import consensus_beta, predicted_consensus_beta

Vec3 = tuple[float, float, float]
# No reference scaled for this long (and the swarm at consensus): the governor is done with (3a).
QUIET_S = 1.0
METHODS = ("invariant", "mean")


class Shift(NamedTuple):
    """What the ideal-plant run found (distances in beta-space, m)."""

    predicted_beta_m: Vec3  # omega^T p-bar_d(0), inverse-transformed: the prediction
    landed_beta_m: Vec3  # where the run's consensus lands
    shift_m: float  # |landed - predicted|
    method: str  # "invariant" (exact from the run's end on) or "mean" (mean beta at the end)
    flown_s: float  # simulated time the run took, s
    wall_s: float  # its wall time, s
    spread_m: float  # spread of beta when it stopped
    consensus: bool  # whether the spread was below CONSENSUS_SPREAD_M then
    shaped_until_s: Optional[float]  # the last time some reference was scaled (None: never)
    violations: int  # ticks with some beta outside the box, as the sim counts them
    flipped: list[int]  # UAVs that tilted past 90 degrees


def invariant_holds(scenario: Scenario) -> bool:
    """Whether omega^T p-bar_d is conserved once the governor stops scaling references (no
    edge faults, no dead band; a fixed reference axis has zero rate and conserves it too)."""
    return not scenario.fault and scenario.control.dead_band_m == 0.0


def estimate(scenario: Scenario) -> Optional[Shift]:
    """Fly ``scenario`` on the ideal plant in lockstep (module docstring); None without a
    spanning tree (no consensus point)."""
    from corral.sim.runner import LockstepSim  # (the runner loads the plant: only when asked)

    predicted = predicted_consensus_beta(scenario)
    if predicted is None:
        return None
    period_s = scenario.control_period_s
    n_ticks = round(scenario.duration_s / period_s)
    quiet_ticks = math.ceil(QUIET_S / period_s)
    early = invariant_holds(scenario)
    sim = LockstepSim(scenario, plant="ideal")
    shaped, shaped_at = 0, -1
    wall0 = time.perf_counter()
    tick = 0
    for tick in range(n_ticks + 1):
        states = sim.observe()
        now = sum(c.reference_shaped_ticks for c in sim.references)
        if now != shaped:
            shaped, shaped_at = now, tick - 1  # (counted while computing the last tick's commands)
        if tick == n_ticks:
            break
        if early and sim.metrics.final_spread_m < CONSENSUS_SPREAD_M and tick - shaped_at > quiet_ticks:
            break
        sim.tick(tick, states)
        sim.step()
    wall_s = time.perf_counter() - wall0
    metrics = sim.metrics
    if early:  # omega^T p-bar_d now, as the prediction takes it at the start
        now = consensus_beta(scenario, [c.pbar_d for c in sim.references])
        assert now is not None, "the spanning tree the prediction needed"
        landed = tuple(now)
    else:
        landed = metrics.final_mean_beta_m
    pred = tuple(predicted)
    return Shift(
        predicted_beta_m=pred,  # type: ignore[arg-type]
        landed_beta_m=landed,  # type: ignore[arg-type]
        shift_m=math.dist(landed, pred),
        method=METHODS[0] if early else METHODS[1],
        flown_s=tick * period_s,
        wall_s=wall_s,
        spread_m=metrics.final_spread_m,
        consensus=metrics.final_spread_m < CONSENSUS_SPREAD_M,
        shaped_until_s=None if shaped_at < 0 else shaped_at * period_s,
        violations=metrics.violations,
        flipped=[uid for k, uid in enumerate(scenario.ids) if metrics.flipped(k)],
    )

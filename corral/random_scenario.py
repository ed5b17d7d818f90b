"""Random scenarios of the class a new user writes, flown on the vehicle corral ships.

``scenario_text(seed)`` draws, from its seed: 3-8 UAVs; a random digraph with a directed
spanning tree (a random tree plus extra edges), weights 0.3-2.5; per-UAV k1 0.3-2; an
asymmetric box (x, y, z all bounded, 2-8 m wide, the floor at z = 0); explicit references
anywhere inside the box; 30 % of the UAVs starting within 3 % of a wall (of the box's
width on that axis), the others anywhere inside; yaw within +-1 rad; no offsets; the
default vehicle (Crazyflie 2.x) and rates (100 Hz control, 2 ms physics).

``duration_s(scenario)`` is long enough for the slowest consensus mode (rate bound r) to
decay by e^-6, plus 4 s of tracking, plus the time to travel, at the governor's cruise
speed, four times the largest distance of a UAV's initial beta from the predicted
consensus point (while the governor bounds the speeds the swarm closes in slower than
that, and the linear rate bound does not describe it: measured, runs given twice that
distance were still converging), capped at ``MAX_DURATION_S``; ``long_enough`` says
whether the cap left it so (otherwise judge the box only).
"""

from __future__ import annotations

import math

import numpy as np

from corral import graph as g
from corral.scenario import Scenario
from corral.theory.envelope import envelope
from corral.theory.prediction import predicted_consensus_beta, scenario_graph
from corral.transform import pbar_of
from corral.vehicle import vehicle_params

MAX_DURATION_S = 40.0
NEAR_WALL_FRACTION = 0.3  # of the UAVs
NEAR_WALL_WIDTH = 0.03  # of the box's width on the wall's axis


def random_digraph(
    rng: np.random.Generator, ids: list[int], order: list[int], *, weights: tuple[float, float]
) -> dict[tuple[int, int], float]:
    """{(j, i): a_ij}: a random spanning tree rooted at ``order[0]`` (each UAV in ``order``
    hears one before it), plus up to n + 1 random extra edges; weights uniform in ``weights``."""
    low, high = weights
    edges: dict[tuple[int, int], float] = {}
    for k in range(1, len(order)):
        edges[(order[int(rng.integers(0, k))], order[k])] = float(rng.uniform(low, high))
    for _ in range(int(rng.integers(0, len(ids) + 2))):
        j, i = (int(x) for x in rng.choice(ids, 2, replace=False))
        edges[(j, i)] = float(rng.uniform(low, high))
    return edges


def scenario_text(seed: int) -> str:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    ids = list(range(1, n + 1))
    order = [int(x) for x in rng.permutation(ids)]
    edges = random_digraph(rng, ids, order, weights=(0.3, 2.5))
    box = {}
    for axis in "xyz":
        lower = 0.0 if axis == "z" else float(rng.uniform(-5.0, -1.0))
        box[axis] = (lower, lower + float(rng.uniform(2.0, 8.0)))
    lines = [f'name = "vehicle-class-{seed}"', "[box]"]
    lines += [f"{axis} = [{lo!r}, {hi!r}]" for axis, (lo, hi) in box.items()]

    def anywhere(axis: str, inset: float) -> float:
        lo, hi = box[axis]
        return float(rng.uniform(lo + inset * (hi - lo), hi - inset * (hi - lo)))

    for uid in ids:
        start = [anywhere(a, 0.03) for a in "xyz"]
        if rng.random() < NEAR_WALL_FRACTION:  # within 3 % of one wall
            k = int(rng.integers(0, 3))
            lo, hi = box["xyz"[k]]
            gap = float(rng.uniform(0.2, 1.0)) * NEAR_WALL_WIDTH * (hi - lo)
            start[k] = lo + gap if rng.random() < 0.5 else hi - gap
        start[2] = max(start[2], 0.05)  # not inside the floor
        reference = [pbar_of(anywhere(a, 0.01), box[a]) for a in "xyz"]
        lines += [
            "[[uav]]",
            f"id = {uid}",
            f"position = {start!r}",
            f"attitude = [0.0, 0.0, {float(rng.uniform(-1.0, 1.0))!r}]",
            f"reference = {reference!r}",
            f"gains = {{ k1 = {float(rng.uniform(0.3, 2.0))!r} }}",
        ]
    for (j, i), w in edges.items():
        lines += ["[[edge]]", f"from = {j}", f"to = {i}", f"weight = {w!r}"]
    return "\n".join(lines) + "\n"


def rate_bound(scenario: Scenario) -> float:
    return g.rate_bound(scenario_graph(scenario), [scenario.gains_of(u).k1 for u in scenario.uav])


def needed_duration_s(scenario: Scenario) -> float:
    cruise = envelope(vehicle_params(scenario.vehicle), scenario.control).cruise_speed_m_s
    point = predicted_consensus_beta(scenario)
    farthest = max(math.dist(u.position, point) for u in scenario.uav)  # no offsets in this class
    return 6.0 / rate_bound(scenario) + 4.0 + 4.0 * farthest / cruise


def duration_s(scenario: Scenario) -> float:
    return min(needed_duration_s(scenario), MAX_DURATION_S)


def long_enough(scenario: Scenario) -> bool:
    return needed_duration_s(scenario) <= MAX_DURATION_S

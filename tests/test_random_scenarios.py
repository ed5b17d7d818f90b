"""200 random scenarios on the ideal plant: never a violation, consensus when long enough.

Each scenario is drawn from its seed: a random digraph with a directed spanning tree
(a random tree plus extra edges), random weights and k1, a random box (x and y bounded or
not, z always), random offsets (none, constant or a slow circle), initial betas and
references inside the box, small random yaws. The run lasts until the slowest consensus
mode (rate bound r) has decayed by e^-6 plus 4 s of tracking, capped at 14 s; when the
cap cuts a run short only the box is checked.

This sweep checks the paper's law against its theory, not the vehicle: Theorem 1 assumes
unbounded inputs, so it flies ``governor = "off"`` (the law literally) on a vehicle with
thrust to spare (3 N per motor, thrust/weight 45) and a tilt limit of 80 deg. The vehicle
corral ships, with the governor, is swept in tests/test_governor.py (60 scenarios of the
new-user class on MuJoCo) and bench/vehicle_sweep.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from corral import graph as g
from corral.random_scenario import random_digraph
from corral.scenario import Scenario, decode
from corral.sim.runner import run
from corral.transform import pbar_of

N_SCENARIOS = 200
MAX_DURATION_S = 14.0


def needed_duration_s(rate_per_s: float) -> float:
    return 6.0 / rate_per_s + 4.0


def random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    ids = [int(x) for x in rng.permutation(np.arange(1, n + 1))]
    edges = random_digraph(rng, ids, ids, weights=(0.5, 2.0))
    box = {}
    for axis in "xyz":
        if axis == "z" or rng.random() < 0.7:
            lower = 0.0 if axis == "z" else float(rng.uniform(-5.0, -1.0))
            box[axis] = (lower, lower + float(rng.uniform(2.0, 7.0)))
    lines = [
        f'name = "random-{seed}"',
        "[clock]",
        "physics_dt_s = 0.004",
        "control_rate_hz = 250.0",
        "[vehicle]",
        "max_thrust_per_motor_n = 3.0",
        "[control]",
        "max_tilt_deg = 80.0",
        'governor = "off"',
        "[box]",
    ]
    lines += [f"{axis} = [{lo!r}, {hi!r}]" for axis, (lo, hi) in box.items()]

    def inside(axis: str) -> float:
        if axis not in box:
            return float(rng.uniform(-2.0, 2.0))
        lo, hi = box[axis]
        return float(rng.uniform(lo + 0.15 * (hi - lo), hi - 0.15 * (hi - lo)))

    for uid in sorted(ids):
        beta = [inside(a) for a in "xyz"]
        ref_beta = [inside(a) for a in "xyz"]
        ref = [pbar_of(b, box.get(a)) for a, b in zip("xyz", ref_beta)]
        kind = rng.choice(["none", "constant", "circle"])
        delta0 = [0.0, 0.0, 0.0]
        offset = ""
        if kind == "constant":
            delta0 = [float(x) for x in rng.uniform(-1.0, 1.0, 3)]
            offset = f'offset = {{ kind = "constant", value = {delta0!r} }}'
        elif kind == "circle":
            radius, rate, phase = (
                float(rng.uniform(0.1, 1.0)),
                float(rng.uniform(-0.3, 0.3)),
                float(rng.uniform(0, 2 * math.pi)),
            )
            delta0 = [radius * math.cos(phase), radius * math.sin(phase), 0.0]
            offset = f'offset = {{ kind = "circle", radius = {radius!r}, rate = {rate!r}, phase = {phase!r} }}'
        position = [b + d for b, d in zip(beta, delta0)]
        lines += [
            "[[uav]]",
            f"id = {uid}",
            f"position = {position!r}",
            f"attitude = [0.0, 0.0, {float(rng.uniform(-0.5, 0.5))!r}]",
            f"reference = {ref!r}",
            f"gains = {{ k1 = {float(rng.uniform(0.5, 1.5))!r} }}",
        ]
        if offset:
            lines.append(offset)
    for (j, i), w in edges.items():
        lines += ["[[edge]]", f"from = {j}", f"to = {i}", f"weight = {w!r}"]
    return decode("\n".join(lines) + "\n", source=f"random-{seed}")


def rate_of(s: Scenario) -> float:
    graph = g.Graph.of(s.ids, [(e.from_, e.to, e.weight) for e in s.edge])
    return g.rate_bound(graph, [s.gains_of(u).k1 for u in s.uav])


def test_most_random_scenarios_are_long_enough_to_judge_consensus():
    long_enough = sum(needed_duration_s(rate_of(random_scenario(k))) <= MAX_DURATION_S for k in range(N_SCENARIOS))
    assert long_enough >= N_SCENARIOS // 2, long_enough


@pytest.mark.parametrize("seed", range(N_SCENARIOS))
@pytest.mark.slow
def test_random_scenario_stays_in_the_box_and_reaches_consensus(seed):
    s = random_scenario(seed)
    graph = g.Graph.of(s.ids, [(e.from_, e.to, e.weight) for e in s.edge])
    assert g.has_spanning_tree(graph)
    needed = needed_duration_s(rate_of(s))
    summary = run(s, plant="ideal", duration_s=min(needed, MAX_DURATION_S))
    assert summary.violations == 0, summary.min_margin_m
    if needed <= MAX_DURATION_S:
        assert summary.final_spread_m < 0.05, (needed, summary.final_spread_m)

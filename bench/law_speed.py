"""Benchmark: wall-clock cost of the per-UAV control law, microseconds per UAV per tick.

What is timed is what a runner does per control tick for every UAV, in the lockstep order
of :mod:`corral.agents.controller`: ``share(state)`` for all UAVs, then ``command(state, shares)``
for all UAVs (this includes the observation of each state: offset, transformation (2),
Euler angles and rates). The plant is not timed.

States are realistic: the scenario is flown in closed loop on the :class:`IdealPlant` for
``--warmup`` ticks and then ``--ticks`` more, and every plant state's values are kept.
Each repeat builds fresh controllers with ``from_scenario``, replays the warm-up states
untimed, then times the remaining ticks; before each tick (untimed) the states are built
anew as ``State`` objects, as a plant's ``states()`` would hand them over (so the
observation cache never hits across ticks and the objects are recent in memory). Being
deterministic, the controllers compute exactly the commands that flew the recorded run.
The figure is the median over ``--repeats`` of (timed seconds / (ticks * UAVs)).
Defaults: paper-sim.toml (torque mode) and paper-experiment.toml (attitude mode). Prints
one JSON object per line, then a table::

    python -m bench.law_speed [--scenario topologies/paper-sim.toml ...] [--ticks 2000]

``--f 0 1`` times each scenario with ``[resilience] f`` set to each value (W-MSR's trimming,
:mod:`corral.agents.msr`; each flown in its own closed loop) and adds, per scenario, one
JSON object and a table row with the figures side by side::

    python -m bench.law_speed --scenario topologies/resilient-7.toml --f 0 1
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Optional

import msgspec

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.table import print_table  # noqa: E402
from corral.agents.controller import from_scenario  # noqa: E402
from corral.messages import State  # noqa: E402
from corral.plant.ideal import IdealPlant  # noqa: E402
from corral.scenario import load  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIOS = ["topologies/paper-sim.toml", "topologies/paper-experiment.toml"]


def record_states(scenario, n_ticks: int) -> list[list[tuple]]:
    """The plant states of ``n_ticks`` ticks of the closed loop, as plain field values."""
    plant = IdealPlant(scenario)
    controllers = [from_scenario(scenario, k) for k in range(len(scenario.uav))]
    ids = scenario.ids
    out = []
    for _ in range(n_ticks):
        states = plant.states()
        out.append([msgspec.structs.astuple(s) for s in states])
        shares = {i: c.share(s) for i, c, s in zip(ids, controllers, states)}
        for k, (c, s) in enumerate(zip(controllers, states)):
            plant.apply(k, c.command(s, shares))
        plant.step()
    return out


def fresh(values: tuple) -> State:
    """A new State (new tuples and floats too), as a plant would hand it over."""
    tick, t_s, pos, vel, quat, rate, *rest = values
    copy = [float(repr(x)) for x in (t_s, *pos, *vel, *quat, *rate)]
    return State(tick, copy[0], tuple(copy[1:4]), tuple(copy[4:7]), tuple(copy[7:11]), tuple(copy[11:14]), *rest)


def time_once(scenario, ticks: list[list[tuple]], warmup: int) -> tuple[float, float]:
    """(share seconds, command seconds) over ``ticks[warmup:]`` with fresh controllers."""
    controllers = [from_scenario(scenario, k) for k in range(len(scenario.uav))]
    pairs = list(zip(scenario.ids, controllers))
    for values in ticks[:warmup]:
        states = [fresh(v) for v in values]
        shares = {i: c.share(s) for (i, c), s in zip(pairs, states)}
        for c, s in zip(controllers, states):
            c.command(s, shares)
    share_s = command_s = 0.0
    clock = time.perf_counter
    gc.collect()
    gc.disable()
    try:
        for values in ticks[warmup:]:
            states = [fresh(v) for v in values]  # untimed, like the plant's states()
            t0 = clock()
            shares = {i: c.share(s) for (i, c), s in zip(pairs, states)}
            t1 = clock()
            for c, s in zip(controllers, states):
                c.command(s, shares)
            t2 = clock()
            share_s += t1 - t0
            command_s += t2 - t1
    finally:
        gc.enable()
    return share_s, command_s


def measure(path: str, warmup: int, n_ticks: int, repeats: int, f: Optional[int] = None) -> dict:
    """The figures of one scenario (``f``: its ``[resilience] f`` replaced; None: as shipped)."""
    scenario = load(ROOT / path if not Path(path).is_absolute() else path)
    if f is not None:
        scenario = msgspec.structs.replace(scenario, resilience=msgspec.structs.replace(scenario.resilience, f=f))
    ticks = record_states(scenario, warmup + n_ticks)
    n_uav = len(scenario.uav)
    per = 1e6 / (n_ticks * n_uav)
    runs = [time_once(scenario, ticks, warmup) for _ in range(repeats)]
    totals = sorted(per * (a + b) for a, b in runs)
    return {
        "scenario": scenario.name,
        "mode": scenario.control.mode,
        "f": scenario.resilience.f,
        "n_uav": n_uav,
        "ticks": n_ticks,
        "repeats": repeats,
        "us_per_uav_tick": round(statistics.median(totals), 2),
        "us_min": round(totals[0], 2),
        "us_max": round(totals[-1], 2),
        "share_us": round(statistics.median(per * a for a, _ in runs), 2),
        "command_us": round(statistics.median(per * b for _, b in runs), 2),
    }


def main(scenarios: list[str], warmup: int, ticks: int, repeats: int, fs: Optional[list[int]] = None) -> list[dict]:
    print(json.dumps({"python": platform.python_version(), "cpus": os.cpu_count()}), flush=True)
    rows = []
    pairs = []
    for path in scenarios:
        mine = []
        for f in fs or [None]:
            row = measure(path, warmup, ticks, repeats, f)
            print(json.dumps(row), flush=True)
            rows.append(row)
            mine.append(row)
        if len(mine) > 1:  # side by side: each f's median, and its ratio to the first's
            base = mine[0]["us_per_uav_tick"]
            pair = {"scenario": mine[0]["scenario"], "n_uav": mine[0]["n_uav"]}
            for row in mine:
                pair[f"f{row['f']}_us"] = row["us_per_uav_tick"]
            for row in mine[1:]:
                pair[f"f{row['f']}_over_f{mine[0]['f']}"] = round(row["us_per_uav_tick"] / base, 2)
            print(json.dumps(pair), flush=True)
            pairs.append(pair)
    columns = ("scenario", "mode", "f", "n_uav", "us_per_uav_tick", "us_min", "us_max", "share_us", "command_us")
    print_table("the law per UAV tick", rows, " | ".join(columns))
    if pairs:
        print_table("W-MSR against the paper's law, us per UAV tick (medians)", pairs, " | ".join(pairs[0]))
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", nargs="+", default=DEFAULT_SCENARIOS)
    parser.add_argument("--warmup", type=int, default=50)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--f", type=int, nargs="+", default=None, help="[resilience] f values to time (W-MSR)")
    args = parser.parse_args()
    main(args.scenario, args.warmup, args.ticks, args.repeats, args.f)

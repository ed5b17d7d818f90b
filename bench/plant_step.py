"""Benchmark: wall-clock cost of one control tick of the MuJoCo plant, per N and mode.

A tick here is what a runner does per control period: ``states()``, ``apply()`` of one
command per UAV, ``step()`` (``ticks_per_control`` physics steps). UAVs hover in a grid at
1 m, 1 ms physics, 250 Hz control (4 physics steps per tick). Prints one JSON object per
line, then a table. Usage::

    python -m bench.plant_step [--n 4 16 64] [--ticks 500] [--integrator RK4 IMPLICITFAST EULER]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.table import print_table  # noqa: E402
from corral.messages import AttitudeCommand, TorqueCommand  # noqa: E402
from corral.plant.mujoco_plant import MujocoPlant  # noqa: E402
from corral.scenario import decode  # noqa: E402


def scenario_text(n_uav: int, mode: str) -> str:
    side = math.ceil(math.sqrt(n_uav))
    uavs = "".join(
        f"[[uav]]\nid = {k + 1}\nposition = [{0.5 * (k % side)}, {0.5 * (k // side)}, 1.0]\n" for k in range(n_uav)
    )
    clock = "[clock]\nphysics_dt_s = 0.001\ncontrol_rate_hz = 250.0\n"
    return f'name = "bench"\n{clock}[control]\nmode = "{mode}"\n{uavs}'


def measure(n_uav: int, mode: str, integrator: str, ticks: int) -> dict:
    plant = MujocoPlant(
        decode(scenario_text(n_uav, mode)), integrator=getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
    )
    hover_n = plant.params.hover_thrust_n
    if mode == "torque":
        commands = [TorqueCommand(0, hover_n, (1e-7, -1e-7, 1e-8)) for _ in range(n_uav)]
    else:
        commands = [AttitudeCommand(0, hover_n, 0.01, -0.01, 0.02) for _ in range(n_uav)]
    for k, c in enumerate(commands):
        plant.apply(k, c)
    for _ in range(20):  # warm up
        plant.step()
    step_s = []
    tick_s = []
    for _ in range(ticks):
        t0 = time.perf_counter()
        plant.states()
        for k, c in enumerate(commands):
            plant.apply(k, c)
        t1 = time.perf_counter()
        plant.step()
        t2 = time.perf_counter()
        step_s.append(t2 - t1)
        tick_s.append(t2 - t0)
    step_s.sort()
    tick_s.sort()
    return {
        "n_uav": n_uav,
        "mode": mode,
        "integrator": integrator,
        "substeps": plant.scenario.ticks_per_control,
        "tick_us_p50": round(1e6 * tick_s[len(tick_s) // 2], 1),
        "tick_us_p90": round(1e6 * tick_s[int(0.9 * len(tick_s))], 1),
        "step_us_p50": round(1e6 * step_s[len(step_s) // 2], 1),
        "warnings": plant.warnings(),
    }


def main(n_values: list[int], ticks: int, integrators: list[str]) -> list[dict]:
    print(
        json.dumps({"python": platform.python_version(), "mujoco": mujoco.__version__, "cpus": os.cpu_count()}),
        flush=True,
    )
    rows = []
    for integrator in integrators:
        for mode in ("torque", "attitude"):
            for n_uav in n_values:
                row = measure(n_uav, mode, integrator, ticks)
                print(json.dumps(row), flush=True)
                rows.append(row)
    columns = ("integrator", "mode", "n_uav", "tick_us_p50", "tick_us_p90", "step_us_p50")
    print_table("the MuJoCo plant per tick", rows, " | ".join(columns))
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[4, 16, 64])
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument(
        "--integrator", nargs="+", default=["RK4"], choices=["RK4", "IMPLICITFAST", "IMPLICIT", "EULER"]
    )
    args = parser.parse_args()
    main(args.n, args.ticks, args.integrator)

"""Fly N random scenarios of the new-user class (``corral/random_scenario.py``) with ``corral sim``
on the shipped vehicle and rates; count the runs that violate the box, flip a UAV, or do not
reach consensus although long enough; time the sweep.

    python bench/vehicle_sweep.py N [--plant mujoco|ideal] [--mode torque|attitude] [--first SEED]
                                    [--jobs J] [--governor on|off] [--json-only]

Prints one JSON line (counts, wall time, the seeds of every failure), then a table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.table import print_table  # noqa: E402
from corral.metrics import CONSENSUS_SPREAD_M  # noqa: E402
from corral.random_scenario import duration_s, long_enough, scenario_text  # noqa: E402
from corral.scenario import decode  # noqa: E402
from corral.sim.runner import run  # noqa: E402


def fly(seed: int, plant: str, governor: str, mode: str) -> dict:
    control = f'[control]\ngovernor = "{governor}"\nmode = "{mode}"\n[box]'
    sc = decode(scenario_text(seed).replace("[box]", control, 1), source=f"vehicle-class-{seed}")
    s = run(sc, plant=plant, duration_s=duration_s(sc))
    uavs = s.uav.values()
    return {
        "seed": seed,
        "n_uav": s.n_uav,
        "violations": s.violations,
        "min_margin_m": s.min_margin_m,
        "flipped": s.flipped,
        "max_tilt_deg": s.max_tilt_deg,
        "max_body_rate_rad_s": max(u.max_body_rate_rad_s for u in uavs),
        "judged": long_enough(sc),
        "converged": s.final_spread_m < CONSENSUS_SPREAD_M,
        "final_spread_m": s.final_spread_m,
        "governor_active_s": s.governor_active_s,
        "rejected": sum(n for reasons in s.rejected.values() for n in reasons.values()),  # by validation
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int)
    ap.add_argument("--plant", choices=("mujoco", "ideal"), default="mujoco")
    ap.add_argument("--mode", choices=("torque", "attitude"), default="torque", help="the agents' command mode")
    ap.add_argument("--first", type=int, default=0, help="first seed (default 0)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--governor", choices=("on", "off"), default="on")
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    seeds = range(args.first, args.first + args.n)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        same = [[x] * args.n for x in (args.plant, args.governor, args.mode)]
        rows = list(pool.map(fly, seeds, *same, chunksize=4))
    wall_s = time.perf_counter() - t0
    violating = [r["seed"] for r in rows if r["violations"]]
    flipped = [r["seed"] for r in rows if r["flipped"]]
    unconverged = [r["seed"] for r in rows if r["judged"] and not r["converged"]]
    refused = [r["seed"] for r in rows if r["rejected"]]  # a message of the law refused by validation
    out = {
        "bench": "vehicle_sweep",
        "plant": args.plant,
        "mode": args.mode,
        "governor": args.governor,
        "n": args.n,
        "first_seed": args.first,
        "judged": sum(r["judged"] for r in rows),
        "violating": violating,
        "flipped": flipped,
        "unconverged": unconverged,
        "refused": refused,
        "wall_s": wall_s,
        "jobs": args.jobs,
        "max_tilt_deg": max(r["max_tilt_deg"] for r in rows),
        "max_body_rate_rad_s": max(r["max_body_rate_rad_s"] for r in rows),
    }
    print(json.dumps(out))
    if not args.json_only:
        row = {
            **out,
            "runs": args.n,
            "violating": len(violating),
            "flipped": len(flipped),
            "unconverged": len(unconverged),
            "refused": len(refused),
        }
        columns = "plant | mode | governor | runs:d | judged:d | violating:d | flipped:d | unconverged:d | refused:d"
        columns += " | max tilt deg=max_tilt_deg:.1f | max rate rad/s=max_body_rate_rad_s:.1f | wall s=wall_s:.1f"
        print_table("vehicle sweep", [row], columns)
    return 1 if violating or flipped or unconverged or refused else 0


if __name__ == "__main__":
    sys.exit(main())

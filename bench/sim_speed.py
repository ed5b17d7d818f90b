"""Real-time factor of ``corral sim`` for N = 4, 16, 64 UAVs on both plants.

N = 4 is ``topologies/paper-sim.toml`` at its shipped rates; N = 16 and 64 are generated
by ``bench/swarm.py`` at the same rates. Each case runs the real command line
(``python -m corral sim ... --summary``) REPEATS times; the table gives the median
real-time factor of the control loop (from the summary: simulated seconds over loop wall
time) and the median wall time of the whole command (start-up included).

    python bench/sim_speed.py [--repeats 3] [--json-only]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.swarm import run_sim, swarm_toml  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.scenario import load  # noqa: E402

CASES = [(4, "paper-sim", 10.0), (16, "bench", 5.0), (64, "bench", 2.0)]  # (N, source, simulated s)


def one_run(path: Path, plant: str, duration_s: float) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "s.json"
        t0 = time.perf_counter()
        rtf = run_sim(path, plant=plant, duration_s=duration_s, summary=summary)["real_time_factor"]
        return rtf, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    paper = load(ROOT / "topologies" / "paper-sim.toml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n, source, duration in CASES:
            if source == "paper-sim":
                path = ROOT / "topologies" / "paper-sim.toml"
            else:
                path = Path(tmp) / f"bench-{n}.toml"
                path.write_text(
                    swarm_toml(n, physics_dt_s=paper.clock.physics_dt_s, control_rate_hz=paper.clock.control_rate_hz)
                )
            for plant in ("mujoco", "ideal"):
                runs = [one_run(path, plant, duration) for _ in range(args.repeats)]
                rows.append(
                    {
                        "n_uav": n,
                        "plant": plant,
                        "scenario": path.stem,
                        "sim_s": duration,
                        "control_rate_hz": paper.clock.control_rate_hz,
                        "physics_dt_s": paper.clock.physics_dt_s,
                        "real_time_factor_median": statistics.median(r for r, _ in runs),
                        "real_time_factors": [r for r, _ in runs],
                        "command_wall_s_median": statistics.median(w for _, w in runs),
                    }
                )
    print(json.dumps({"bench": "sim_speed", "repeats": args.repeats, "rows": rows}))
    if not args.json_only:
        rates = f"{paper.clock.control_rate_hz:g} Hz control, {paper.clock.physics_dt_s * 1e3:g} ms physics"
        columns = "N=n_uav:d | plant | scenario | sim s=sim_s:g | RTF (median)=real_time_factor_median:.1f"
        print_table(f"corral sim, lockstep, {rates}", rows, columns + " | command wall s=command_wall_s_median:.2f")
    return 0


if __name__ == "__main__":
    sys.exit(main())

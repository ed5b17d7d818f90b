"""What ``corral up --secure`` costs: the lockstep real-time factor of the same headless
``corral up`` of paper-sim (4 UAVs, MuJoCo) insecure with its default peer links,
insecure with routed links (every message through the router, as secure mode forces),
and secure (routed, user/password, the generated ACL on every message), interleaved in
one run of this script, median of ``--repeats`` (3).

    python bench/secure_cost.py [--duration 10] [--repeats 3] [--json-only]

Prints one JSON line per run, one JSON line of medians, then a table.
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
from bench.swarm import start_up  # noqa: E402
from bench.table import print_table  # noqa: E402

MODES = {"peer": [], "routed": ["--links", "routed"], "secure": ["--secure"]}


def run_once(mode: str, duration_s: float, tmp: Path) -> dict:
    run_dir = tmp / f"run-{mode}-{time.monotonic_ns()}"
    summary = run_dir / "summary.json"
    scenario = ROOT / "topologies" / "paper-sim.toml"
    flags = ["--headless", *MODES[mode]]
    proc = start_up(scenario, clock="lockstep", duration_s=duration_s, run_dir=run_dir, summary=summary, flags=flags)
    _, err = proc.communicate(timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"corral up {' '.join(flags)} failed: {err.decode()[-2000:]}")
    return json.loads(summary.read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    rtf: dict[str, list[float]] = {mode: [] for mode in MODES}
    finals: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        for k in range(args.repeats):
            for mode in MODES:  # interleaved: a drift of the machine hits every mode alike
                s = run_once(mode, args.duration, Path(tmp_name))
                rtf[mode].append(s["real_time_factor"])
                finals[mode] = {uid: u["final_position_m"] for uid, u in s["uav"].items()}
                line = {"bench": "secure_cost", "repeat": k, "mode": mode, "real_time_factor": rtf[mode][-1]}
                print(json.dumps(line), flush=True)
    same = max(
        abs(a - b) for uid in finals["peer"] for a, b in zip(finals["peer"][uid], finals["secure"][uid])
    )  # lockstep: every mode flies the same floats
    rows = [
        {
            "mode": mode,
            "rtf_median": statistics.median(values),
            "rtf_min": min(values),
            "rtf_max": max(values),
            "vs_peer": statistics.median(values) / statistics.median(rtf["peer"]),
        }
        for mode, values in rtf.items()
    ]
    print(
        json.dumps(
            {
                "bench": "secure_cost",
                "scenario": "paper-sim",
                "sim_s": args.duration,
                "repeats": args.repeats,
                "rows": rows,
                "max_final_position_difference_m": same,
            }
        )
    )
    if not args.json_only:
        columns = "mode | RTF median=rtf_median:.2f | min=rtf_min:.2f | max=rtf_max:.2f | vs peer=vs_peer:.2f"
        title = f"lockstep corral up --headless, paper-sim, {args.duration:g} s, median of {args.repeats}"
        print_table(title, rows, columns)
        print(f"final positions secure vs peer: max difference {same:.1e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What a link-fault proxy that does nothing costs: why ``corral up`` does not give every agent
one at the start (docs/design.md#link-faults: a proxy starts on the first ``fault/link`` for
an agent instead, and until then nothing runs).

For each N (``--sizes``; N = 4 is paper-sim, the others ``bench/swarm.py``'s at paper-sim's
rates), headless ``corral up``, interleaved, ``--repeats`` times:

- ``none``: no proxy (as shipped: the ``fault/link`` queryable and its idle thread only);
- ``proxy-every-agent``: ``--link-delay-ms agent/<i>=0`` for every agent (one ``corral proxy``
  each, zero settings: every byte of every agent's links through a proxy hop);

lockstep: the real-time factor and the CPU seconds of the whole run (``corral up`` and every
process it waited for: ``RUSAGE_CHILDREN``) per simulated second; realtime (``--realtime``,
N = 4 only): UAV control latency p50 / p99 (the plant's, state out to command back).

    python bench/idle_proxy_cost.py [--sizes 4,16] [--duration 10] [--repeats 2] [--realtime]

Prints one JSON line per run, then a table of medians.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.runtime import scenario_path  # noqa: E402
from bench.swarm import start_up  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.scenario import load  # noqa: E402

MODES = ("none", "proxy-every-agent")


def run_once(path: Path, mode: str, clock: str, duration_s: float, tmp: Path) -> dict:
    ids = load(path).ids
    flags = ["--headless"]
    if mode == "proxy-every-agent":
        for i in ids:
            flags += ["--link-delay-ms", f"agent/{i}=0"]
    run_dir = tmp / f"run-{mode}-{time.monotonic_ns()}"
    summary = run_dir / "summary.json"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = start_up(path, clock=clock, duration_s=duration_s, run_dir=run_dir, summary=summary, flags=flags)
    _, err = proc.communicate(timeout=900)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"corral up ({mode}) failed: {err.decode()[-2000:]}")
    s = json.loads(summary.read_text())
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    out = {
        "n": len(ids),
        "mode": mode,
        "clock": clock,
        "rtf": s["real_time_factor"],
        "cpu_s_per_sim_s": cpu_s / s["sim_time_s"],
    }
    if clock == "realtime":
        lat = [u["control_latency_us"] for u in s["uav"].values() if "control_latency_us" in u]
        out["latency_p50_ms"] = statistics.median(x["p50"] for x in lat) / 1e3
        out["latency_p99_ms"] = max(x["p99"] for x in lat) / 1e3
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4,16")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--realtime", action="store_true", help="also realtime at N = 4: the control latency")
    args = ap.parse_args()
    print(json.dumps({"bench": "idle_proxy_cost", "date": time.strftime("%Y-%m-%d %H:%M"), "load": os.getloadavg()}))
    runs: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        cases = [(int(n), "lockstep") for n in args.sizes.split(",")] + ([(4, "realtime")] if args.realtime else [])
        for n, clock in cases:
            path = scenario_path(n, tmp)
            for _ in range(args.repeats):
                for mode in MODES:  # interleaved: a drift of the machine hits both alike
                    runs.append(run_once(path, mode, clock, args.duration, tmp))
                    print(json.dumps(runs[-1]), flush=True)
    rows = []
    for n, clock in sorted({(r["n"], r["clock"]) for r in runs}):
        for mode in MODES:
            mine = [r for r in runs if (r["n"], r["clock"], r["mode"]) == (n, clock, mode)]
            row = {"n": n, "clock": clock, "mode": mode}
            for k in ("rtf", "cpu_s_per_sim_s", "latency_p50_ms", "latency_p99_ms"):
                if k in mine[0]:
                    row[k] = statistics.median(r[k] for r in mine)
            rows.append(row)
    print(json.dumps({"bench": "idle_proxy_cost", "rows": rows}))
    columns = "n | clock | mode | RTF=rtf:.2f | CPU s per sim s=cpu_s_per_sim_s:.2f"
    print_table(f"corral up --headless, {args.duration:g} s, median of {args.repeats}", rows, columns)
    realtime = [r for r in rows if r["clock"] == "realtime"]
    if realtime:
        print_table("realtime", realtime, "n | mode | latency p50 ms=latency_p50_ms:.2f | p99 ms=latency_p99_ms:.2f")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: fuzz a lockstep ``corral up`` for longer than the test does, and report what
every receiver dropped, per key and reason.

The same payloads and foreign client as tests/test_fuzz.py (tests/fuzzing.py): ``--per-key``
payloads on each UAV's state, share and cmd, config, run and a status key, as many
config/edit and plant/states queries and liveliness tokens. Prints the fuzz's wall time and
rate, whether every process lived and every query was answered, the largest difference
of the final positions from ``corral sim`` of the same scenario and duration (0 within
1e-9 means nothing invalid reached the law or the plant), one JSON line, and the table of
rejections::

    python bench/fuzz.py [--per-key 10000] [--duration 900] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from fuzzing import Fuzzer, Payloads  # noqa: E402

from bench.swarm import start_up  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.scenario import load  # noqa: E402
from corral.sim.runner import run  # noqa: E402

from conftest import PAPER, Watcher  # noqa: E402


def main(per_key: int, duration_s: float, seed: int) -> dict:
    scenario = load(PAPER)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir, summary_path = Path(tmp) / "run", Path(tmp) / "summary.json"
        proc = start_up(
            PAPER, clock="lockstep", duration_s=duration_s, run_dir=run_dir, summary=summary_path, flags=["--headless"]
        )
        wait = threading.Event()  # (its timeout paces the polling below)
        while not (run_dir / "run.json").exists():
            if proc.poll() is not None:
                raise SystemExit(f"corral up ended at start: {proc.stderr.read().decode(errors='replace')}")
            wait.wait(0.05)
        info = json.loads((run_dir / "run.json").read_text())
        watch = Watcher(info["router"], info["swarm"])
        while watch.tick <= 5 and proc.poll() is None:
            wait.wait(0.05)
        fuzzer = Fuzzer(info["router"], info["swarm"], Payloads(scenario, lambda: watch.tick, seed=seed), per_key)
        t0 = time.perf_counter()
        fuzzer.run()
        fuzz_s = time.perf_counter() - t0
        deadline = time.monotonic() + 120.0
        while min(fuzzer.replies.values()) < per_key and time.monotonic() < deadline:
            wait.wait(0.05)
        last_tick = watch.tick
        _, err = proc.communicate(timeout=3600)
        fuzzer.close()
        watch.close()
        summary = json.loads(summary_path.read_text())
    reference = run(scenario, plant="mujoco", duration_s=duration_s)
    worst = max(
        abs(a - b)
        for uid, uav in reference.uav.items()
        for a, b in zip(summary["uav"][uid]["final_position_m"], uav.final_position_m)
    )
    n_sent = sum(fuzzer.counts.values())
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "per_key": per_key,
        "keys": len(fuzzer.counts),
        "messages": n_sent,
        "fuzz_wall_s": round(fuzz_s, 2),
        "messages_per_s": round(n_sent / fuzz_s),
        "run_ended_after_fuzz": last_tick < round(duration_s / scenario.control_period_s),
        "exit_code": proc.returncode,
        "failures": summary["failures"],
        "replies": fuzzer.replies,
        "max_final_position_diff_m": worst,
        "violations": summary["violations"],
        "rejected": summary["rejected"],
    }
    print(json.dumps(result), flush=True)
    rows = [
        {"key": key, "reason": reason, "count": n}
        for key, reasons in sorted(summary["rejected"].items())
        for reason, n in sorted(reasons.items())
    ]
    print_table("rejected, per key and reason (summed over receivers)", rows, "key | reason | count:d")
    print(
        f"\n{n_sent} messages on {len(fuzzer.counts)} keys in {fuzz_s:.1f} s ({n_sent / fuzz_s:.0f}/s); "
        f"exit {proc.returncode}, failures {summary['failures'] or 'none'}; replies {fuzzer.replies}; "
        f"final positions differ from corral sim by at most {worst:.1e} m; violations {summary['violations']}"
        + ("" if not err else f"\nstderr: {err.decode(errors='replace')[-500:]}")
    )
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--per-key", type=int, default=10_000)
    parser.add_argument("--duration", type=float, default=900.0, help="simulated seconds of the lockstep run")
    parser.add_argument("--seed", type=int, default=1)
    a = parser.parse_args()
    main(a.per_key, a.duration, a.seed)

"""The distributed runtime against the in-process runner, side by side in one run.

For N = 4 (``topologies/paper-sim.toml``) and N = 8, 16, 32, 64 (``bench/swarm.py`` at the
same rates), all on MuJoCo:
- lockstep real-time factor of ``corral up`` (N agent processes, a plant, a router) and of
  ``corral sim`` on the same scenario and duration, and their wall-time ratio (up / sim;
  the loops only, start-up excluded, from each summary);
- realtime control latency p50 / p99 (state published by the plant -> its command back at
  the plant, on the plant's clock) at N = 4 and 16;
- resident memory (VmRSS, peak of samples while flying) per agent process, median.

    python bench/runtime.py [--sizes 4,8,16,32,64] [--json-only]

Prints one JSON line, then a table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.swarm import run_sim, start_up, swarm_toml  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.scenario import load  # noqa: E402

LOCKSTEP_S = {4: 10.0, 8: 5.0, 16: 4.0, 32: 2.0, 64: 2.0}
REALTIME_S = 10.0


def scenario_path(n: int, tmp: Path, share_delay_ticks: int = 0) -> Path:
    """N = 4: topologies/paper-sim.toml; else bench/swarm.py's N at paper-sim's rates; with
    ``share_delay_ticks``, a copy whose ``[clock]`` says so."""
    paper_path = ROOT / "topologies" / "paper-sim.toml"
    paper = load(paper_path)
    path = tmp / f"bench-{n}-d{share_delay_ticks}.toml"
    if n == 4 and not share_delay_ticks:
        return paper_path
    if n == 4:
        head, sep, tail = paper_path.read_text().partition("\n[clock]")
        line, nl, rest = tail.partition("\n")
        assert sep and nl, "topologies/paper-sim.toml has a [clock] table"
        path.write_text(f"{head}{sep}{line}\nshare_delay_ticks = {share_delay_ticks}\n{rest}")
        return path
    rates = {"physics_dt_s": paper.clock.physics_dt_s, "control_rate_hz": paper.clock.control_rate_hz}
    path.write_text(swarm_toml(n, **rates, share_delay_ticks=share_delay_ticks))
    return path


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def run_up(path: Path, clock: str, duration_s: float, tmp: Path) -> tuple[dict, list[int]]:
    run_dir = tmp / f"run-{path.stem}-{clock}-{time.monotonic_ns()}"
    summary = run_dir / "summary.json"
    proc = start_up(path, clock=clock, duration_s=duration_s, run_dir=run_dir, summary=summary, flags=["--headless"])
    peaks: dict[int, int] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.25):
            info = run_dir / "run.json"
            if not info.exists():
                continue
            try:
                agents = [p["pid"] for p in json.loads(info.read_text())["processes"] if p["role"] == "agent"]
            except (json.JSONDecodeError, KeyError):
                continue
            for pid in agents:
                kb = rss_kb(pid)
                if kb is not None:
                    peaks[pid] = max(peaks.get(pid, 0), kb)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, err = proc.communicate(timeout=1800)
    done.set()
    sampler.join()
    if proc.returncode != 0:
        raise RuntimeError(f"corral up failed on {path.name}: {err.decode()[-2000:]}")
    return json.loads(summary.read_text()), list(peaks.values())


def sim_summary(path: Path, duration_s: float, tmp: Path) -> dict:
    return run_sim(path, duration_s=duration_s, summary=tmp / f"sim-{path.stem}.json")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4,8,16,32,64")
    ap.add_argument("--latency-sizes", default="4,16")
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    sizes = [int(x) for x in args.sizes.split(",")]
    paper = load(ROOT / "topologies" / "paper-sim.toml")
    rows, latency = [], []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for n in sizes:
            path = scenario_path(n, tmp)
            duration = LOCKSTEP_S.get(n, 2.0)
            up, rss = run_up(path, "lockstep", duration, tmp)
            sim = sim_summary(path, duration, tmp)
            rows.append(
                {
                    "n_uav": n,
                    "sim_s": duration,
                    "up_rtf": up["real_time_factor"],
                    "sim_rtf": sim["real_time_factor"],
                    "wall_ratio_up_over_sim": up["wall_time_s"] / sim["wall_time_s"],
                    "agent_rss_mb_median": statistics.median(rss) / 1024 if rss else None,
                    "up_final_spread_m": up["final_spread_m"],
                    "sim_final_spread_m": sim["final_spread_m"],
                }
            )
        for n in [int(x) for x in args.latency_sizes.split(",") if x]:  # "": none
            up, _ = run_up(scenario_path(n, tmp), "realtime", REALTIME_S, tmp)
            lat = up["control_latency_us"]
            latency.append(
                {
                    "n_uav": n,
                    "p50_us": lat["p50"],
                    "p99_us": lat["p99"],
                    "samples": lat["n"],
                    "real_time_factor": up["real_time_factor"],
                    "failsafe_ticks": up["processes"]["plant"]["failsafe_ticks"],
                }
            )
    print(
        json.dumps(
            {
                "bench": "runtime",
                "control_rate_hz": paper.clock.control_rate_hz,
                "physics_dt_s": paper.clock.physics_dt_s,
                "lockstep": rows,
                "realtime": latency,
            }
        )
    )
    if not args.json_only:
        rates = f"{paper.clock.control_rate_hz:g} Hz control, {paper.clock.physics_dt_s * 1e3:g} ms physics"
        columns = "N=n_uav:d | sim s=sim_s:g | up RTF=up_rtf:.2f | sim RTF=sim_rtf:.2f"
        columns += " | up/sim wall=wall_ratio_up_over_sim:.2f | agent RSS MB=agent_rss_mb_median:.1f"
        print_table(f"lockstep, MuJoCo, {rates}", rows, columns)
        columns = "N=n_uav:d | p50 us=p50_us:.0f | p99 us=p99_us:.0f | samples:d | failsafe ticks=failsafe_ticks:d"
        print_table(f"realtime control latency ({REALTIME_S:g} s runs)", latency, columns)
    return 0


if __name__ == "__main__":
    sys.exit(main())

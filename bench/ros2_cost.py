"""What the live bridges cost the loop: the lockstep real-time factor of the same headless
``corral up`` of paper-sim (4 UAVs, MuJoCo) alone; with ``--ros2`` and nobody watching
(the ROS 2 bridge then only holds its tokens and asks nothing); with ``--ros2`` watched
(``ros2-watched``: a plain Zenoh subscriber in this process on the domain's every key, as
``ros2 topic echo`` or RViz2 would be, so the bridge asks ``plant/states`` 30 times a
second and sends all 11 topics); and with ``--foxglove`` (the Foxglove bridge, which asks
30 times a second whether a client is connected or not; none is), interleaved in one run
of this script, median of ``--repeats`` (5). Lockstep flies the same floats with
or without a bridge (both are off the loop): the final positions are compared too. The
ROS 2 bridge's own CPU while it serves (its log's last line, ``corral/commands/ros2_live.py``)
is the steadier figure on a busy machine: what it takes from the cores the loop runs on.

    python bench/ros2_cost.py [--duration 20] [--repeats 5] [--json-only]

Prints one JSON line per run, one JSON line of medians, then a table.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.swarm import start_up  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.net.session import free_port  # noqa: E402

MODES = ("alone", "ros2", "ros2-watched", "foxglove")
WATCH_TIMEOUT_S = 60.0


def flags_of(mode: str) -> list[str]:
    if mode.startswith("ros2"):
        return ["--ros2"]
    if mode == "foxglove":
        return ["--foxglove", str(free_port())]
    return []


CPU_LINE = re.compile(r"serving ([\d.]+) s of CPU in ([\d.]+) s")


def bridge_cpu(run_dir: Path) -> float | None:
    """The ROS 2 bridge's CPU share of one core while it served, %, from its log."""
    log = run_dir / "ros2-0.log"
    m = CPU_LINE.search(log.read_text()) if log.exists() else None
    return 100.0 * float(m.group(1)) / float(m.group(2)) if m else None


def run_once(mode: str, duration_s: float, tmp: Path) -> tuple[dict, float | None]:
    run_dir = tmp / f"run-{mode}-{time.monotonic_ns()}"
    summary = run_dir / "summary.json"
    scenario = ROOT / "topologies" / "paper-sim.toml"
    flags = ["--headless", *flags_of(mode)]
    proc = start_up(scenario, clock="lockstep", duration_s=duration_s, run_dir=run_dir, summary=summary, flags=flags)
    session, received = watch(run_dir, proc) if mode == "ros2-watched" else (None, [0])
    _, err = proc.communicate(timeout=600)
    if session is not None:
        session.close()
    if proc.returncode != 0:
        raise RuntimeError(f"corral up {' '.join(flags)} failed: {err.decode()[-2000:]}")
    if mode == "ros2-watched" and received[0] == 0:
        raise RuntimeError("the watcher received nothing")
    return json.loads(summary.read_text()), bridge_cpu(run_dir)


def watch(run_dir: Path, proc) -> tuple[object, list[int]]:
    """A Zenoh client of the run's router subscribed to ``0/**`` as soon as run.json names
    the router (before the plant flies: the supervisor writes it before it starts the
    children); the session and its count of samples."""
    import zenoh

    info, deadline = run_dir / "run.json", time.monotonic() + WATCH_TIMEOUT_S
    while not info.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # (a bench, not a test: polling a file that appears once)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([json.loads(info.read_text())["router"]]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    received = [0]

    def count(_sample) -> None:
        received[0] += 1

    session.declare_subscriber("0/**", count)
    return session, received


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run (default 20)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    rtf: dict[str, list[float]] = {mode: [] for mode in MODES}
    finals: dict[str, dict] = {}
    cpu: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        for k in range(args.repeats):
            for mode in MODES:  # interleaved: a drift of the machine hits every mode alike
                s, bridge = run_once(mode, args.duration, Path(tmp_name))
                rtf[mode].append(s["real_time_factor"])
                finals[mode] = {uid: u["final_position_m"] for uid, u in s["uav"].items()}
                line = {"bench": "ros2_cost", "repeat": k, "mode": mode, "real_time_factor": rtf[mode][-1]}
                if bridge is not None:
                    cpu.setdefault(mode, []).append(bridge)
                    line["bridge_cpu_percent_of_a_core"] = bridge
                print(json.dumps(line), flush=True)
    same = max(
        abs(a - b)
        for mode in MODES[1:]
        for uid in finals["alone"]
        for a, b in zip(finals["alone"][uid], finals[mode][uid])
    )
    alone = statistics.median(rtf["alone"])
    rows = [
        {
            "mode": mode,
            "rtf_median": statistics.median(values),
            "rtf_min": min(values),
            "rtf_max": max(values),
            "cost_percent": 100.0 * (1.0 - statistics.median(values) / alone),
            # each repeat's runs are back to back: the median of their ratios drifts less
            "paired_cost_percent": statistics.median(100.0 * (1.0 - v / a) for v, a in zip(values, rtf["alone"])),
            "bridge_cpu": statistics.median(cpu[mode]) if cpu.get(mode) else None,
        }
        for mode, values in rtf.items()
    ]
    print(
        json.dumps(
            {
                "bench": "ros2_cost",
                "scenario": "paper-sim",
                "sim_s": args.duration,
                "repeats": args.repeats,
                "rows": rows,
                "max_final_position_difference_m": same,
            }
        )
    )
    if not args.json_only:
        columns = (
            "mode | RTF median=rtf_median:.2f | min=rtf_min:.2f | max=rtf_max:.2f | cost %=cost_percent:.1f"
            " | paired cost %=paired_cost_percent:.1f"
            " | bridge CPU % of a core=bridge_cpu:.1f"
        )
        title = f"lockstep corral up --headless, paper-sim, {args.duration:g} s, median of {args.repeats}"
        print_table(title, rows, columns)
        print(f"final positions with a bridge vs alone: max difference {same:.1e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

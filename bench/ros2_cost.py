"""What the live bridges cost the loop, two ways.

Between runs: the lockstep real-time factor of the same headless ``corral up`` of
paper-sim (4 UAVs, MuJoCo) alone; with ``--ros2`` and nobody watching (the ROS 2 bridge
then only holds its tokens and asks nothing); with ``--ros2`` watched (``ros2-watched``: a
plain Zenoh subscriber in this process on the domain's every key, as ``ros2 topic echo``
or RViz2 would be, so the bridge asks ``plant/states`` at its default rate and sends all
11 topics); and with ``--foxglove`` and no Foxglove client (that bridge, too, then asks
nothing), interleaved, median of ``--repeats`` (5).
Lockstep flies the same floats with or without a bridge (both are off the loop): the final
positions are compared too, and the plant's summary gives the ``plant/states`` queries it
answered a wall second. The ROS 2 bridge's CPU while it served is read from its log's
last line (``corral/ros2/process.py``); in a 20 s run it includes its first polls,
when rosbags builds its serialisers.

Within one run: the real-time factor swings by tens of percent between runs here, more
than the few percent a bridge costs. So ``--windows N`` (16) adds one lockstep ``corral
up`` with one ``corral ros2`` started by hand per rate of ``--rates-hz`` (10, 5, 0), each
in its own ROS domain, and this process's watcher subscribes to one domain's every key or
to none, in turn, every ``--window-s`` (2 s) of wall time: unwatched, the first rate,
unwatched, the next, ...; a rate of 0 is the control: a domain no bridge publishes on,
watched in turn as the others, which shows what the method itself reads as a cost. It
reads the plant's tick (one ``plant/states`` query) at each window's start and end,
``SETTLE_S`` after the change (the bridge's matching listener has seen it), and every
process's CPU time from /proc. A watched window is compared with the unwatched ones
either side: the median of 1 - its tick rate / theirs is the loop's cost measured in
time. The CPU is the steadier figure: pooled over each kind of window, what the bridges,
the router (the loop's links are peer to peer) and the watcher take more while watched,
as a share of the machine's cores, and the plant's and agents' CPU a tick (the plant
answers the queries). The watcher counts the samples in Python on the same cores; a ROS 2
viewer would be on another machine, so the figure holds a little more than the bridge's.

    python bench/ros2_cost.py [--duration 20] [--repeats 5] [--windows 16] [--window-s 2]
                              [--rates-hz 10 5 0] [--json-only]

Prints one JSON line per run, one JSON line per toggled window, one JSON line of
medians, then the tables.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.proc_cpu import machine_ticks, process_cpu_s  # noqa: E402
from bench.swarm import start_up  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.net.session import free_port  # noqa: E402

MODES = ("alone", "ros2", "ros2-watched", "foxglove")
WATCH_TIMEOUT_S = 60.0
SETTLE_S = 0.3  # after a (un)subscribe, before a window's first tick is read
TOGGLE_SIM_S = 100_000.0  # the toggled run's --duration: longer than its windows; it is stopped by SIGINT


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


def client_of(run_dir: Path, proc):
    """A Zenoh client of the run's router as soon as run.json names the router (before the
    plant flies: the supervisor writes it before it starts the children); the session and
    run.json's contents."""
    import zenoh

    info, deadline = run_dir / "run.json", time.monotonic() + WATCH_TIMEOUT_S
    while not info.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # (a bench, not a test: polling a file that appears once)
    run = json.loads(info.read_text())
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([run["router"]]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf), run


def watch(run_dir: Path, proc) -> tuple[object, list[int]]:
    """A client of the run's router subscribed to ``0/**`` (:func:`client_of`); the
    session and its count of samples."""
    session, _ = client_of(run_dir, proc)
    received = [0]
    session.declare_subscriber("0/**", counter(received))
    return session, received


def counter(received: list[int]):
    """A subscriber's callback that counts its samples in ``received[0]``."""

    def count(_sample) -> None:
        received[0] += 1

    return count


def start_bridge(scenario: Path, run: dict, domain: int, rate_hz: float) -> subprocess.Popen:
    """``corral ros2`` started by hand on the run's router, in ROS domain ``domain``, at
    ``rate_hz``; returned once it has printed its first line (its tokens are declared)."""
    argv = [sys.executable, "-m", "corral", "ros2", str(scenario), "--swarm", run["swarm"]]
    argv += ["--connect", run["router"], "--domain", str(domain), "--rate-hz", f"{rate_hz:g}"]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    if not line.startswith("ros2: node"):
        raise RuntimeError(f"corral ros2 --rate-hz {rate_hz:g} did not start: {line!r}")
    return proc


def toggled(rates_hz: list[float], windows: int, window_s: float, tmp: Path) -> list[dict]:
    """One lockstep ``corral up`` of paper-sim with one ``corral ros2`` per rate, each in its
    own ROS domain, watched in turn (the module docstring): unwatched, the first rate's
    domain, unwatched, the next's, ... ``windows`` watched windows a rate. Per window: the
    rate watched (None: none), ticks a second, samples received, each process's CPU."""
    import signal

    from corral.net.plant_states import ask_states
    from corral.net.receive import Counts

    run_dir = tmp / f"run-toggled-{time.monotonic_ns()}"
    scenario = ROOT / "topologies" / "paper-sim.toml"
    proc = start_up(
        scenario,
        clock="lockstep",
        duration_s=TOGGLE_SIM_S,
        run_dir=run_dir,
        summary=run_dir / "summary.json",
        flags=["--headless"],
    )
    session, run = client_of(run_dir, proc)
    counts = Counts()
    bridges: list[subprocess.Popen] = []

    def tick() -> int:
        deadline = time.monotonic() + WATCH_TIMEOUT_S
        while time.monotonic() < deadline and proc.poll() is None:
            states = ask_states(session, run["swarm"], timeout_s=1.0, counts=counts)
            if states:
                return states[0].tick
        raise RuntimeError("the plant did not answer plant/states")

    out: list[dict] = []
    try:
        tick()  # (the plant flies: every process has started, and run.json names them)
        roles = {
            f"{p['role']}-{p['id']}": p["pid"] for p in json.loads((run_dir / "run.json").read_text())["processes"]
        }
        for domain, rate_hz in enumerate(rates_hz):
            if rate_hz > 0:  # (0: the control, a domain nobody publishes on, watched all the same)
                bridges.append(start_bridge(scenario, run, domain, rate_hz))
                roles[f"ros2 {rate_hz:g} Hz"] = bridges[-1].pid
        roles["watcher"] = os.getpid()
        n_windows = 2 * windows * len(rates_hz) + 1  # unwatched first and last: each watched one has both neighbours
        for w in range(n_windows):
            domain = (w // 2) % len(rates_hz) if w % 2 else None
            received = [0]
            sub = session.declare_subscriber(f"{domain}/**", counter(received)) if domain is not None else None
            time.sleep(SETTLE_S)  # (a bench: the matching status reaches the bridge)
            t0, k0, cpu0, machine0 = time.monotonic(), tick(), cpu_s(roles), machine_ticks()
            time.sleep(window_s)
            t1, k1, cpu1, machine1 = time.monotonic(), tick(), cpu_s(roles), machine_ticks()
            if sub is not None:
                sub.undeclare()
            out.append(
                {
                    "window": w,
                    "watched_rate_hz": None if domain is None else rates_hz[domain],
                    "ticks_per_s": (k1 - k0) / (t1 - t0),
                    "received": received[0],
                    "wall_s": t1 - t0,
                    "cpu_s": {r: cpu1[r] - cpu0[r] for r in roles},
                    **{f"machine_{k}_percent": v for k, v in machine_shares(machine0, machine1).items()},
                }
            )
            print(json.dumps({"bench": "ros2_cost", "toggled": True, **out[-1]}), flush=True)
    finally:
        session.close()
        for bridge in bridges:
            bridge.send_signal(signal.SIGINT)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
        for bridge in bridges:
            bridge.communicate(timeout=60)
    if any(w["watched_rate_hz"] and w["received"] == 0 for w in out):
        raise RuntimeError("a watched window received nothing")
    return out


def cpu_s(roles: dict[str, int]) -> dict[str, float]:
    """Each process's CPU time so far (user + system, every thread), s, by role."""
    return {role: process_cpu_s(pid) for role, pid in roles.items()}


def machine_shares(before: list[int], after: list[int]) -> dict[str, float]:
    """What the machine's cores did between two ``machine_ticks()``, % of all of them:
    busy, idle (with iowait), stolen by the hypervisor."""
    d = [b - a for a, b in zip(before, after)]
    total = sum(d) or 1
    idle, steal = d[3] + d[4], d[7]
    return {
        "busy": 100.0 * (total - idle - steal) / total,
        "idle": 100.0 * idle / total,
        "steal": 100.0 * steal / total,
    }


def in_loop(role: str) -> bool:
    """Whether a process of the toggled run flies the loop (the plant and the agents)."""
    return role.startswith(("plant-", "agent-"))


def toggled_cost(windows: list[dict], rate_hz: float) -> dict:
    """The windows watched at ``rate_hz`` against their unwatched neighbours: the median of
    1 - a window's tick rate / its neighbours' mean, %, with its quartiles; and each
    process's CPU, % of a core, pooled over each kind of window (/proc counts in 10 ms
    ticks, too coarse for one 2 s window; the kinds alternate, so the machine's drift falls
    on both alike); the extra CPU of all of them, % of the machine."""
    watched = [k for k, w in enumerate(windows) if w["watched_rate_hz"] == rate_hz]
    neighbours = sorted({k + d for k in watched for d in (-1, 1)})
    costs = [
        100.0
        * (1.0 - windows[k]["ticks_per_s"] / (0.5 * (windows[k - 1]["ticks_per_s"] + windows[k + 1]["ticks_per_s"])))
        for k in watched
    ]

    def pooled(chosen: list[int]) -> dict[str, float]:
        wall_s = sum(windows[k]["wall_s"] for k in chosen)
        return {r: 100.0 * sum(windows[k]["cpu_s"][r] for k in chosen) / wall_s for r in windows[0]["cpu_s"]}

    def loop_us_per_tick(chosen: list[int]) -> float:  # the plant's and agents' CPU a tick
        ticks = sum(windows[k]["ticks_per_s"] * windows[k]["wall_s"] for k in chosen)
        return 1e6 * sum(windows[k]["cpu_s"][r] for k in chosen for r in windows[0]["cpu_s"] if in_loop(r)) / ticks

    on, off = pooled(watched), pooled(neighbours)
    loop_on, loop_off = loop_us_per_tick(watched), loop_us_per_tick(neighbours)
    return {
        "rate_hz": rate_hz,
        "cpu_percent_of_a_core": {r: {"unwatched": off[r], "watched": on[r]} for r in on},
        # off the loop (the bridges, the router: the loop's links are peer to peer, and this
        # watcher): what watching takes from the cores, % of the machine
        "off_loop_extra_cpu_percent_of_the_machine": sum(on[r] - off[r] for r in on if not in_loop(r))
        / (os.cpu_count() or 1),
        # the loop's own CPU a tick (the plant answers the bridge's queries), and its change, %
        "loop_cpu_us_per_tick": {"unwatched": loop_off, "watched": loop_on},
        "loop_cpu_per_tick_change_percent": 100.0 * (loop_on / loop_off - 1.0),
        "watched_ticks_per_s": statistics.median(windows[k]["ticks_per_s"] for k in watched),
        "unwatched_ticks_per_s": statistics.median(windows[k]["ticks_per_s"] for k in neighbours),
        "paired_cost_percent": statistics.median(costs),
        "cost_percent_quartiles": statistics.quantiles(costs, n=4) if len(costs) > 1 else costs * 3,
        "pairs": len(costs),
    }


def print_toggled(toggle: list[dict], rates_hz: list[float], window_s: float) -> None:
    costs = [toggled_cost(toggle, r) for r in rates_hz]
    rows = [
        {
            "rate": f"{c['rate_hz']:g} Hz",
            "n": c["pairs"],
            "off": c["unwatched_ticks_per_s"],
            "on": c["watched_ticks_per_s"],
            "cost": c["paired_cost_percent"],
            "q": "{:.1f} to {:.1f}".format(*c["cost_percent_quartiles"][::2]),
            "extra": c["off_loop_extra_cpu_percent_of_the_machine"],
            "loop": c["loop_cpu_per_tick_change_percent"],
        }
        for c in costs
    ]
    print_table(
        f"one lockstep corral up --headless of paper-sim, a corral ros2 per rate, watched in turn, {window_s:g} s",
        rows,
        "watched at=rate | n=n:d | ticks/s unwatched=off:.0f | watched=on:.0f | paired cost %=cost:.1f"
        " | quartiles %=q | off-loop CPU, % of the machine=extra:.2f | loop CPU a tick, %=loop:+.2f",
    )
    cpu_rows = [
        {
            "process": r,
            **{
                f"{c['rate_hz']:g}": c["cpu_percent_of_a_core"][r]["watched"]
                - c["cpu_percent_of_a_core"][r]["unwatched"]
                for c in costs
            },
            "off": costs[0]["cpu_percent_of_a_core"][r]["unwatched"],
        }
        for r in costs[0]["cpu_percent_of_a_core"]
    ]
    columns = "process | unwatched=off:.2f | " + " | ".join(f"extra at {r:g} Hz={r:g}:.2f" for r in rates_hz)
    print_table("CPU of each process, % of a core (unwatched, and what watching at each rate adds)", cpu_rows, columns)
    idle = statistics.median(w["machine_idle_percent"] for w in toggle)
    steal = statistics.median(w["machine_steal_percent"] for w in toggle)
    print(
        f"the machine's {os.cpu_count()} cores: idle {idle:.0f} %, stolen by the hypervisor {steal:.0f} %"
        " (medians of the windows)"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run (default 20)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--windows", type=int, default=16, help="watched windows a rate in the toggled run (0: none)")
    ap.add_argument(
        "--rates-hz",
        type=float,
        nargs="+",
        default=[10.0, 5.0, 0.0],
        help="the toggled run's bridges (10 5 0; 0: the control, a domain with no bridge, watched as the others)",
    )
    ap.add_argument("--window-s", type=float, default=2.0, help="wall seconds per toggled window (default 2)")
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    rtf: dict[str, list[float]] = {mode: [] for mode in MODES}
    finals: dict[str, dict] = {}
    cpu: dict[str, list[float]] = {}
    asked: dict[str, list[float]] = {mode: [] for mode in MODES}  # plant/states queries a wall second
    with tempfile.TemporaryDirectory() as tmp_name:
        for k in range(args.repeats):
            for mode in MODES:  # interleaved: a drift of the machine hits every mode alike
                s, bridge = run_once(mode, args.duration, Path(tmp_name))
                rtf[mode].append(s["real_time_factor"])
                finals[mode] = {uid: u["final_position_m"] for uid, u in s["uav"].items()}
                asked[mode].append(s["processes"]["plant"]["states_queries"] / s["wall_time_s"])
                line = {"bench": "ros2_cost", "repeat": k, "mode": mode, "real_time_factor": rtf[mode][-1]}
                line["plant_states_queries_per_s"] = asked[mode][-1]
                if bridge is not None:
                    cpu.setdefault(mode, []).append(bridge)
                    line["bridge_cpu_percent_of_a_core"] = bridge
                print(json.dumps(line), flush=True)
        toggle = toggled(args.rates_hz, args.windows, args.window_s, Path(tmp_name)) if args.windows else []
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
            "asked_hz": statistics.median(asked[mode]),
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
                "toggled": [toggled_cost(toggle, r) for r in args.rates_hz] if toggle else None,
            }
        )
    )
    if not args.json_only:
        columns = (
            "mode | RTF median=rtf_median:.2f | min=rtf_min:.2f | max=rtf_max:.2f | cost %=cost_percent:.1f"
            " | paired cost %=paired_cost_percent:.1f"
            " | bridge CPU % of a core=bridge_cpu:.1f | plant asked /s=asked_hz:.1f"
        )
        title = f"lockstep corral up --headless, paper-sim, {args.duration:g} s, median of {args.repeats}"
        print_table(title, rows, columns)
        print(f"final positions with a bridge vs alone: max difference {same:.1e} m")
        if toggle:
            print_toggled(toggle, args.rates_hz, args.window_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())

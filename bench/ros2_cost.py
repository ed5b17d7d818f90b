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

The DDS node (``corral ros2 --rmw dds``, :mod:`corral.ros2.dds`) is measured in the same
toggled run, side by side: one per rate of ``--dds-rates-hz`` (10, 0), each in a ROS domain
of its own (from ``DDS_DOMAIN``), watched in its turn by ``bench/ros2_dds_watcher.py``, a stock
rclpy subscriber of every topic in its own process (the rmw_zenoh bridges' watcher is this
process); 0 is again the control, a DDS domain with no node, watched as the others. DDS is
confined to loopback (``tests/ros2_env.py``: a Fast DDS profile of UDPv4 on 127.0.0.1,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``). ``--repeats 0`` runs the toggled run alone.

    python bench/ros2_cost.py [--duration 20] [--repeats 5] [--windows 16] [--window-s 2]
                              [--rates-hz 10 5 0] [--dds-rates-hz 10 0] [--json-only]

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
DDS_DOMAIN = 150  # the DDS nodes' ROS domains: 150 + their kind's index (none a test's)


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


def start_bridge(scenario: Path, run: dict, domain: int, rate_hz: float, rmw: str, env: dict) -> subprocess.Popen:
    """``corral ros2 --rmw RMW`` started by hand on the run's router, in ROS domain ``domain``,
    at ``rate_hz``; returned once it has printed its first line (its tokens are declared, or
    its rclpy node is up)."""
    argv = [sys.executable, "-m", "corral", "ros2", str(scenario), "--swarm", run["swarm"], "--rmw", rmw]
    argv += ["--connect", run["router"], "--domain", str(domain), "--rate-hz", f"{rate_hz:g}"]
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = proc.stdout.readline()
    if not line.startswith("ros2: node"):
        raise RuntimeError(f"corral ros2 --rmw {rmw} --rate-hz {rate_hz:g} did not start: {line!r}")
    return proc


class ZenohWatch:
    """The rmw_zenoh bridge's watcher: this process's subscriber on a domain's every key."""

    def __init__(self, session, domain: int) -> None:
        self.session, self.domain, self.sub, self.received = session, domain, None, [0]

    def on(self) -> None:
        self.received = [0]
        self.sub = self.session.declare_subscriber(f"{self.domain}/**", counter(self.received))

    def off(self) -> int:
        self.sub.undeclare()
        return self.received[0]


class DdsWatch:
    """The DDS node's watcher: ``bench/ros2_dds_watcher.py``, a stock rclpy subscriber of every
    topic in its own process, in ROS domain ``domain``."""

    def __init__(self, domain: int, env: dict, control: bool) -> None:
        argv = [sys.executable, str(ROOT / "bench" / "ros2_dds_watcher.py"), *(["--no-publisher"] if control else [])]
        env = env | {"ROS_DOMAIN_ID": str(domain)}
        self.proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if self.proc.stdout.readline().strip() != "ready":  # (its start is not in a window)
            raise RuntimeError("the DDS watcher did not start")

    def _say(self, command: str) -> str:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().strip()
        if not answer.startswith(command):
            raise RuntimeError(f"the DDS watcher answered {answer!r} to {command}")
        return answer

    def on(self) -> None:
        self._say("on")

    def off(self) -> int:
        return int(self._say("off").split()[1])

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(60)


def label(kind: tuple[str, float]) -> str:
    """A watched kind of window: ``10 Hz zenoh``, ``0 Hz dds`` (0: the control)."""
    return f"{kind[1]:g} Hz {kind[0]}"


def toggled(kinds: list[tuple[str, float]], windows: int, window_s: float, tmp: Path) -> list[dict]:
    """One lockstep ``corral up`` of paper-sim with one ``corral ros2 --rmw RMW`` per kind
    (rmw, rate), each in its own ROS domain, watched in turn (the module docstring):
    unwatched, the first kind's domain, unwatched, the next's, ... ``windows`` watched
    windows a kind. Per window: the kind watched (None: none), ticks a second, messages
    received, each process's CPU."""
    import signal

    from corral.net.plant_states import ask_states
    from corral.net.receive import Counts

    sys.path.insert(0, str(ROOT / "tests"))
    from ros2_env import loopback_env

    run_dir = tmp / f"run-toggled-{time.monotonic_ns()}"
    env = loopback_env(tmp / "dds", DDS_DOMAIN)  # DDS on loopback only (a bench stays on 127.0.0.1)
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
    watches: list = []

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
        for k, (rmw, rate_hz) in enumerate(kinds):
            domain = k if rmw == "zenoh" else DDS_DOMAIN + k
            if rate_hz > 0:  # (0: the control, a domain nobody publishes on, watched all the same)
                bridges.append(start_bridge(scenario, run, domain, rate_hz, rmw, env))
                roles[f"ros2 {label((rmw, rate_hz))}"] = bridges[-1].pid
            if rmw == "zenoh":
                watches.append(ZenohWatch(session, domain))
            else:
                watches.append(DdsWatch(domain, env, control=rate_hz == 0))
                roles[f"dds watcher {label((rmw, rate_hz))}"] = watches[-1].proc.pid
        roles["watcher"] = os.getpid()
        n_windows = 2 * windows * len(kinds) + 1  # unwatched first and last: each watched one has both neighbours
        for w in range(n_windows):
            k = (w // 2) % len(kinds) if w % 2 else None
            if k is not None:
                watches[k].on()
            time.sleep(SETTLE_S)  # (a bench: the matching status reaches the bridge)
            t0, k0, cpu0, machine0 = time.monotonic(), tick(), cpu_s(roles), machine_ticks()
            time.sleep(window_s)
            t1, k1, cpu1, machine1 = time.monotonic(), tick(), cpu_s(roles), machine_ticks()
            received = watches[k].off() if k is not None else 0
            out.append(
                {
                    "window": w,
                    "watched_rmw": None if k is None else kinds[k][0],
                    "watched_rate_hz": None if k is None else kinds[k][1],
                    "ticks_per_s": (k1 - k0) / (t1 - t0),
                    "received": received,
                    "wall_s": t1 - t0,
                    "cpu_s": {r: cpu1[r] - cpu0[r] for r in roles},
                    **{f"machine_{name}_percent": v for name, v in machine_shares(machine0, machine1).items()},
                }
            )
            print(json.dumps({"bench": "ros2_cost", "toggled": True, **out[-1]}), flush=True)
    finally:
        session.close()
        for watch in watches:
            if isinstance(watch, DdsWatch):
                watch.close()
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


def toggled_cost(windows: list[dict], kind: tuple[str, float]) -> dict:
    """The windows watched at ``rate_hz`` against their unwatched neighbours: the median of
    1 - a window's tick rate / its neighbours' mean, %, with its quartiles; and each
    process's CPU, % of a core, pooled over each kind of window (/proc counts in 10 ms
    ticks, too coarse for one 2 s window; the kinds alternate, so the machine's drift falls
    on both alike); the extra CPU of all of them, % of the machine."""
    rmw, rate_hz = kind
    watched = [k for k, w in enumerate(windows) if (w["watched_rmw"], w["watched_rate_hz"]) == kind]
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
        "rmw": rmw,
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


def print_toggled(toggle: list[dict], kinds: list[tuple[str, float]], window_s: float) -> None:
    costs = [toggled_cost(toggle, kind) for kind in kinds]
    rows = [
        {
            "rate": label((c["rmw"], c["rate_hz"])),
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
                label((c["rmw"], c["rate_hz"])): c["cpu_percent_of_a_core"][r]["watched"]
                - c["cpu_percent_of_a_core"][r]["unwatched"]
                for c in costs
            },
            "off": costs[0]["cpu_percent_of_a_core"][r]["unwatched"],
        }
        for r in costs[0]["cpu_percent_of_a_core"]
    ]
    columns = "process | unwatched=off:.2f | " + " | ".join(f"extra at {label(k)}={label(k)}:.2f" for k in kinds)
    print_table("CPU of each process, % of a core (unwatched, and what watching at each rate adds)", cpu_rows, columns)
    idle = statistics.median(w["machine_idle_percent"] for w in toggle)
    steal = statistics.median(w["machine_steal_percent"] for w in toggle)
    print(
        f"the machine's {os.cpu_count()} cores: idle {idle:.0f} %, stolen by the hypervisor {steal:.0f} %"
        " (medians of the windows)"
    )


def between_runs(rtf: dict, cpu: dict, asked: dict, finals: dict) -> tuple[list[dict], float]:
    """The between-runs table's rows (one a mode) and the largest difference of a final
    position from the run alone's, m."""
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
    return rows, same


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
    ap.add_argument(
        "--dds-rates-hz",
        type=float,
        nargs="*",
        default=[10.0, 0.0],
        help="the toggled run's DDS nodes (corral ros2 --rmw dds; 10 0; 0: the control, a DDS domain with no node, "
        "watched by the DDS watcher as the others)",
    )
    ap.add_argument("--window-s", type=float, default=2.0, help="wall seconds per toggled window (default 2)")
    ap.add_argument("--json-only", action="store_true")
    args = ap.parse_args()
    kinds = [("zenoh", r) for r in args.rates_hz] + [("dds", r) for r in args.dds_rates_hz]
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
        toggle = toggled(kinds, args.windows, args.window_s, Path(tmp_name)) if args.windows else []
    rows, same = between_runs(rtf, cpu, asked, finals) if args.repeats else ([], None)
    print(
        json.dumps(
            {
                "bench": "ros2_cost",
                "scenario": "paper-sim",
                "sim_s": args.duration,
                "repeats": args.repeats,
                "rows": rows,
                "max_final_position_difference_m": same,
                "toggled": [toggled_cost(toggle, kind) for kind in kinds] if toggle else None,
            }
        )
    )
    if not args.json_only and rows:
        columns = (
            "mode | RTF median=rtf_median:.2f | min=rtf_min:.2f | max=rtf_max:.2f | cost %=cost_percent:.1f"
            " | paired cost %=paired_cost_percent:.1f"
            " | bridge CPU % of a core=bridge_cpu:.1f | plant asked /s=asked_hz:.1f"
        )
        title = f"lockstep corral up --headless, paper-sim, {args.duration:g} s, median of {args.repeats}"
        print_table(title, rows, columns)
        print(f"final positions with a bridge vs alone: max difference {same:.1e} m")
    if not args.json_only and toggle:
        print_toggled(toggle, kinds, args.window_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())

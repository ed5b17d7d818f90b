"""The cost of a process per UAV as the swarm grows, beside the transport floor and corral sim.

For each N (``--sizes``; N = 4 is ``topologies/paper-sim.toml``, the others ``bench/swarm.py``'s
scenarios at its rates: 100 Hz control, 2 ms physics), in one run:

- ``corral up --clock lockstep --headless`` (the shipped defaults, ``--links auto``): CPU per
  tick of each kind of process (agent: the mean per agent; plant; router; supervisor) over a
  window of ``--window`` s of wall time once it flies (ticks from the plant's ``plant/states``
  at the window's ends), and the same per UAV-tick in all; the lockstep real-time factor;
  the time from the command to the first tick (start-up); resident memory per agent (median);
- the transport floor for the same N and pattern (:mod:`bench.floor`: peers up to
  :data:`corral.net.session.PEER_MAX_UAVS` UAVs, routed above, as ``--links auto``; puts not
  express, as :func:`corral.net.session.hot_publisher`);
- ``corral sim``: CPU per UAV-tick (two durations differenced, so start-up cancels);
- with ``--realtime-sizes``: ``corral up --clock realtime`` for ``--realtime-s`` s: control
  latency p50 / p99, the share of UAV-ticks on any failsafe step, violations, consensus; then
  another realtime up: an agent's CPU per tick over ``--window`` s of flight (and against its
  lockstep cost at that N, when measured), and per second over ``--window`` s paused.

    python bench/scale.py [--sizes 4,16,64,128] [--realtime-sizes 16,64] [--window 4]
        [--share-delay-ticks D] [--plot docs/benches/scale.png] [--json]

``--share-delay-ticks``: every scenario's ``[clock] share_delay_ticks`` (the floor then flies
its ``-lagged`` pattern, command k on the shares of k - 1).

Prints one JSON line (with the date, the CPU, and the machine's load before the run), then a
table; ``--plot`` draws CPU per UAV-tick against N on log-log axes.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import platform
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.floor import run_one as floor_row  # noqa: E402
from bench.proc_cpu import process_cpu_s  # noqa: E402
from bench.runtime import rss_kb, run_up, scenario_path  # noqa: E402
from bench.table import print_table  # noqa: E402
from corral.net.session import PEER_MAX_UAVS  # noqa: E402

RATE_HZ = 100.0
SIM_S = (2.0, 6.0)  # corral sim's two durations
START_S = 600.0  # longest wait for a lockstep up to fly


def _cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def sim_cost(path: Path, n: int, tmp: Path) -> dict:
    """corral sim's CPU per UAV-tick and real-time factor (the longer run's)."""
    cpu, rtf = [], None
    for duration in SIM_S:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        argv = [sys.executable, "-m", "corral", "sim", str(path), "--duration", str(duration)]
        argv += ["--summary", str(tmp / "sim.json"), "--quiet"]
        subprocess.run(argv, cwd=ROOT, check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
        rtf = json.loads((tmp / "sim.json").read_text())["real_time_factor"]
    ticks = (SIM_S[1] - SIM_S[0]) * RATE_HZ
    return {"sim_per_uav_tick_us": (cpu[1] - cpu[0]) / (n * ticks) * 1e6, "sim_rtf": rtf}


def _tick(session, swarm: str) -> int | None:
    from corral import keys
    from corral.codec import decoder
    from corral.messages import StateSnapshot
    from corral.net.receive import get

    for snap in get(session, keys.plant_states(swarm), decoder(StateSnapshot), timeout_s=2.0):
        if snap.states:
            return snap.states[0].tick
    return None


def _cpu(pids: dict[str, list[int]]) -> dict[str, float]:
    out = {}
    for role, ps in pids.items():
        total = 0.0
        for pid in ps:
            with contextlib.suppress(FileNotFoundError, ProcessLookupError):
                total += process_cpu_s(pid)
        out[role] = total
    return out


def up_cost(path: Path, n: int, window_s: float, tmp: Path, clock: str = "lockstep") -> dict:
    """A corral up's CPU per tick by kind of process, over a window of its flight; realtime,
    also the agents' CPU per second over a window paused (``corral edit pause``)."""
    import zenoh

    from corral.net.session import client_config
    from corral.up.run_dir import read_run

    run_dir = tmp / f"up-{n}-{clock}"
    argv = [sys.executable, "-m", "corral", "up", str(path), "--clock", clock, "--headless"]
    argv += ["--duration", "100000", "--run-dir", str(run_dir)]
    t_start = time.monotonic()
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + START_S
        while not (run_dir / "run.json").exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"corral up of {n} UAVs did not start: {proc.stderr.read().decode()[-2000:]}")
            time.sleep(0.2)  # (bench: polling a file another process writes)
        run = read_run(run_dir)
        with zenoh.open(client_config(run.router)) as session:
            tick = None
            while not tick:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"corral up of {n} UAVs did not fly")
                tick = _tick(session, run.swarm)
            start_up_s = time.monotonic() - t_start
            run = read_run(run_dir)
            pids: dict[str, list[int]] = {"supervisor": [proc.pid]}
            for p in run.processes:
                pids.setdefault(p.role, []).append(p.pid)
            t0, tick0, cpu0 = time.monotonic(), _tick(session, run.swarm), _cpu(pids)
            time.sleep(window_s)  # (bench: the window of wall time the CPU is measured over)
            t1, tick1, cpu1 = time.monotonic(), _tick(session, run.swarm), _cpu(pids)
            paused_ms_s = _paused_agent_ms_per_s(run_dir, pids["agent"], window_s) if clock == "realtime" else None
        rss = [kb for kb in (rss_kb(pid) for pid in pids.get("agent", [])) if kb is not None]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    ticks = tick1 - tick0
    per_tick = {role: (cpu1[role] - cpu0[role]) / ticks * 1e6 for role in cpu0}
    return {
        "up_rtf": ticks / ((t1 - t0) * RATE_HZ),
        "up_agent_us": per_tick.get("agent", 0.0) / n,
        "up_plant_us": per_tick.get("plant", 0.0),
        "up_router_us": per_tick.get("router", 0.0),
        "up_supervisor_us": per_tick["supervisor"],
        "up_per_uav_tick_us": sum(per_tick.values()) / n,
        "start_up_s": start_up_s,
        "agent_rss_mb": statistics.median(rss) / 1024 if rss else None,
        "paused_agent_ms_per_s": paused_ms_s,
    }


def _paused_agent_ms_per_s(run_dir: Path, agents: list[int], window_s: float) -> float:
    """Pause the run, wait 1 s, the agents' mean CPU per second over ``window_s``; resume."""
    edit = [sys.executable, "-m", "corral", "edit", "--run-dir", str(run_dir)]
    subprocess.run([*edit, "pause"], cwd=ROOT, check=True, capture_output=True)
    time.sleep(1.0)  # (bench: the last ticks in flight settle)
    t0, cpu0 = time.monotonic(), _cpu({"agent": agents})["agent"]
    time.sleep(window_s)  # (bench: the window of wall time the CPU is measured over)
    t1, cpu1 = time.monotonic(), _cpu({"agent": agents})["agent"]
    subprocess.run([*edit, "resume"], cwd=ROOT, check=True, capture_output=True)
    return (cpu1 - cpu0) / len(agents) / (t1 - t0) * 1e3


def realtime_row(path: Path, n: int, duration_s: float, tmp: Path) -> dict:
    summary, _ = run_up(path, "realtime", duration_s, tmp)
    plant = summary["processes"]["plant"]
    lat = summary["control_latency_us"]
    return {
        "n": n,
        "p50_ms": lat["p50"] / 1000,
        "p99_ms": lat["p99"] / 1000,
        "failsafe_pct": 100 * plant["failsafe_ticks"] / (n * duration_s * RATE_HZ),
        "violations": summary["violations"],
        "consensus_s": summary.get("time_to_consensus_s"),
    }


def plot(rows: list[dict], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["n"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=100)
    for key, label, style in [
        ("up_per_uav_tick_us", "corral up, every process", "o-"),
        ("up_agent_us", "corral up, one agent", "s-"),
        ("floor_per_uav_tick_us", "transport floor, every process", "o--"),
        ("floor_agent_us", "transport floor, one agent", "s--"),
        ("sim_per_uav_tick_us", "corral sim", "^-"),
    ]:
        ax.plot(n, [r[key] for r in rows], style, label=label)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("UAVs")
    ax.set_ylabel("CPU per UAV-tick, µs")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4,16,64,128")
    ap.add_argument("--realtime-sizes", default="16,64")
    ap.add_argument("--realtime-s", type=float, default=20.0)
    ap.add_argument("--window", type=float, default=4.0)
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--share-delay-ticks", type=int, default=0, help="the scenarios' [clock] share_delay_ticks")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    delay = args.share_delay_ticks
    load = os.getloadavg()
    rows, realtime = [], []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for n in [int(x) for x in args.sizes.split(",") if x]:
            path = scenario_path(n, tmp, delay)
            row = {"n": n, **up_cost(path, n, args.window, tmp), **sim_cost(path, n, tmp)}
            links = "peer" if n <= PEER_MAX_UAVS else "routed"
            floor = floor_row(n, f"{links}-{'lagged' if delay else 'batched'}", 2.0, args.window)
            row |= {"floor_agent_us": floor["agent_us_per_tick"], "floor_per_uav_tick_us": floor["per_uav_tick_us"]}
            row |= {"floor_rtf": floor["real_time_factor"]}
            row["up_over_floor"] = row["up_per_uav_tick_us"] / row["floor_per_uav_tick_us"]
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
        for n in [int(x) for x in args.realtime_sizes.split(",") if x]:
            path = scenario_path(n, tmp, delay)
            row = realtime_row(path, n, args.realtime_s, tmp)
            cost = up_cost(path, n, args.window, tmp, clock="realtime")
            row |= {"agent_us": cost["up_agent_us"], "paused_agent_ms_per_s": cost["paused_agent_ms_per_s"]}
            lockstep = next((r for r in rows if r["n"] == n), None)
            row["agent_over_lockstep"] = row["agent_us"] / lockstep["up_agent_us"] if lockstep else None
            realtime.append(row)
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = {"bench": "scale", "share_delay_ticks": delay, "date": when, "cpu": _cpu_model(), "cores": os.cpu_count()}
    head["load_before"] = load
    print(json.dumps({**head, "lockstep": rows, "realtime": realtime}))
    if args.plot is not None:
        plot(rows, args.plot, f"lockstep at 100 Hz, {os.cpu_count()} cores ({_cpu_model()}), {when}")
    if not args.json:
        print_table(
            "lockstep (CPU µs per tick; agent: per agent; up/floor: per UAV-tick of every process)",
            rows,
            "N=n:d | up RTF=up_rtf:.2f | agent=up_agent_us:.0f | plant=up_plant_us:.0f | router=up_router_us:.0f"
            " | superv.=up_supervisor_us:.0f | up=up_per_uav_tick_us:.0f | floor=floor_per_uav_tick_us:.0f"
            " | up/floor=up_over_floor:.2f | floor RTF=floor_rtf:.2f | sim=sim_per_uav_tick_us:.0f"
            " | start s=start_up_s:.1f | agent MB=agent_rss_mb:.0f",
        )
        if realtime:
            print_table(
                "realtime",
                realtime,
                "N=n:d | p50 ms=p50_ms:.2f | p99 ms=p99_ms:.2f | failsafe %=failsafe_pct:.4f"
                " | violations:d | consensus s=consensus_s:.1f | agent us/tick=agent_us:.0f"
                " | / lockstep=agent_over_lockstep:.2f | paused agent ms/s=paused_agent_ms_per_s:.2f",
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

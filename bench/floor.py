"""The transport floor: corral's lockstep message pattern with nothing else in it, per Zenoh set-up.

N agent processes, one plant process and one ``corral router``, on this machine. Each tick the
plant puts N states (``uav/<i>/state``, 400 bytes) and waits for N commands; agent i, on its
state, puts its share (``uav/<i>/share``, 90 bytes), waits for the shares of the same tick
from its two in-neighbours of a ring (i - 1 and i + 1; one subscriber each, never a wildcard)
and puts its command (``uav/<i>/cmd``, 100 bytes). No law, no physics, no decoding: what is
left is the cost of the wire itself, which is what ``corral up``'s lockstep run is held to.

Variants (``--variants``; each a set of the knobs a corral process has):

- ``naive``: Zenoh's defaults: its default runtime (``ZENOH_RUNTIME`` unset), peers linked all
  to all, callback subscribers on a Python thread each (zenoh-python's default), express puts;
- ``peer``: corral's session runtime (:data:`corral.net.session.LOOP_RUNTIME`, two threads),
  peers, callbacks on a thread each, express;
- ``routed``: the same, every process a client of the router (what ``corral up`` does above
  :data:`corral.net.session.PEER_MAX_UAVS` UAVs);
- ``direct``: routed, callbacks run on Zenoh's own thread (``indirect=False``): no Python
  thread per subscriber, no hand-off per sample;
- ``batched``: direct, and puts not express: Zenoh may put several messages of a link in one
  batch (one write, one wake-up at the other end).
- ``fifo``: routed, each agent on one thread, blocking on its state's channel, then on each
  neighbour's;
- ``peer-batched``, ``routed-batched``: callbacks on a thread each, puts not express: what
  ``corral up`` does (:func:`corral.net.session.hot_publisher`);
- ``peer-lagged``, ``routed-lagged``: the same with ``[clock] share_delay_ticks = 1``: the
  command of tick k on the shares of tick k - 1, so an agent waits for nothing after its state;
- ``routed-pinned``: routed-batched, each agent's threads on one core (i mod cores).

CPU is every process's user + system time over the timed window (``--duration`` s after
``--warmup`` s), per tick: per agent (the mean over the agents), the plant, the router; the
real-time factor is ticks flown over ticks due at 100 Hz. Rows and variants interleave.

    python bench/floor.py [--sizes 4,16,64] [--variants naive,peer,routed,direct,batched]
        [--duration 5] [--warmup 2] [--repeats 1] [--json]

Prints one JSON line per (size, variant, repeat), then a table (not with --json).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple, Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.proc_cpu import process_cpu_s  # noqa: E402
from bench.table import print_table  # noqa: E402

RATE_HZ = 100.0
STATE_B, SHARE_B, CMD_B = 400, 90, 100
END_TICK = 2**62  # (a state of this tick: the run is over)
SWARM = "floor"


class Variant(NamedTuple):
    runtime: Optional[str]  # ZENOH_RUNTIME: None unset, "loop" corral's
    routed: bool  # clients of the router (else peers)
    indirect: Optional[bool]  # callbacks on a Python thread each; False: on Zenoh's; None: FIFO, main thread
    express: bool
    lag: int = 0  # the command of tick k on the shares of tick k - lag ([clock] share_delay_ticks)
    pin: bool = False  # each agent's threads on one core (i mod cores)


# (Everything on one Zenoh thread, transmission handed over too, with congestion "drop" so that
# a put cannot wait for its own thread, stalled a routed swarm of 16 at its first tick: left out.)
VARIANTS = {
    "naive": Variant(None, False, True, True),
    "peer": Variant("loop", False, True, True),
    "routed": Variant("loop", True, True, True),
    "direct": Variant("loop", True, False, True),
    "batched": Variant("loop", True, False, False),
    "fifo": Variant("loop", True, None, True),
    # what corral up does now (corral.net.session.hot_publisher: puts not express), peers or
    # routed; "-lagged": with [clock] share_delay_ticks = 1
    "peer-batched": Variant("loop", False, True, False),
    "routed-batched": Variant("loop", True, True, False),
    "peer-lagged": Variant("loop", False, True, False, lag=1),
    "routed-lagged": Variant("loop", True, True, False, lag=1),
    "routed-pinned": Variant("loop", True, True, False, pin=True),
}


def _payload(tick: int, size: int) -> bytes:
    return tick.to_bytes(8, "little") + bytes(size - 8)


def _tick(payload) -> int:
    return int.from_bytes(payload.to_bytes()[:8], "little")


def _session(router: str, routed: bool):
    import zenoh

    from corral.net.session import ZenohOptions, zenoh_config

    return zenoh.open(zenoh_config(ZenohOptions(connect=(router,)), default_mode="client" if routed else "peer"))


def _publisher(session, key: str, express: bool):
    import zenoh

    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=express)


def _subscribe(session, key: str, callback, indirect: bool):
    import zenoh

    return session.declare_subscriber(key, zenoh.handlers.Callback(callback, indirect=indirect))


def agent(i: int, n: int, router: str, variant: str) -> None:
    """Agent i: on state k, share k; on both in-neighbours' shares k, command k."""

    _, routed, indirect, express, lag, pin = VARIANTS[variant]
    if pin:  # (before the session: its threads inherit the mask)
        os.sched_setaffinity(0, {i % os.cpu_count()})
    lock, stop = threading.Lock(), threading.Event()
    state = {"tick": -1, "got": {}, "sent": -1}
    neighbours = sorted({(i - 1) % n, (i + 1) % n} - {i})
    if indirect is None:
        return _fifo_agent(i, neighbours, router, express)
    with _session(router, routed) as s:
        share_pub = _publisher(s, f"{SWARM}/uav/{i}/share", express)
        cmd_pub = _publisher(s, f"{SWARM}/uav/{i}/cmd", express)

        def maybe_command() -> None:
            k = state["tick"]
            if k > state["sent"] and all(state["got"].get(j, -1) >= k - lag for j in neighbours):
                state["sent"] = k
                cmd_pub.put(_payload(k, CMD_B))

        def on_state(sample) -> None:
            k = _tick(sample.payload)
            if k == END_TICK:
                stop.set()
                return
            with lock:
                if k > state["tick"]:
                    state["tick"] = k
                    share_pub.put(_payload(k, SHARE_B))
                maybe_command()

        def on_share(j):
            def handler(sample) -> None:
                with lock:
                    state["got"][j] = max(state["got"].get(j, -1), _tick(sample.payload))
                    maybe_command()

            return handler

        subs = [_subscribe(s, f"{SWARM}/uav/{j}/share", on_share(j), indirect) for j in neighbours]
        subs.append(_subscribe(s, f"{SWARM}/uav/{i}/state", on_state, indirect))
        token = s.liveliness().declare_token(f"{SWARM}/alive/agent/{i}")
        print("ready", flush=True)
        stop.wait()
        del token, subs


def _fifo_agent(i: int, neighbours: list[int], router: str, express: bool) -> None:
    """Agent i on one thread: block on its state, put the share, block on each in-neighbour's
    channel until its share of the tick is there, put the command (no callback, no thread)."""
    import zenoh

    with _session(router, True) as s:
        share_pub = _publisher(s, f"{SWARM}/uav/{i}/share", express)
        cmd_pub = _publisher(s, f"{SWARM}/uav/{i}/cmd", express)
        fifo = zenoh.handlers.FifoChannel(64)
        shares = {j: s.declare_subscriber(f"{SWARM}/uav/{j}/share", fifo) for j in neighbours}
        state = s.declare_subscriber(f"{SWARM}/uav/{i}/state", fifo)
        token = s.liveliness().declare_token(f"{SWARM}/alive/agent/{i}")
        got = dict.fromkeys(neighbours, -1)
        print("ready", flush=True)
        while True:
            k = _tick(state.recv().payload)
            if k == END_TICK:
                break
            share_pub.put(_payload(k, SHARE_B))
            for j, sub in shares.items():
                while got[j] < k:
                    got[j] = max(got[j], _tick(sub.recv().payload))
            cmd_pub.put(_payload(k, CMD_B))
        del token


def plant(n: int, router: str, variant: str, warmup_s: float, duration_s: float) -> None:
    """Tick as fast as the agents answer; print the window's start and its ticks."""

    _, routed, indirect, express, _, _ = VARIANTS[variant]
    indirect = True if indirect is None else indirect  # (the plant keeps its callbacks)
    got, cond = [-1] * n, threading.Condition()
    with _session(router, routed) as s:
        pubs = [_publisher(s, f"{SWARM}/uav/{i}/state", express) for i in range(n)]

        def on_cmd(i):
            def handler(sample) -> None:
                with cond:
                    got[i] = max(got[i], _tick(sample.payload))
                    cond.notify()

            return handler

        subs = [_subscribe(s, f"{SWARM}/uav/{i}/cmd", on_cmd(i), indirect) for i in range(n)]
        k, t0, window = 0, time.monotonic(), None
        while True:
            now = time.monotonic()
            if window is None and now - t0 >= warmup_s:
                window = (now, k)
                print(f"window {k}", flush=True)
            elif window is not None and now - window[0] >= duration_s:
                print(f"done {k - window[1]} {now - window[0]:.6f}", flush=True)
                break
            for pub in pubs:
                pub.put(_payload(k, STATE_B))
            deadline = time.monotonic() + (60.0 if k == 0 else 5.0)  # (tick 0: until every link is up)
            with cond:
                while min(got) < k:  # (a put that found no subscriber yet is re-sent)
                    if not cond.wait(0.2):
                        if time.monotonic() > deadline:
                            raise SystemExit(f"tick {k}: no command from {[i for i in range(n) if got[i] < k]}")
                        for i in range(n):
                            if got[i] < k:
                                pubs[i].put(_payload(k, STATE_B))
            k += 1
        for pub in pubs:  # the end of the run
            pub.put(_payload(END_TICK, STATE_B))
        del subs


def _env(variant: str) -> dict[str, str]:
    from corral.net.session import LOOP_RUNTIME

    env = {k: v for k, v in os.environ.items() if k != "ZENOH_RUNTIME"}
    runtime = VARIANTS[variant][0]
    if runtime is not None:
        env["ZENOH_RUNTIME"] = LOOP_RUNTIME if runtime == "loop" else runtime
    return env


def run_one(n: int, variant: str, warmup_s: float, duration_s: float) -> dict:
    from corral.net.session import free_port

    port = free_port()
    router_ep = f"tcp/127.0.0.1:{port}"
    env = _env(variant)
    me = [sys.executable, __file__]
    router = subprocess.Popen([sys.executable, "-m", "corral", "router", "--listen", router_ep], env=env, cwd=ROOT)
    agents: list[subprocess.Popen] = []
    try:
        time.sleep(0.5)  # (bench only: the router's port opens; the agents retry their connect anyway)
        for i in range(n):
            agents.append(
                subprocess.Popen(
                    [
                        *me,
                        "--role",
                        "agent",
                        "--i",
                        str(i),
                        "--n",
                        str(n),
                        "--router",
                        router_ep,
                        "--variants",
                        variant,
                    ],
                    env=env,
                    stdout=subprocess.PIPE,
                    text=True,
                )
            )
        for a in agents:
            assert a.stdout.readline().strip() == "ready"
        argv = [*me, "--role", "plant", "--n", str(n), "--router", router_ep, "--variants", variant]
        argv += ["--warmup", str(warmup_s), "--duration", str(duration_s)]
        p = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, text=True)
        pids = {"router": [router.pid], "plant": [p.pid], "agent": [a.pid for a in agents]}
        line = p.stdout.readline().split()
        if not line or line[0] != "window":
            raise SystemExit(f"N={n} {variant}: the plant did not start its window")
        before = {kind: [process_cpu_s(pid) for pid in ps] for kind, ps in pids.items()}
        done = p.stdout.readline().split()
        after = {kind: [process_cpu_s(pid) for pid in ps] for kind, ps in pids.items()}
        p.wait(timeout=30)
        ticks, wall_s = int(done[1]), float(done[2])
        cpu = {kind: sum(after[kind]) - sum(before[kind]) for kind in pids}
        return {
            "n": n,
            "variant": variant,
            "ticks": ticks,
            "real_time_factor": round(ticks / (wall_s * RATE_HZ), 3),
            "agent_us_per_tick": round(cpu["agent"] / n / ticks * 1e6, 1),
            "plant_us_per_tick": round(cpu["plant"] / ticks * 1e6, 1),
            "router_us_per_tick": round(cpu["router"] / ticks * 1e6, 1),
            "per_uav_tick_us": round(sum(cpu.values()) / n / ticks * 1e6, 1),
        }
    finally:
        deadline = time.monotonic() + 5.0  # (the agents leave on the plant's end; else they are ended)
        for proc in [*agents, router]:
            if proc is not router:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--role", choices=["agent", "plant"], default=None)
    ap.add_argument("--i", type=int, default=0)
    ap.add_argument("--n", type=int, default=0)
    ap.add_argument("--router", default="")
    ap.add_argument("--sizes", default="4,16,64")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--warmup", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.role == "agent":
        return agent(args.i, args.n, args.router, args.variants)
    if args.role == "plant":
        return plant(args.n, args.router, args.variants, args.warmup, args.duration)
    rows = []
    for _ in range(args.repeats):
        for n in [int(x) for x in args.sizes.split(",")]:
            for variant in args.variants.split(","):
                row = run_one(n, variant, args.warmup, args.duration)
                print(json.dumps(row), flush=True)
                rows.append(row)
    if not args.json:
        merged: dict[tuple, list[dict]] = {}
        for r in rows:
            merged.setdefault((r["n"], r["variant"]), []).append(r)
        medians = [
            {k: statistics.median(r[k] for r in rs) if k not in ("n", "variant") else rs[0][k] for k in rs[0]}
            for rs in merged.values()
        ]
        print_table(
            f"the transport floor, lockstep at {RATE_HZ:.0f} Hz (medians of {args.repeats}; CPU us per tick)",
            medians,
            "N=n:d | variant | RTF=real_time_factor:.2f | agent=agent_us_per_tick:.0f | plant=plant_us_per_tick:.0f"
            " | router=router_us_per_tick:.0f | per UAV-tick=per_uav_tick_us:.0f",
        )


if __name__ == "__main__":
    main()

"""Does an open dashboard slow the control loop? Lockstep real-time factor of
``corral up SCENARIO --clock lockstep --duration 10`` headless against with the dashboard
open in headless Chromium, median of REPEATS each, interleaved, for each size of
``--sizes`` (4: topologies/paper-sim.toml; N: ``corral new N`` at paper-sim's rates,
bench/runtime.py).

So that the page is connected for the whole measured stretch, every run is paused (the
supervisor's Pause edit) as soon as the plant is up; with the dashboard, a Chromium page
then opens the URL and waits until it shows the four UAVs and a sim time; then the run is
resumed. The real-time factor is simulated seconds over wall seconds from the resume to
the last state, measured by this script's own Zenoh client on ``uav/1/state`` (the same
listener in both modes); the plant's own figure (which includes start-up and the pause)
is printed too.

    python bench/dashboard_speed.py [--sizes 4,16,64] [--repeats 3] [--duration 10] [--json-only]
        [--client chromium|bare|none] [--browser-nice N] [--viewport WxH] [--scale S]

Prints one JSON line per size, then a table. The diagnosis options separate the dashboard process's
own cost (``--client bare``: a websocket client that takes every update and draws nothing)
from the browser's: Chromium here renders WebGL in software (SwiftShader) on the swarm's
CPUs, and viser's client renders continuously while scene updates arrive.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import zenoh  # noqa: E402

from bench.runtime import scenario_path  # noqa: E402
from bench.swarm import start_up  # noqa: E402
from corral import keys  # noqa: E402
from corral.codec import decoder  # noqa: E402
from corral.commands.edit import send  # noqa: E402
from corral.messages import Pause, State  # noqa: E402
from corral.net.session import client_config, free_port  # noqa: E402
from tests.procs import CHROMIUM, CHROMIUM_ARGS  # noqa: E402  (the flags the browser tests use)

SCENARIO = ROOT / "topologies" / "paper-sim.toml"
TIMEOUT_S = 60.0


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def renice_browser(niceness: int) -> None:
    """Lower the priority of every thread of the Chromium processes this script started
    (browser, zygotes, GPU and renderer processes; Linux niceness is per thread)."""
    for pid in descendants(os.getpid()):
        try:
            if not Path(f"/proc/{pid}/comm").read_text().strip().startswith("chrom"):
                continue
            for task in Path(f"/proc/{pid}/task").iterdir():
                if niceness >= 20:  # SCHED_IDLE: only when nothing else wants the CPU
                    os.sched_setscheduler(int(task.name), os.SCHED_IDLE, os.sched_param(0))
                else:
                    os.setpriority(os.PRIO_PROCESS, int(task.name), niceness)
        except OSError:
            pass


def wait_until(predicate, what: str, timeout_s: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    pause = threading.Event()
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        pause.wait(0.02)


class Listener:
    """(wall s, sim s) of every state of UAV 1, and the liveliness tokens of the swarm."""

    def __init__(self, router: str, swarm: str) -> None:
        self.session = zenoh.open(client_config(router))
        self.decode_state = decoder(State)
        self.samples: list[tuple[float, float]] = []
        self.tokens: set[str] = set()
        self.session.declare_subscriber(keys.state(swarm, 1), self._on_state)
        self.session.liveliness().declare_subscriber(keys.alive(swarm, "*", "*"), self._on_token, history=True)

    def _on_state(self, sample: zenoh.Sample) -> None:
        state = self.decode_state(sample.payload.to_bytes())
        if isinstance(state, State):  # else a Rejected: not a state, skipped
            self.samples.append((time.perf_counter(), state.t_s))

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)
        (self.tokens.add if sample.kind == zenoh.SampleKind.PUT else self.tokens.discard)(name)


def stop_run(proc: subprocess.Popen, run_dir: Path) -> None:
    """Ctrl-C for ``corral up`` (it stops its children), then SIGKILL for anything left."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    try:
        info = json.loads((run_dir / "run.json").read_text())
        pids, swarm = [p["pid"] for p in info["processes"]], info["swarm"]
    except (OSError, json.JSONDecodeError, KeyError):
        return
    for pid in pids:
        try:  # only a process of this run (a PID may have been reused)
            if swarm in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                os.kill(pid, signal.SIGKILL)
        except (OSError, ProcessLookupError):
            pass


class BareClient:
    """Diagnosis: a websocket client that takes everything the dashboard sends and draws
    nothing (the server's share of drawing, without a browser's)."""

    def __init__(self, url: str) -> None:
        import asyncio

        import viser
        import websockets

        self.received = 0
        self.stop = threading.Event()
        ws_url = url.replace("http://", "ws://")

        async def run() -> None:
            async with websockets.connect(ws_url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
                while not self.stop.is_set():
                    try:
                        await asyncio.wait_for(ws.recv(), 0.2)
                        self.received += 1
                    except TimeoutError:
                        pass

        self.thread = threading.Thread(target=lambda: asyncio.run(run()), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)


def one_run(
    with_dashboard: bool,
    duration_s: float,
    tmp: Path,
    browser,
    *,
    scenario: Path = SCENARIO,
    n: int = 4,
    client: str = "chromium",
    browser_niceness: int = 0,
) -> dict:
    run_dir = tmp / f"run-{'dash' if with_dashboard else 'headless'}-{time.monotonic_ns()}"
    summary = run_dir / "summary.json"
    flags = ["--dashboard-port", str(free_port())] if with_dashboard else ["--headless"]
    proc = start_up(scenario, clock="lockstep", duration_s=duration_s, run_dir=run_dir, summary=summary, flags=flags)
    page = listener = None
    try:
        wait_until(lambda: (run_dir / "run.json").exists(), "run.json")
        info = json.loads((run_dir / "run.json").read_text())
        router, swarm = info["router"], info["swarm"]
        listener = Listener(router, swarm)
        wait_until(lambda: keys.alive(swarm, "plant", 0) in listener.tokens, "the plant")
        reply = send(router, swarm, Pause(True))
        assert reply is not None and reply.accepted, reply
        if with_dashboard:

            def url() -> str | None:
                return json.loads((run_dir / "run.json").read_text()).get("dashboard_url")

            wait_until(lambda: url() is not None, "the dashboard URL")
        if with_dashboard and client == "bare":
            page = BareClient(url())
            wait_until(lambda: page.received > 0, "the bare client to receive the scene")
        if with_dashboard and client == "chromium":
            page = browser.new_page()
            page.goto(url())
            page.get_by_text(f"{n} UAVs", exact=True).first.wait_for(timeout=4 * TIMEOUT_S * 1000)  # the swarm line
            page.get_by_text("sim time").first.wait_for(timeout=4 * TIMEOUT_S * 1000)
            if browser_niceness:
                renice_browser(browser_niceness)
        n_before = len(listener.samples)
        reply = send(router, swarm, Pause(False))
        assert reply is not None and reply.accepted, reply
        _, err = proc.communicate(timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"corral up failed: {err.decode()[-2000:]}")
        samples = listener.samples[n_before:]
        (w0, t0), (w1, t1) = samples[0], samples[-1]
        plant = json.loads(summary.read_text())
        return {
            "rtf": (t1 - t0) / (w1 - w0),
            "sim_s": t1 - t0,
            "wall_s": w1 - w0,
            "plant_rtf": plant["real_time_factor"],
        }
    finally:
        if page is not None:
            page.close()  # a Chromium page or the bare client
        if listener is not None:
            listener.session.close()
        stop_run(proc, run_dir)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4", help="UAV counts, comma separated (default 4: paper-sim)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--json-only", action="store_true")
    ap.add_argument(
        "--client",
        choices=("chromium", "bare", "none"),
        default="chromium",
        help="who opens the dashboard: headless Chromium (default), a bare websocket client that "
        "draws nothing, or nobody (diagnosis)",
    )
    ap.add_argument("--viewport", default="1280x800", metavar="WxH", help="browser window, CSS px (default 1280x800)")
    ap.add_argument("--scale", type=float, default=1.0, help="device scale factor of the page (default 1)")
    ap.add_argument(
        "--browser-nice",
        type=int,
        default=0,
        metavar="N",
        help="diagnosis: run Chromium's threads at this niceness, 20 meaning SCHED_IDLE (its WebGL is "
        "software-rendered on the same CPUs as the swarm)",
    )
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    width, height = (int(x) for x in args.viewport.split("x"))

    sizes = [int(x) for x in args.sizes.split(",")]
    results = []
    with tempfile.TemporaryDirectory() as tmp_name, sync_playwright() as pw:
        tmp = Path(tmp_name)
        browser = pw.chromium.launch_persistent_context(
            str(tmp / "chromium"),
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": width, "height": height},
            device_scale_factor=args.scale,
        )
        try:
            for n in sizes:
                scenario = scenario_path(n, tmp)
                runs: dict[str, list[dict]] = {"headless": [], "dashboard": []}
                for _ in range(args.repeats):
                    runs["headless"].append(one_run(False, args.duration, tmp, browser, scenario=scenario, n=n))
                    runs["dashboard"].append(
                        one_run(
                            True,
                            args.duration,
                            tmp,
                            browser,
                            scenario=scenario,
                            n=n,
                            client=args.client,
                            browser_niceness=args.browser_nice,
                        )
                    )
                results.append(_result(n, scenario, runs, args))
                print(json.dumps(results[-1]), flush=True)
        finally:
            browser.close()
    if not args.json_only:
        print(
            f"\nlockstep, {args.duration:g} s simulated, median of {args.repeats}, dashboard opened by "
            f"{args.client} (RTF from the resume after the page connected to the end)"
        )
        print(f"{'N':>4} {'headless RTF':>14} {'with page':>10} {'page / none':>12} {'slowdown':>9}")
        for r in results:
            print(
                f"{r['n']:>4} {r['rtf_headless']:>13.2f}x {r['rtf_dashboard']:>9.2f}x "
                f"{r['ratio_dashboard_over_headless']:>12.3f} {r['slowdown_pct']:>8.1f}%"
            )
    return 0


def _result(n: int, scenario: Path, runs: dict[str, list[dict]], args) -> dict:
    med = {k: statistics.median(r["rtf"] for r in v) for k, v in runs.items()}
    ratio = med["dashboard"] / med["headless"]
    return {
        "bench": "dashboard_speed",
        "n": n,
        "scenario": scenario.stem,
        "clock": "lockstep",
        "sim_s": args.duration,
        "client": args.client,
        "browser_nice": args.browser_nice,
        "viewport": args.viewport,
        "repeats": args.repeats,
        "rtf_headless": med["headless"],
        "rtf_dashboard": med["dashboard"],
        "ratio_dashboard_over_headless": ratio,
        "slowdown_pct": (1.0 - ratio) * 100.0,
        "runs": runs,
    }


if __name__ == "__main__":
    sys.exit(main())

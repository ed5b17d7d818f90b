"""Every figure the docs show, made from real runs by one command (``make figures``).

    .venv/bin/python docs/make_figures.py [--out DIR] [--quick] [--only dashboard,paper,sweeps,laws]

Each figure comes from the product's own commands, run as child processes from the
repository's root on ``topologies/paper-sim.toml``:

- ``paper``: ``corral sim --record`` (MuJoCo, lockstep, the scenario's 20 s), then ``corral
  plot`` of that recording: ``positions_3d.png``, ``beta_x.png``, ``beta_y.png``,
  ``spread_margin.png``.
- ``dashboard``: a realtime ``corral up`` with its dashboard, opened in Debian's headless
  Chromium (Playwright), captured once the page shows the swarm at consensus at sim time
  9 s or later (mid-flight: the square turning at one β, the plots showing the whole
  approach): ``dashboard.png``. Then the run is stopped with SIGINT (Ctrl-C; it exits 130) and
  every process of it is checked gone.
- ``resilience``: ``topologies/resilient-7-adversary.toml`` (UAV 7 lying) with ``[resilience]
  f = 1`` (W-MSR, as shipped) and ``f = 0`` (the paper's law), each ``corral sim --record``
  and ``corral plot``: ``resilience-f1.png``, ``resilience-f0.png`` (the normals' beta, the
  liar's claim, the normals' initial range). And the table the README quotes: ``corral sim
  --summary`` of one liar of each kind (``KINDS``) against both laws on the shipped plant
  (MuJoCo), with the normals' point's shift from the same law's flight without a liar;
  kept in ``figures.json`` under ``resilience-f1.png``'s ``table``.
- ``sweeps``: ``corral faults`` as the README describes them: the edge-delay sweep in
  simulation time (``fault-sweep.png``) and the realtime link-delay sweep with its bisection
  (``link-delay-sweep.png``, about 10 minutes on 2 cores). A sweep with a failed flight (a flip,
  a violation, a ground contact) exits 3, its verdict; its figure is still the sweep's and is
  kept.
- ``laws``: ``corral compare`` of the paper's law and the linear one on paper-sim and 200
  random scenarios (seeds 1-200; about 8 minutes on 2 cores), the README's table (kept in
  ``figures.json`` as the command's output) and ``compare-laws.png``, the minimum margins
  per law. It exits 3 when a law failed a scenario (the linear law does); the figure shows it.

``--quick`` flies the same commands shorter (an 8 s simulation, two levels per sweep, no
bisection, two random scenarios to compare; the dashboard as in the full run), about 2
minutes: ``tests/browser/test_figures.py`` runs it and checks every image.
``DIR/figures.json`` records, per figure, the commands, their
exit codes, the date, commit and machine, the time it took and the 1-minute load average
before and after (a realtime run shares the 2 cores with whatever else runs), and for the
dashboard what the page showed when it was captured (the canvas's and the plots' places,
the status text, the UAVs' paths over the last seconds from the swarm's own states), which
the test checks the screenshot against. (The two sweeps are timed each; the paper's four
figures share one time, their simulation's.)

Every wait is on a condition with a timeout; nothing sleeps. Not part of the installed
package: a script of the repository, run with the project's venv.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = "topologies/paper-sim.toml"
GROUPS = ("paper", "resilience", "dashboard", "sweeps", "laws")
FIGURES = {  # file name -> the group that makes it
    "dashboard.png": "dashboard",
    "positions_3d.png": "paper",
    "beta_x.png": "paper",
    "beta_y.png": "paper",
    "spread_margin.png": "paper",
    "resilience-f1.png": "resilience",
    "resilience-f0.png": "resilience",
    "fault-sweep.png": "sweeps",
    "link-delay-sweep.png": "sweeps",
    "compare-laws.png": "laws",
}
MANIFEST = "figures.json"

# The dashboard's capture
CHROMIUM = os.environ.get("CORRAL_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [  # as tests/procs.py launches it (docs/design.md#browser-tests-in-headless-chromium)
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = (1400, 1000)  # px: the scene, the status panel and all four plots without scrolling
CAPTURE_AT_S = 9.0  # sim time: consensus is at about 6.5 s, so the plots show the whole approach
CONSENSUS_CM = 5.0  # the spread the page must show (corral's consensus threshold)
PATH_BEFORE_S = 3.0  # the UAVs' paths kept for the manifest: the page may draw a state this old
PAGE_TIMEOUT_MS = 90_000
CLEAR_WAIT_S = 8.0  # wall: the longest wait, once at consensus, for the mean-β marker to be clear
# px: a "UAV i" label's box about its bottom-centre anchor (its text: 24 by 16, and a margin),
# a UAV's X frame about its centre, and the disc about the mean-β marker that
# tests/browser/test_figures.py looks in. At consensus the front UAV's label is what covers
# the marker: in a capture at 13 s it hid all but 18 of the disc's dark pixels.
LABEL_HALF_WIDTH_PX, LABEL_HEIGHT_PX, UAV_HALF_PX, MEAN_DISC_PX = 28.0, 20.0, 8.0, 8.0
STOP_TIMEOUT_S = 60.0


class FigureError(RuntimeError):
    """A command failed or a wait timed out: no figure (the message says which)."""


def wait_until(predicate, timeout_s: float, what: str) -> None:
    """Poll ``predicate`` until true; raise naming ``what`` after ``timeout_s``."""
    event = threading.Event()
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise FigureError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        event.wait(0.05)


def corral(*args: str) -> list[str]:
    return [sys.executable, "-m", "corral", *args]


def shown(argv: list[str]) -> str:
    """A command as a reader would type it (``corral ...``, paths in the repository relative)."""
    words = ["corral", *argv[3:]] if argv[:3] == corral() else argv
    return shlex.join(w.removeprefix(f"{ROOT}/") for w in words)


def run(argv: list[str], ok: tuple[int, ...] = (0,)) -> subprocess.CompletedProcess:
    print(f"$ {shown(argv)}", file=sys.stderr, flush=True)
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
    if done.returncode not in ok:
        raise FigureError(f"{shown(argv)} exited {done.returncode}:\n{done.stderr[-3000:]}")
    return done


# -- paper: corral sim, corral plot ----------------------------------------------------------
def paper(out: Path, tmp: Path, quick: bool) -> dict[str, dict]:
    recording = tmp / "paper-sim.mcap"
    sim = corral("sim", SCENARIO, "--record", str(recording), "--quiet", *(("--duration", "8") if quick else ()))
    plot = corral("plot", str(recording), "--out", str(out))
    run(sim)
    written = run(plot).stdout.split()
    names = [n for n, g in FIGURES.items() if g == "paper"]
    missing = [n for n in names if str(out / n) not in written]
    if missing:
        raise FigureError(f"corral plot wrote {written}, not {missing}")
    entry = {"commands": [shown(sim), shown(plot)], "exit_codes": [0, 0]}
    return {n: entry for n in names}


# -- resilience: corral sim, corral plot, on resilient-7 with a liar ---------------------------
RESILIENT = ROOT / "topologies" / "resilient-7.toml"
TWIN = ROOT / "topologies" / "resilient-7-adversary.toml"
KINDS = {  # the liar (UAV 7, heard by UAVs 1 to 4) of each row: its [[adversary]] table
    "constant [3, -3, 3.6] m": 'kind = "constant"\nvalue_m = [3.0, -3.0, 3.6]',
    "ramp from 2 s, [0.25, 0.25, 0.1] m/s": 'kind = "ramp"\nstart_s = 2.0\nrate_m_s = [0.25, 0.25, 0.1]',
    "noise, sigma 1 m": 'kind = "noise"\nsigma_m = 1.0\nseed = 1',
    "noise, sigma 2 m": 'kind = "noise"\nsigma_m = 2.0\nseed = 1',
    "frozen from the start": 'kind = "frozen"',
}


def scenario_text(f: int, adversary: str | None) -> str:
    """resilient-7 with ``[resilience] f`` and UAV 7's ``[[adversary]]`` table (None: honest)."""
    text = RESILIENT.read_text().replace("\n[resilience]\nf = 1\n", f"\n[resilience]\nf = {f}\n")
    assert f"\nf = {f}\n" in text, "resilient-7.toml's [resilience] table moved"
    return text if adversary is None else text + f"\n[[adversary]]\nid = 7\n{adversary}\n"


def resilience(out: Path, tmp: Path, quick: bool) -> dict[str, dict]:
    duration = ("--duration", "8") if quick else ("--duration", "20")
    commands, codes = [], []
    for f in (1, 0):
        path = tmp / f"resilient-7-adversary-f{f}.toml"
        path.write_text(TWIN.read_text().replace("\n[resilience]\nf = 1\n", f"\n[resilience]\nf = {f}\n"))
        recording, plots = tmp / f"resilience-f{f}.mcap", tmp / f"plots-f{f}"
        sim = corral("sim", str(path), "--record", str(recording), "--quiet", *duration)
        plot = corral("plot", str(recording), "--out", str(plots))
        run(sim)
        run(plot)
        if not (plots / "resilience.png").is_file():
            raise FigureError(f"{shown(plot)} wrote no resilience.png")
        (plots / "resilience.png").replace(out / f"resilience-f{f}.png")
        commands += [shown(sim), shown(plot)]
        codes += [0, 0]
    table = []
    for f in (1, 0):
        honest, _ = summary_of(tmp, f"honest-f{f}", scenario_text(f, None), duration)
        for kind, adversary in KINDS.items():
            s, command = summary_of(tmp, f"{len(table)}-f{f}", scenario_text(f, adversary), duration)
            n = s["resilience"]
            point = honest["resilience"]["consensus_beta_m"] if f else honest["final_consensus_beta_m"]  # (all honest)
            shift = sum((a - b) ** 2 for a, b in zip(n["consensus_beta_m"], point))
            table.append(
                {
                    "liar": kind,
                    "f": f,
                    "plant": s["plant"],
                    "normals_spread_m": n["final_spread_m"],
                    "consensus": n["time_to_consensus_s"] is not None,
                    "shift_m": round(shift**0.5, 3),
                    "inside_initial_range": n["inside_initial_range"],
                    "violations": s["violations"],
                    "verdict": s["verdict"],
                    "command": command,
                }
            )
    entry = {"commands": commands, "exit_codes": codes, "duration_s": float(duration[1])}
    return {"resilience-f1.png": {**entry, "table": table}, "resilience-f0.png": entry}


def summary_of(tmp: Path, name: str, text: str, duration: tuple[str, str]) -> tuple[dict, str]:
    """``corral sim``'s summary of scenario ``text`` (exit 3, a failed flight, is a row too),
    and the command."""
    path, summary = tmp / f"{name}.toml", tmp / f"{name}.json"
    path.write_text(text)
    argv = corral("sim", str(path), "--summary", str(summary), "--quiet", *duration)
    run(argv, ok=(0, 3))
    return json.loads(summary.read_text()), shown(argv)


# -- sweeps: corral faults ---------------------------------------------------------------------
def sweeps(out: Path, quick: bool) -> dict[str, dict]:
    edge = ("edge-delay-ms=0,200", "8") if quick else ("edge-delay-ms=0,50,200,500,1000", "40")
    link = ("link-delay-ms=0,50", "10", ()) if quick else ("link-delay-ms=0,20,50,100,200,500", "30", ("--tolerance",))
    made = {}
    for name, argv in (
        ("fault-sweep.png", corral("faults", SCENARIO, "--sweep", edge[0], "--duration", edge[1])),
        (
            "link-delay-sweep.png",
            corral("faults", SCENARIO, "--realtime", "--sweep", link[0], "--duration", link[1], *link[2]),
        ),
    ):
        argv = [*argv, "--plot", str(out / name)]
        t0, load = time.monotonic(), os.getloadavg()[0]
        done = run(argv, ok=(0, 3))  # 3: a level's flight failed, the sweep's verdict (the figure shows it)
        if not (out / name).is_file():
            raise FigureError(f"{shown(argv)} wrote no {name}")
        made[name] = {
            "made": utc_now(),
            "seconds": round(time.monotonic() - t0, 1),
            "load_average": [round(load, 2), round(os.getloadavg()[0], 2)],
            "commands": [shown(argv)],
            "exit_codes": [done.returncode],
            "output": done.stdout.splitlines(),
        }
    return made


def laws(out: Path, quick: bool) -> dict[str, dict]:
    name = "compare-laws.png"
    argv = corral(
        "compare", SCENARIO, "--random", "2" if quick else "200", "--seed", "1", "--law", "paper", "--law", "linear",
        "--quiet", "--plot", str(out / name),
    )  # fmt: skip
    done = run(argv, ok=(0, 3))  # 3: a law failed a scenario (the figure shows it)
    if not (out / name).is_file():
        raise FigureError(f"{shown(argv)} wrote no {name}")
    return {
        name: {
            "commands": [shown(argv)],
            "exit_codes": [done.returncode],
            "output": done.stdout.splitlines(),  # (the table, then the verdict)
        }
    }


# -- dashboard: corral up, headless Chromium -----------------------------------------------------
class States:
    """The swarm's states, from a Zenoh client of the run's router: each UAV's path over the
    last :data:`PATH_BEFORE_S` and more (a ring buffer), to say where the page drew it."""

    def __init__(self, router: str, swarm: str, ids: list[int]) -> None:
        import zenoh

        from corral import keys
        from corral.codec import decoder
        from corral.messages import State
        from corral.net.session import client_config

        self.lock = threading.Lock()
        self.paths: dict[int, deque] = {uid: deque(maxlen=2000) for uid in ids}  # 20 s at 100 Hz
        self.session = zenoh.open(client_config(router))
        decode = decoder(State)

        def on_state(uid: int):
            def cb(sample) -> None:
                st = decode(sample.payload.to_bytes())
                if isinstance(st, State):
                    with self.lock:
                        self.paths[uid].append((st.t_s, *st.pos_world_m))

            return cb

        for uid in ids:
            self.session.declare_subscriber(keys.state(swarm, uid), on_state(uid))

    def now_s(self) -> float:
        with self.lock:
            return min((p[-1][0] for p in self.paths.values() if p), default=-1.0)

    def between(self, t0_s: float, t1_s: float) -> dict[str, list[list[float]]]:
        """Each UAV's positions stamped ``t0_s``..``t1_s``, every 0.1 s, mm."""
        with self.lock:
            rows = {uid: [r for r in p if t0_s <= r[0] <= t1_s] for uid, p in self.paths.items()}
        return {str(uid): [[round(v, 3) for v in r[1:]] for r in rs[::10]] for uid, rs in rows.items()}

    def close(self) -> None:
        self.session.close()


def _pids(run_json: Path) -> list[int]:
    try:
        return [p["pid"] for p in json.loads(run_json.read_text()).get("processes", [])]
    except (OSError, json.JSONDecodeError):
        return []


def _alive_of(pid: int, swarm: str) -> bool:
    """``pid`` runs and is a process of this run (its command line names the swarm)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                return False
        return swarm in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


PAGE_STATE_JS = """() => {
  const box = e => { const r = e.getBoundingClientRect(); return {x: r.x, y: r.y, width: r.width, height: r.height}; };
  return {
    canvas: box(document.querySelector('canvas[data-engine]')),
    plots: [...document.querySelectorAll('.uplot')].map(u => ({
      title: (u.querySelector('.u-title') || {}).innerText || '', over: box(u.querySelector('.u-over'))})),
    text: document.body.innerText,
  };
}"""
# the status panel reads "sim time 9.52 s · ..." and "spread 0.01 cm · ..."
MID_FLIGHT_JS = """([at, cm]) => {
  const t = document.body.innerText, s = t.match(/sim time ([0-9.]+) s/), d = t.match(/spread ([0-9.]+) cm/);
  return !!(s && d && parseFloat(s[1]) >= at && parseFloat(d[1]) < cm);
}"""


MEAN_RE = re.compile(r"mean β \(([-+0-9.]+), ([-+0-9.]+), ([-+0-9.]+)\) m")
UAV_P_RE = re.compile(r"UAV\s+(\d+)\s+\S+\s+([-+0-9.]+)\s+([-+0-9.]+)\s+([-+0-9.]+)\s")  # its row: agent, p (m)


def mean_beta_clear(shown: dict, scenario) -> bool:
    """Whether, by the page's own status text (``PAGE_STATE_JS``), no UAV and no "UAV i"
    label is drawn over the mean-β marker. The formation turns, and the label of the UAV in
    front of the centre covers the marker for about half of the time."""
    from corral import scene

    mean = MEAN_RE.search(shown["text"])
    uavs = {int(m[0]): [float(v) for v in m[1:]] for m in UAV_P_RE.findall(shown["text"])}
    if mean is None or set(uavs) != set(scenario.ids):
        return False
    lo, hi = scene.page_box(scenario.box.bounds, [u.position for u in scenario.uav])
    camera, size = scene.initial_camera(lo, hi), (shown["canvas"]["width"], shown["canvas"]["height"])
    ((mx, my),) = scene.project_px([[float(v) for v in mean.groups()]], camera, size)
    for p in uavs.values():
        (ux, uy), (lx, ly) = scene.project_px([p, [p[0], p[1], p[2] + scene.UAV_LABEL_ABOVE_M]], camera, size)
        if abs(ux - mx) < UAV_HALF_PX + MEAN_DISC_PX and abs(uy - my) < UAV_HALF_PX + MEAN_DISC_PX:
            return False
        if (
            abs(lx - mx) < LABEL_HALF_WIDTH_PX + MEAN_DISC_PX
            and ly - LABEL_HEIGHT_PX - MEAN_DISC_PX < my < ly + MEAN_DISC_PX
        ):
            return False
    return True


def dashboard(out: Path, tmp: Path) -> dict[str, dict]:
    from playwright.sync_api import sync_playwright

    from corral.net.session import free_port
    from corral.scenario import load

    ids = load(ROOT / SCENARIO).ids
    run_dir, err_path = tmp / "run", tmp / "up.err"
    argv = corral(
        "up",
        SCENARIO,
        "--clock",
        "realtime",
        "--duration",
        "600",
        "--dashboard-port",
        str(free_port()),
        "--run-dir",
        str(run_dir),
    )
    print(f"$ {shown(argv)}", file=sys.stderr, flush=True)
    run_json = run_dir / "run.json"
    states: States | None = None
    with open(err_path, "w") as err:
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        swarm, pids = "?", []
        try:

            def serving() -> bool:
                if proc.poll() is not None:
                    raise FigureError(f"corral up exited {proc.returncode}:\n{err_path.read_text()[-3000:]}")
                try:
                    return json.loads(run_json.read_text()).get("dashboard_url") is not None
                except (OSError, json.JSONDecodeError):  # not there yet, or being rewritten
                    return False

            wait_until(serving, 60.0, "the dashboard URL in run.json")
            info = json.loads(run_json.read_text())
            swarm, url = info["swarm"], info["dashboard_url"]
            states = States(info["router"], swarm, ids)
            with sync_playwright() as pw:
                ctx = pw.chromium.launch_persistent_context(
                    str(tmp / "chromium"),
                    executable_path=CHROMIUM,
                    headless=True,
                    args=CHROMIUM_ARGS,
                    viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]},
                )
                try:
                    page = ctx.new_page()
                    page.goto(url)
                    page.get_by_text("UAV 1", exact=True).first.wait_for(timeout=PAGE_TIMEOUT_MS)
                    close = page.locator(".mantine-Notification-closeButton")  # "software WebGL" covers a corner
                    if close.count():
                        close.first.click()
                    page.wait_for_function(
                        MID_FLIGHT_JS, arg=[CAPTURE_AT_S, CONSENSUS_CM], polling=100, timeout=PAGE_TIMEOUT_MS
                    )
                    # captured at the first moment, by the page's text just before, when the mean-β
                    # marker is clear of the UAVs and their labels; after CLEAR_WAIT_S without one, as
                    # it is (a later capture squeezes the approach in the plots; 51 s failed them)
                    sc, deadline = load(ROOT / SCENARIO), time.monotonic() + CLEAR_WAIT_S
                    while True:
                        t0_s = states.now_s()
                        shown_page = page.evaluate(PAGE_STATE_JS)
                        if mean_beta_clear(shown_page, sc) or time.monotonic() > deadline:
                            break
                        page.wait_for_timeout(100)  # (the page's next frame; a script, not a test)
                    page.screenshot(path=str(out / "dashboard.png"))
                    t1_s = states.now_s()
                finally:
                    ctx.close()
            paths = states.between(t0_s - PATH_BEFORE_S, t1_s)
        finally:
            if states is not None:
                states.close()
            pids = _pids(run_json)
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)  # as Ctrl-C: the supervisor stops every child
                try:
                    proc.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            left = [p for p in pids if _alive_of(p, swarm)]
            for pid in left:  # only a process of this run (a PID may have been reused)
                os.kill(pid, signal.SIGKILL)
    if proc.returncode != 130 or left:
        raise FigureError(
            f"corral up exited {proc.returncode} on SIGINT (expected 130), left {left}:\n{err_path.read_text()[-3000:]}"
        )
    page_info = {
        "viewport": list(VIEWPORT),
        "canvas": shown_page["canvas"],
        "plots": shown_page["plots"],
        "status": shown_page["text"],
        "sim_time_s": [round(t0_s, 3), round(t1_s, 3)],
        "paths_m": paths,
    }
    return {"dashboard.png": {"commands": [shown(argv)], "exit_codes": [proc.returncode], "page": page_info}}


# -- the manifest ----------------------------------------------------------------------------
def utc_now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
        dirty = subprocess.run(  # the figures themselves, being made again, do not count
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!docs/figures"],
            cwd=ROOT,
            capture_output=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures", help="folder (default docs/figures)")
    parser.add_argument("--quick", action="store_true", help="short flights and two levels per sweep (the test)")
    parser.add_argument("--only", default=",".join(GROUPS), help=f"comma-separated, of {', '.join(GROUPS)}")
    args = parser.parse_args(argv)
    only = [g.strip() for g in args.only.split(",") if g.strip()]
    if not only or set(only) - set(GROUPS):
        parser.error(f"--only takes {', '.join(GROUPS)}")
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
    manifest.setdefault("figures", {})
    manifest["made_by"] = "docs/make_figures.py (make figures)"
    common = {"commit": commit(), "machine": machine(), "quick": args.quick}
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="corral-figures-") as tmp_name:
        tmp = Path(tmp_name)
        for group in (g for g in GROUPS if g in only):  # the paper's first: it is quick and needs no browser
            t0, load_before = time.monotonic(), os.getloadavg()[0]
            made = {
                "paper": lambda: paper(out, tmp, args.quick),
                "resilience": lambda: resilience(out, tmp, args.quick),
                "sweeps": lambda: sweeps(out, args.quick),
                "laws": lambda: laws(out, args.quick),
            }.get(group, lambda: dashboard(out, tmp))()
            seconds = round(time.monotonic() - t0, 1)
            load = [round(load_before, 2), round(os.getloadavg()[0], 2)]  # others' work on the cores shows here
            when = utc_now()
            for name, entry in made.items():
                manifest["figures"][name] = {
                    "group": group,
                    "made": when,
                    "seconds": seconds,
                    "load_average": load,
                    **common,
                    **entry,
                }
                print(out / name)
            print(f"{group}: {seconds} s", file=sys.stderr, flush=True)
    manifest["figures"] = {n: manifest["figures"][n] for n in FIGURES if n in manifest["figures"]}
    manifest_path.write_text(json.dumps(manifest, indent=1, ensure_ascii=False) + "\n")
    print(f"{len(only)} group(s) in {time.monotonic() - started:.0f} s; {manifest_path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except FigureError as exc:
        print(f"make_figures: {exc}", file=sys.stderr)
        sys.exit(1)

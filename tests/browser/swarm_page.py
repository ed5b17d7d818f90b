"""What the browser tests share: a real ``corral up`` of the paper scenario with its
dashboard (realtime), the tests' own Zenoh client watching it, headless Chromium, and how
to reach the page's parts (by accessible role and label) and its canvas's pixels.

Every wait is on a condition with a timeout (:func:`procs.wait_for`, Playwright's
``expect``); nothing sleeps.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np
import zenoh

from corral import keys, scene
from corral.codec import decoder
from corral.messages import Config, State, Status
from corral.net.session import client_config
from corral.scenario import load

from conftest import ROOT, TOPOLOGIES
from procs import CHROMIUM, CHROMIUM_ARGS, free_port, pid_alive, wait_for

PAPER = TOPOLOGIES / "paper-sim.toml"
PAGE_TIMEOUT_MS = 30_000
HISTORY_STATES = 1000  # per UAV: 10 s at paper-sim's 100 Hz


class SwarmWatcher:
    """This test's own Zenoh client: liveliness of the swarm (the tokens present, and every
    change in order), every UAV's newest state, the supervisor's newest config and every
    process's newest status."""

    def __init__(self, router: str, swarm: str, ids: list[int]) -> None:
        self.swarm = swarm
        self.session = zenoh.open(client_config(router))
        self.lock = threading.Lock()
        self.tokens: set[str] = set()
        self.events: list[tuple[str, bool]] = []  # (token name, present), as they came
        self.changed_s: dict[str, float] = {}  # token name -> wall time (time.time()) of its last change
        self.states: dict[int, State] = {}
        self.history: dict[int, deque[State]] = {uid: deque(maxlen=HISTORY_STATES) for uid in ids}
        self.version = 0
        self.config: Optional[Config] = None
        self.statuses: dict[tuple[str, int], Status] = {}
        self.decode_state = decoder(State)
        self.decode_config = decoder(Config)
        self.decode_status = decoder(Status)
        live = self.session.liveliness()
        live.declare_subscriber(keys.alive(swarm, "*", "*"), self._on_token, history=True)
        live.declare_subscriber(keys.wire(swarm, "*", "*"), self._on_token, history=True)
        for uid in ids:
            self.session.declare_subscriber(keys.state(swarm, uid), self._state_cb(uid))
        self.session.declare_subscriber(keys.config(swarm), self._on_config)
        self.session.declare_subscriber(keys.status(swarm, "*", "*"), self._on_status)

    def _on_token(self, sample) -> None:
        name = keys.relative(self.swarm, str(sample.key_expr))
        present = sample.kind == zenoh.SampleKind.PUT
        with self.lock:
            (self.tokens.add if present else self.tokens.discard)(name)
            self.events.append((name, present))
            self.changed_s[name] = time.time()

    def _state_cb(self, uid: int):
        def on_state(sample) -> None:
            st = self.decode_state(sample.payload.to_bytes())
            if isinstance(st, State):  # else a Rejected: skipped
                with self.lock:
                    self.states[uid] = st
                    self.history[uid].append(st)

        return on_state

    def _on_config(self, sample) -> None:
        config = self.decode_config(sample.payload.to_bytes())
        if isinstance(config, Config):
            with self.lock:
                if config.version >= self.version:
                    self.version, self.config = config.version, config

    def _on_status(self, sample) -> None:
        status = self.decode_status(sample.payload.to_bytes())
        if isinstance(status, Status):
            with self.lock:
                self.statuses[(status.role, status.ident)] = status

    def wires(self) -> set[tuple[int, int]]:
        with self.lock:
            return {w for t in self.tokens if (w := keys.parse_wire(t)) is not None}

    def changed_at(self, token: str) -> float:
        """The wall time (``time.time()``, s) at which ``token`` (``"wire/1/2"``) last came or went."""
        with self.lock:
            return self.changed_s[token]

    def latest(self) -> dict[int, State]:
        with self.lock:
            return dict(self.states)

    def path(self, uid: int, t0_s: float, t1_s: float) -> np.ndarray:
        """UAV ``uid``'s positions (N, 3), m, of the states stamped ``t0_s``..``t1_s``."""
        with self.lock:
            return np.array([s.pos_world_m for s in self.history[uid] if t0_s <= s.t_s <= t1_s]).reshape(-1, 3)

    def status(self, role: str, ident: int) -> Optional[Status]:
        with self.lock:
            return self.statuses.get((role, ident))

    def events_since(self, k: int) -> list[tuple[str, bool]]:
        with self.lock:
            return list(self.events[k:])

    def close(self) -> None:
        self.session.close()


class Swarm:
    """``corral up`` of the paper scenario (or ``scenario``) in realtime with its dashboard
    (``extra``: more flags), run dir and stderr under ``tmp``."""

    def __init__(self, tmp: Path, *extra: str, scenario: Path = PAPER) -> None:
        self.scenario_path = Path(scenario)
        self.run_dir = tmp / "run"
        self.err_path = tmp / "up.err"
        self.err = open(self.err_path, "w")  # noqa: SIM115  (the child's stderr, closed by stop)
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "corral",
                "up",
                str(self.scenario_path),
                "--clock",
                "realtime",
                "--duration",
                "600",
                "--dashboard-port",
                str(free_port()),
                "--run-dir",
                str(self.run_dir),
                *extra,
            ],
            stdout=subprocess.DEVNULL,
            stderr=self.err,
            cwd=ROOT,
        )
        self.info: dict = {}
        self.watch: SwarmWatcher | None = None

    def wait_ready(self) -> None:
        run_json = self.run_dir / "run.json"

        def serving() -> bool:
            try:
                return run_json.exists() and json.loads(run_json.read_text()).get("dashboard_url") is not None
            except json.JSONDecodeError:  # being rewritten
                return False

        wait_for(serving, timeout_s=60.0, what="the dashboard URL in run.json")
        self.info = json.loads(run_json.read_text())
        self.url = self.info["dashboard_url"]
        self.scenario = load(self.scenario_path)
        self.watch = SwarmWatcher(self.info["router"], self.info["swarm"], self.scenario.ids)

    def run_json(self) -> dict:
        """run.json as it is now (the supervisor rewrites it through a rename, so a read is whole)."""
        path = self.run_dir / "run.json"
        return json.loads(path.read_text()) if path.exists() else {}

    def pids(self) -> list[int]:
        """Every process of the run as run.json lists it now (a restarted one by its new PID)."""
        info = self.run_json() or self.info
        return [p["pid"] for p in info.get("processes", [])]

    def pid_of(self, role: str, ident: int) -> Optional[int]:
        for p in self.run_json().get("processes", []):
            if p["role"] == role and str(p["id"]) == str(ident):
                return p["pid"]
        return None

    def stop(self) -> int:
        if self.watch is not None:
            self.watch.close()
        pids = self.pids()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for pid in pids:  # only a process of this run (a PID may have been reused)
            if pid_alive(pid) and self.info.get("swarm", "?") in Path(f"/proc/{pid}/cmdline").read_bytes().decode(
                errors="replace"
            ):
                os.kill(pid, signal.SIGKILL)
        self.err.close()
        return self.proc.returncode


@contextmanager
def running_swarm(tmp: Path, *extra: str, scenario: Path = PAPER) -> Iterator[Swarm]:
    """A :class:`Swarm` ready to be watched; stopped after, which must end with exit 0 and
    leave none of its processes."""
    s = Swarm(tmp, *extra, scenario=scenario)
    try:
        s.wait_ready()
        yield s
    finally:
        pids = s.pids()
        code = s.stop()
    assert code == 130, s.err_path.read_text()[-3000:]  # (stopped by SIGINT, as Ctrl-C)
    assert not any(pid_alive(p) for p in pids)


@contextmanager
def chromium(profile: Path):
    """Debian's Chromium, headless, through Playwright (tests/procs.py says why these flags)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(profile),
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 900},
        )
        try:
            yield ctx
        finally:
            ctx.close()


def open_page(browser, url: str):
    page = browser.new_page()
    page.goto(url)
    page.get_by_text("UAV 1", exact=True).first.wait_for(timeout=PAGE_TIMEOUT_MS)
    return page


def tab(page, name: str) -> None:
    page.get_by_role("tab", name=name).click()


def pick(page, label: str, value: str) -> None:
    """Choose ``value`` in the dropdown labelled ``label``."""
    page.get_by_label(label, exact=True).click()
    page.get_by_role("option", name=value, exact=True).click()


def click_now(locator) -> float:
    """Click at once (once visible) and return the wall time (``time.time()``'s clock, s)
    at which the page got the press: its ``pointerdown`` event, as the page's ``Date.now()``
    noted it.

    Playwright's own actionability checks wait for animation frames, and even a forced
    click reaches a software-rendered page under load late: once 2.1 s after the call, on
    2 cores with a third of them stolen, while the dashboard sent the edit 14 ms after the
    page's ``pointerdown``. That delay is the harness's and the software renderer's, not
    the system's."""
    from playwright.sync_api import expect

    expect(locator).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    page = locator.page
    page.evaluate(
        "() => { window.__corralPressMs = null; document.addEventListener('pointerdown',"
        " () => { window.__corralPressMs = Date.now(); }, {capture: true, once: true}); }"
    )
    locator.click(force=True)
    page.wait_for_function("() => window.__corralPressMs !== null", timeout=PAGE_TIMEOUT_MS)
    return page.evaluate("() => window.__corralPressMs") / 1000.0


def close_notices(page) -> None:
    """Close the "software WebGL" notice (it covers a corner of the canvas)."""
    close = page.locator(".mantine-Notification-closeButton")
    if close.count():
        close.first.click()


def canvas_rgb(page) -> np.ndarray:
    """The 3D canvas as the page draws it, (H, W, 3) floats 0..255."""
    from PIL import Image

    shot = page.locator("canvas[data-engine]").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"), dtype=float)


def canvas_png(page) -> np.ndarray:
    """The 3D canvas in grey levels, (H, W) floats 0..255."""
    from PIL import Image

    shot = page.locator("canvas[data-engine]").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("L"), dtype=float)


# -- where the scene's parts must be on the canvas -------------------------------------------
BOX_RGB_NEAR = 2  # px: a box edge is drawn within this of its projected line
DRAW_LAG_S = 3.0  # the page may show a state this old (drawn at 30 Hz, software-rendered under load)
LABEL_ABOVE_M = scene.UAV_LABEL_ABOVE_M  # the dashboard anchors "UAV i" at its bottom centre this far above the UAV
LABEL_HALF_WIDTH_PX, LABEL_HEIGHT_PX = 24, 16  # where its text is, about that anchor


def camera_of(scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The page's first camera for ``scenario`` (position, look-at, up): the dashboard's own
    rule (:func:`corral.scene.initial_camera` of the box it draws)."""
    lo, hi = scene.page_box(scenario.box.bounds, [u.position for u in scenario.uav])
    return tuple(np.asarray(v, dtype=float) for v in scene.initial_camera(lo, hi))  # type: ignore[return-value]


def project(points_m, scenario, size_px: tuple[int, int]) -> np.ndarray:
    """World points (N, 3), m, to canvas pixels (N, 2) as (x right, y down), for the page's
    first camera on a canvas ``size_px`` = (W, H) (:func:`corral.scene.project_px`)."""
    return scene.project_px(points_m, camera_of(scenario), size_px)


def box_edge_coverage(rgb: np.ndarray, scenario, shift_px: tuple[float, float] = (0.0, 0.0)) -> float:
    """Of points sampled along the projected box edges (moved by ``shift_px``) inside the
    canvas, the fraction with a pixel of the box's blue within :data:`BOX_RGB_NEAR`."""
    h, w = rgb.shape[:2]
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = (b > r + 50) & (b > g + 40)  # the box's (70, 90, 200), anti-aliased on white or grey
    lo, hi = scene.page_box(scenario.box.bounds, [u.position for u in scenario.uav])
    hits = total = 0
    for a, z in scene.box_edges(lo, hi):
        for f in np.linspace(0.05, 0.95, 25):
            x, y = project(a + f * (z - a), scenario, (w, h))[0] + np.asarray(shift_px)
            if not (BOX_RGB_NEAR <= x < w - BOX_RGB_NEAR and BOX_RGB_NEAR <= y < h - BOX_RGB_NEAR):
                continue
            total += 1
            xi, yi, n = int(round(x)), int(round(y)), BOX_RGB_NEAR
            hits += bool(blue[yi - n : yi + n + 1, xi - n : xi + n + 1].any())
    assert total >= 100, total  # most of the box is in view
    return hits / total


def text_pixels_above(rgb: np.ndarray, anchors_px: np.ndarray) -> int:
    """Dark pixels (a label's text) where a label anchored at its bottom centre at any of
    ``anchors_px`` (N, 2) writes: :data:`LABEL_HALF_WIDTH_PX` either side, :data:`LABEL_HEIGHT_PX` up."""
    h, w = rgb.shape[:2]
    where = np.zeros((h, w), dtype=bool)
    for x, y in np.atleast_2d(anchors_px):
        xi, yi = int(round(x)), int(round(y))
        where[
            max(0, yi - LABEL_HEIGHT_PX) : max(0, yi + 3),
            max(0, xi - LABEL_HALF_WIDTH_PX) : max(0, xi + LABEL_HALF_WIDTH_PX),
        ] = True
    return int((where & (rgb.max(axis=2) < 120)).sum())


def assert_scene_drawn(page, swarm: Swarm) -> None:
    """The canvas shows the box's 12 edges where the camera projects them (and not 25 px
    off), and each UAV's label just above where the camera projects the UAV, with no text in
    the sky above the box (so dark pixels are not everywhere)."""
    sc = swarm.scenario
    rgb = canvas_rgb(page)
    after = swarm.watch.latest()
    h, w = rgb.shape[:2]
    on_edges = box_edge_coverage(rgb, sc)
    assert on_edges >= 0.85, f"only {on_edges:.0%} of the box's projected edges are drawn"
    for shift in ((0.0, 25.0), (25.0, 0.0)):
        off = box_edge_coverage(rgb, sc, shift)
        assert off < 0.4, f"{off:.0%} of the box's edges moved by {shift} px are blue too"
    assert set(after) == set(sc.ids)
    t1 = max(x.t_s for x in after.values())
    for uid in sc.ids:  # along its path over the last DRAW_LAG_S: the page draws what it got a moment ago
        anchors = project(swarm.watch.path(uid, t1 - DRAW_LAG_S, t1) + [0.0, 0.0, LABEL_ABOVE_M], sc, (w, h))
        assert len(anchors) and text_pixels_above(rgb, anchors) >= 10, f"no label's text above UAV {uid}"
    lo, hi = scene.page_box(sc.box.bounds, [u.position for u in sc.uav])
    top_px = project(scene.box_edges(lo, hi).reshape(-1, 3), sc, (w, h))[:, 1].min()  # the box's highest corner
    sky = rgb[: max(0, int(top_px) - 20)]
    assert sky.size and (sky.max(axis=2) < 120).sum() == 0, "dark pixels in the sky above the box"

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
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np
import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import Config, State, Status
from corral.scenario import load
from net.session import client_config

from conftest import ROOT, TOPOLOGIES
from procs import CHROMIUM, CHROMIUM_ARGS, free_port, pid_alive, wait_for

PAPER = TOPOLOGIES / "paper-sim.toml"
PAGE_TIMEOUT_MS = 30_000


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
        self.states: dict[int, State] = {}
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

    def _state_cb(self, uid: int):
        def on_state(sample) -> None:
            st = self.decode_state(sample.payload.to_bytes())
            if isinstance(st, State):  # else a Rejected: skipped
                with self.lock:
                    self.states[uid] = st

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

    def latest(self) -> dict[int, State]:
        with self.lock:
            return dict(self.states)

    def status(self, role: str, ident: int) -> Optional[Status]:
        with self.lock:
            return self.statuses.get((role, ident))

    def events_since(self, k: int) -> list[tuple[str, bool]]:
        with self.lock:
            return list(self.events[k:])

    def close(self) -> None:
        self.session.close()


class Swarm:
    """``corral up`` of the paper scenario in realtime with its dashboard (``extra``: more
    flags), run dir and stderr under ``tmp``."""

    def __init__(self, tmp: Path, *extra: str) -> None:
        self.run_dir = tmp / "run"
        self.err_path = tmp / "up.err"
        self.err = open(self.err_path, "w")  # noqa: SIM115  (the child's stderr, closed by stop)
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "corral",
                "up",
                str(PAPER),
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
        self.scenario = load(PAPER)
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
def running_swarm(tmp: Path, *extra: str) -> Iterator[Swarm]:
    """A :class:`Swarm` ready to be watched; stopped after, which must end with exit 0 and
    leave none of its processes."""
    s = Swarm(tmp, *extra)
    try:
        s.wait_ready()
        yield s
    finally:
        pids = s.pids()
        code = s.stop()
    assert code == 0, s.err_path.read_text()[-3000:]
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
    """Click at once (once visible) and return the monotonic time just before the click.

    Playwright's own actionability checks wait for animation frames, which a software-
    rendered page under load delivers slowly; that is the harness's time, not the system's."""
    from playwright.sync_api import expect

    expect(locator).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    t0 = time.monotonic()
    locator.click(force=True)
    return t0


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

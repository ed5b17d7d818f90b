"""The dashboard page in headless Chromium against a real ``corral up`` (realtime paper
scenario), watched by this test's own Zenoh client.

Part of ``make test``. Every wait is on an event with a timeout; the only fixed window
is the 2 s the issue allows for the page's edge toggle to rewire the agents. Run alone
with ``.venv/bin/python -m pytest tests/browser -q``.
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
from pathlib import Path

import numpy as np
import pytest
import zenoh

from commands.edit import send
from corral import keys
from corral.codec import decoder
from corral.messages import Config, EdgeWeight, SetEdges, State
from corral.metrics import spread
from corral.offsets import CircleOffset, offset_at
from corral.scenario import load
from net.session import client_config

from conftest import ROOT, TOPOLOGIES
from procs import CHROMIUM, CHROMIUM_ARGS, free_port, pid_alive, wait_for

PAPER = TOPOLOGIES / "paper-sim.toml"
ARTIFACTS = ROOT / "artifacts"
PAGE_TIMEOUT_MS = 30_000
RING = {(1, 2), (2, 3), (3, 4), (4, 1)}


# ---------------------------------------------------------------------------------------
# the page, in headless Chromium, against a running swarm
# ---------------------------------------------------------------------------------------
class SwarmWatcher:
    """This test's own Zenoh client: liveliness of the swarm, every UAV's newest state and
    the supervisor's newest config version."""

    def __init__(self, router: str, swarm: str, ids: list[int]) -> None:
        self.swarm = swarm
        self.session = zenoh.open(client_config(router))
        self.lock = threading.Lock()
        self.tokens: set[str] = set()
        self.states: dict[int, State] = {}
        self.version = 0
        self.decode_state = decoder(State)
        self.decode_config = decoder(Config)
        live = self.session.liveliness()
        live.declare_subscriber(keys.alive(swarm, "*", "*"), self._on_token, history=True)
        live.declare_subscriber(keys.wire(swarm, "*", "*"), self._on_token, history=True)
        for uid in ids:
            self.session.declare_subscriber(keys.state(swarm, uid), self._state_cb(uid))
        self.session.declare_subscriber(keys.config(swarm), self._on_config)

    def _on_token(self, sample) -> None:
        name = keys.relative(self.swarm, str(sample.key_expr))
        with self.lock:
            (self.tokens.add if sample.kind == zenoh.SampleKind.PUT else self.tokens.discard)(name)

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
                self.version = max(self.version, config.version)

    def wires(self) -> set[tuple[int, int]]:
        with self.lock:
            return {w for t in self.tokens if (w := keys.parse_wire(t)) is not None}

    def latest(self) -> dict[int, State]:
        with self.lock:
            return dict(self.states)

    def close(self) -> None:
        self.session.close()


class Swarm:
    def __init__(self, tmp: Path) -> None:
        self.run_dir = tmp / "run"
        self.err_path = tmp / "up.err"
        self.err = open(self.err_path, "w")  # noqa: SIM115  (the child's stderr, closed by the fixture)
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

    def pids(self) -> list[int]:
        if not self.info and (self.run_dir / "run.json").exists():
            self.info = json.loads((self.run_dir / "run.json").read_text())
        return [p["pid"] for p in self.info.get("processes", [])]

    def stop(self) -> int:
        if self.watch is not None:
            self.watch.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for pid in self.pids():  # only a process of this run (a PID may have been reused)
            if pid_alive(pid) and self.info.get("swarm", "?") in Path(f"/proc/{pid}/cmdline").read_bytes().decode(
                errors="replace"
            ):
                os.kill(pid, signal.SIGKILL)
        self.err.close()
        return self.proc.returncode


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    s = Swarm(tmp_path_factory.mktemp("dashboard"))
    try:
        s.wait_ready()
        yield s
    finally:
        code = s.stop()
    assert code == 0, s.err_path.read_text()[-3000:]
    assert not any(pid_alive(p) for p in s.pids())


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium")),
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


def click_now(locator) -> float:
    """Click at once (once visible) and return the monotonic time just before the click.

    Playwright's own actionability checks wait for animation frames, which a software-
    rendered page under load delivers slowly; that is the harness's time, not the system's."""
    from playwright.sync_api import expect

    expect(locator).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    t0 = time.monotonic()
    locator.click(force=True)
    return t0


def betas(sc, states: dict[int, State], offsets: dict[int, object]) -> list[tuple[float, float, float]]:
    out = []
    for u in sc.uav:
        st = states[u.id]
        d = offset_at(offsets[u.id], st.t_s).value
        out.append(tuple(st.pos_world_m[k] - d[k] for k in range(3)))
    return out


def ring_wired(swarm: Swarm) -> None:
    wait_for(lambda: swarm.watch.wires() == RING, timeout_s=30.0, what="the ring wired")


def restore_scenario_graph(swarm: Swarm) -> None:
    """After a test that edits the graph, whatever happened: the scenario's edges again
    (through the supervisor, not the page), so one failure does not fail the next test."""
    if swarm.watch.wires() != RING:
        edges = tuple(EdgeWeight(e.from_, e.to, e.weight) for e in swarm.scenario.edge)
        send(swarm.info["router"], swarm.info["swarm"], SetEdges(edges))
        ring_wired(swarm)


def canvas_png(page) -> np.ndarray:
    from PIL import Image

    shot = page.locator("canvas[data-engine]").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("L"), dtype=float)


def test_page_draws_the_swarm_labels_and_plots(swarm, browser):
    from playwright.sync_api import expect

    assert f"dashboard: {swarm.url}" in swarm.err_path.read_text()
    assert swarm.url.startswith("http://127.0.0.1:")
    page = open_page(browser, swarm.url)
    try:
        for uid in swarm.scenario.ids:
            expect(page.get_by_text(f"UAV {uid}", exact=True).first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_text("sim time").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_text("plant 0").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        pixels = canvas_png(page)
        assert pixels.std() > 5.0, pixels.std()  # grid, box, quadrotors: not a blank canvas
        # every plot has data: hovering its middle puts numbers in its legend
        overs = page.locator(".u-over")
        assert overs.count() == 4
        for k in range(4):
            plot = overs.nth(k)
            plot.hover()
            legend = plot.locator("xpath=ancestor::div[contains(@class, 'uplot')]").locator(".u-value")
            expect(legend.first).not_to_have_text("--", timeout=PAGE_TIMEOUT_MS)
            assert all(v != "--" for v in legend.all_inner_texts()), legend.all_inner_texts()
    finally:
        page.close()


def test_screenshot_of_the_running_paper_scenario(swarm, browser):
    from PIL import Image

    sc = swarm.scenario
    offsets = {u.id: u.offset for u in sc.uav}
    wait_for(
        lambda: len(swarm.watch.latest()) == 4 and spread(betas(sc, swarm.watch.latest(), offsets)) < 0.05,
        timeout_s=90.0,
        what="consensus",
    )  # the picture worth keeping: the square at one beta
    page = open_page(browser, swarm.url)
    try:
        close = page.locator(".mantine-Notification-closeButton")  # "software WebGL" notice
        if close.count():
            close.first.click()
        page.get_by_text("sim time").first.wait_for(timeout=PAGE_TIMEOUT_MS)
        ARTIFACTS.mkdir(exist_ok=True)
        path = ARTIFACTS / "dashboard-paper-sim.png"
        page.screenshot(path=str(path))
    finally:
        page.close()
    image = np.asarray(Image.open(path).convert("L"), dtype=float)
    assert image.shape == (900, 1400) and image.std() > 10.0


def test_turning_an_edge_off_and_on_in_the_page_rewires_the_agents(swarm, browser):
    from playwright.sync_api import expect

    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        box = page.get_by_label("1 → 2", exact=True)
        expect(box).to_be_checked(timeout=PAGE_TIMEOUT_MS)
        t0 = click_now(box)
        wait_for(lambda: swarm.watch.wires() == RING - {(1, 2)}, timeout_s=2.0, what="1 -> 2 unwired within 2 s")
        assert time.monotonic() - t0 <= 2.0
        expect(page.get_by_text("Accepted: remove edge 1 → 2").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_role("cell", name="nobody")).to_be_visible(timeout=2000)  # "who hears whom": 2 hears nobody
        t0 = click_now(box)
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=2.0, what="1 -> 2 wired again within 2 s")
        assert time.monotonic() - t0 <= 2.0
        expect(box).to_be_checked(timeout=PAGE_TIMEOUT_MS)
    finally:
        page.close()
        restore_scenario_graph(swarm)


def test_an_edit_that_breaks_the_spanning_tree_is_refused_in_the_page(swarm, browser):
    from playwright.sync_api import expect

    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        page.get_by_label("1 → 2", exact=True).click()  # a chain rooted at 2: accepted
        wait_for(lambda: swarm.watch.wires() == RING - {(1, 2)}, timeout_s=5.0, what="1 -> 2 unwired")
        version = swarm.watch.version
        second = page.get_by_label("3 → 4", exact=True)
        second.click()  # {2 -> 3} and {4 -> 1}: nobody reaches everyone
        refusal = page.get_by_text("Refused:").first
        expect(refusal).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(refusal).to_contain_text("spanning tree")
        expect(second).to_be_checked(timeout=PAGE_TIMEOUT_MS)  # the toggle springs back
        threading.Event().wait(0.5)  # bounded observation: nothing may change in this half second
        assert swarm.watch.wires() == RING - {(1, 2)}
        assert swarm.watch.version == version
        page.get_by_label("1 → 2", exact=True).click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=5.0, what="the ring back")
    finally:
        page.close()
        restore_scenario_graph(swarm)


def test_presets_weights_and_run_controls_from_the_page(swarm, browser):
    from playwright.sync_api import expect

    leader = {(e.from_, e.to) for e in load(TOPOLOGIES / "paper-sim-leader.toml").edge}
    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        page.get_by_label("preset", exact=True).click()
        page.get_by_role("option", name="paper-sim-leader", exact=True).click()
        page.get_by_role("button", name="Apply preset").click()
        wait_for(lambda: swarm.watch.wires() == leader, timeout_s=10.0, what="the leader preset wired")
        expect(page.get_by_label("1 → 3", exact=True)).to_be_checked(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_label("4 → 1", exact=True)).not_to_be_checked()
        version = swarm.watch.version
        page.get_by_label("a 1 → 2", exact=True).fill("2.5")
        page.get_by_role("button", name="Apply weights").click()
        expect(page.get_by_role("cell", name="1 (2.5)")).to_be_visible(timeout=PAGE_TIMEOUT_MS)  # 2 hears 1, a = 2.5
        wait_for(lambda: swarm.watch.version == version + 1, timeout_s=10.0, what="one new version for the weights")
        page.get_by_label("preset", exact=True).click()
        page.get_by_role("option", name="paper-sim", exact=True).click()
        page.get_by_role("button", name="Apply preset").click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=10.0, what="the ring preset wired")
        expect(page.get_by_role("cell", name="1 (1)")).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        tab(page, "Run")
        page.get_by_role("button", name="Pause").click()  # a realtime plant follows the wall clock
        expect(page.get_by_text("Refused: pause works in lockstep only").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    finally:
        page.close()
        restore_scenario_graph(swarm)


def test_two_pages_see_the_same_and_a_late_one_sees_it_all(swarm, browser):
    from playwright.sync_api import expect

    ring_wired(swarm)
    first, second = open_page(browser, swarm.url), open_page(browser, swarm.url)
    late = None
    try:
        for page in (first, second):
            tab(page, "Topology")
        first.get_by_label("2 → 3", exact=True).click()
        wait_for(lambda: swarm.watch.wires() == RING - {(2, 3)}, timeout_s=10.0, what="2 -> 3 unwired")
        expect(second.get_by_label("2 → 3", exact=True)).not_to_be_checked(timeout=PAGE_TIMEOUT_MS)
        expect(second.get_by_text("Accepted: remove edge 2 → 3").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        late = open_page(browser, swarm.url)
        for uid in swarm.scenario.ids:
            expect(late.get_by_text(f"UAV {uid}", exact=True).first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        tab(late, "Topology")
        expect(late.get_by_label("2 → 3", exact=True)).not_to_be_checked(timeout=PAGE_TIMEOUT_MS)
        expect(late.get_by_label("1 → 2", exact=True)).to_be_checked(timeout=PAGE_TIMEOUT_MS)
        expect(late.get_by_role("cell", name="nobody")).to_be_visible(timeout=PAGE_TIMEOUT_MS)  # 3 hears nobody
        assert canvas_png(late).std() > 5.0  # the late page draws the scene too
        second.get_by_label("2 → 3", exact=True).click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=10.0, what="the ring back")
        for page in (first, late):
            expect(page.get_by_label("2 → 3", exact=True)).to_be_checked(timeout=PAGE_TIMEOUT_MS)
    finally:
        for page in (first, second, late):
            if page is not None:
                page.close()
        restore_scenario_graph(swarm)


def test_an_offset_edit_from_the_page_moves_the_formation_and_keeps_consensus(swarm, browser):
    from playwright.sync_api import expect

    sc = swarm.scenario
    old = {u.id: u.offset for u in sc.uav}
    new = {u.id: CircleOffset(radius=0.6, rate=u.offset.rate, phase=u.offset.phase) for u in sc.uav}

    def radius_m() -> float:
        pts = np.array([s.pos_world_m for s in swarm.watch.latest().values()])
        return float(np.mean(np.linalg.norm(pts[:, :2] - pts[:, :2].mean(axis=0), axis=1)))

    wait_for(
        lambda: len(swarm.watch.latest()) == 4 and spread(betas(sc, swarm.watch.latest(), old)) < 0.05,
        timeout_s=90.0,
        what="consensus in the scenario's formation",
    )
    assert radius_m() == pytest.approx(1.2, abs=0.1)
    before = {i: s.pos_world_m for i, s in swarm.watch.latest().items()}
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Formation")
        radius = page.get_by_label("radius (m)", exact=True)
        expect(radius).to_have_value("1.2", timeout=PAGE_TIMEOUT_MS)
        radius.fill("0.6")
        page.get_by_role("button", name="Apply formation").click()
        expect(page.get_by_text("Accepted: circle formation").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        t_edit = max(s.t_s for s in swarm.watch.latest().values())
        wait_for(lambda: abs(radius_m() - 0.6) < 0.05, timeout_s=15.0, what="the formation to shrink to 0.6 m")
        moved = {i: np.linalg.norm(np.subtract(s.pos_world_m, before[i])) for i, s in swarm.watch.latest().items()}
        assert min(moved.values()) > 0.3, moved
        # after the 2 s transition beta uses the new offsets; consensus holds there
        wait_for(
            lambda: (
                min(s.t_s for s in swarm.watch.latest().values()) > t_edit + 2.5
                and spread(betas(sc, swarm.watch.latest(), new)) < 0.05
            ),
            timeout_s=60.0,
            what="consensus after the edit",
        )
        worst, t_start = 0.0, max(s.t_s for s in swarm.watch.latest().values())
        seen = threading.Event()
        while (
            max(s.t_s for s in swarm.watch.latest().values()) < t_start + 2.0
        ):  # two simulated seconds, every state we get
            worst = max(worst, spread(betas(sc, swarm.watch.latest(), new)))
            seen.wait(0.02)
        assert worst < 0.05, worst
        tab(page, "Run")
        page.get_by_role("button", name="Reset to scenario").click()
        expect(page.get_by_text("Accepted: reset to scenario").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    finally:
        page.close()


def test_any_edge_from_the_dropdowns_and_a_self_loop_refused(swarm, browser):
    from playwright.sync_api import expect

    def pick(label: str, value: str) -> None:
        page.get_by_label(label, exact=True).click()
        page.get_by_role("option", name=value, exact=True).click()

    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        pick("from j", "1")
        pick("to i", "3")
        page.get_by_role("button", name="Add edge").click()
        wait_for(lambda: swarm.watch.wires() == RING | {(1, 3)}, timeout_s=10.0, what="1 -> 3 wired")
        expect(page.get_by_text("Accepted: add edge 1 → 3").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        page.get_by_role("button", name="Remove edge").click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=10.0, what="1 -> 3 unwired")
        pick("to i", "1")
        version = swarm.watch.version
        page.get_by_role("button", name="Add edge").click()
        expect(page.get_by_text("Refused: self loop on UAV 1").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        assert swarm.watch.wires() == RING and swarm.watch.version == version
    finally:
        page.close()
        restore_scenario_graph(swarm)

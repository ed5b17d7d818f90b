"""The dashboard page in headless Chromium against a real ``corral up`` (realtime paper
scenario), watched by this test's own Zenoh client.

Part of ``make test``. Every wait is on an event with a timeout; the only fixed window
is the 2 s the issue allows for the page's edge toggle to rewire the agents. Run alone
with ``.venv/bin/python -m pytest tests/browser -q``. The swarm, the watcher and the
page's helpers are in ``swarm_page.py``; the Faults tab's tests in ``test_faults_tab.py``.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from corral.commands.edit import send
from corral.messages import EdgeWeight, Pause, SetEdges, State
from corral.metrics import spread
from corral.offsets import CircleOffset, offset_at
from corral.scenario import load

from conftest import ROOT, TOPOLOGIES
from procs import wait_for
from swarm_page import (
    PAGE_TIMEOUT_MS,
    Swarm,
    assert_scene_drawn,
    box_edge_coverage,
    chromium,
    click_now,
    close_notices,
    open_page,
    pick,
    running_swarm,
    tab,
)

ARTIFACTS = ROOT / "artifacts"
RING = {(1, 2), (2, 3), (3, 4), (4, 1)}


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    with running_swarm(tmp_path_factory.mktemp("dashboard")) as s:
        yield s


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium")) as ctx:
        yield ctx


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
        close_notices(page)  # the "software WebGL" notice covers a corner of the canvas
        assert_scene_drawn(page, swarm)  # the box and every UAV with its label where the camera puts them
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
        close_notices(page)
        page.get_by_text("sim time").first.wait_for(timeout=PAGE_TIMEOUT_MS)
        ARTIFACTS.mkdir(exist_ok=True)
        path = ARTIFACTS / "dashboard-paper-sim.png"
        page_box = page.locator("canvas[data-engine]").bounding_box()
        assert_scene_drawn(page, swarm)
        page.screenshot(path=str(path))
    finally:
        page.close()
    image = np.asarray(Image.open(path).convert("RGB"), dtype=float)
    assert image.shape == (900, 1400, 3)
    box = page_box  # the canvas inside the page: the scene must be drawn there, as on the canvas itself
    canvas = image[round(box["y"]) : round(box["y"] + box["height"]), round(box["x"]) : round(box["x"] + box["width"])]
    on_edges = box_edge_coverage(canvas, sc)
    assert on_edges >= 0.85, f"the screenshot shows only {on_edges:.0%} of the box's projected edges"


def test_turning_an_edge_off_and_on_in_the_page_rewires_the_agents(swarm, browser):
    from playwright.sync_api import expect

    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        box = page.get_by_label("1 → 2", exact=True)
        expect(box).to_be_checked(timeout=PAGE_TIMEOUT_MS)
        # within 2 s of the page's getting the press (click_now: Playwright's delivery of it is not timed)
        pressed_s = click_now(box)
        wait_for(lambda: swarm.watch.wires() == RING - {(1, 2)}, what="1 -> 2 unwired")
        unwired_s = swarm.watch.changed_at("wire/1/2") - pressed_s
        assert unwired_s <= 2.0
        expect(page.get_by_text("Accepted: remove edge 1 → 2").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_role("cell", name="nobody")).to_be_visible(timeout=2000)  # "who hears whom": 2 hears nobody
        pressed_s = click_now(box)
        wait_for(lambda: swarm.watch.wires() == RING, what="1 -> 2 wired again")
        wired_s = swarm.watch.changed_at("wire/1/2") - pressed_s
        assert wired_s <= 2.0
        print(f"1 -> 2 unwired {unwired_s:.3f} s after the page got the press, wired again {wired_s:.3f} s after")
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
        weights = {(e.from_id, e.to_id): e.weight for e in swarm.watch.config.edges}
        assert set(weights) == leader and weights[(1, 2)] == 2.5, weights  # only that weight changed
        assert all(w == 1.0 for e, w in weights.items() if e != (1, 2)), weights
        page.get_by_label("preset", exact=True).click()
        page.get_by_role("option", name="paper-sim", exact=True).click()
        page.get_by_role("button", name="Apply preset").click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=10.0, what="the ring preset wired")
        expect(page.get_by_role("cell", name="1 (1)")).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        wait_for(lambda: {(e.from_id, e.to_id) for e in swarm.watch.config.edges} == RING, what="the ring in config")
        assert all(e.weight == 1.0 for e in swarm.watch.config.edges)  # the preset's weights, not 2.5
        tab(page, "Run")
        version = swarm.watch.version
        page.get_by_role("button", name="Pause").click()  # realtime: the plant holds its clock
        expect(page.get_by_text("Accepted: pause: paused").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        paused_t_s = [swarm.watch.latest()[1].t_s]  # a state may still be on its way: until two agree
        wait_for(lambda: paused_t_s.append(swarm.watch.latest()[1].t_s) or paused_t_s[-1] == paused_t_s[-2])
        threading.Event().wait(1.0)  # paused: no state in this second (bounded observation)
        assert swarm.watch.latest()[1].t_s == paused_t_s[-1]
        page.get_by_role("button", name="Resume").click()
        expect(page.get_by_text("Accepted: resume: resumed").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        wait_for(lambda: swarm.watch.latest()[1].t_s > paused_t_s[-1] + 1.0, what="the flight going on after resume")
        assert swarm.watch.version == version  # pause and resume change no configuration
    finally:
        page.close()
        send(swarm.info["router"], swarm.info["swarm"], Pause(False))  # whatever happened: flying for the next test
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
        close_notices(late)
        assert_scene_drawn(late, swarm)  # the late page draws the scene too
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

    ring_wired(swarm)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Topology")
        pick(page, "from j", "1")
        pick(page, "to i", "3")
        page.get_by_role("button", name="Add edge").click()
        wait_for(lambda: swarm.watch.wires() == RING | {(1, 3)}, timeout_s=10.0, what="1 -> 3 wired")
        expect(page.get_by_text("Accepted: add edge 1 → 3").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        page.get_by_role("button", name="Remove edge").click()
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=10.0, what="1 -> 3 unwired")
        pick(page, "to i", "1")
        version = swarm.watch.version
        page.get_by_role("button", name="Add edge").click()
        expect(page.get_by_text("Refused: self loop on UAV 1").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        assert swarm.watch.wires() == RING and swarm.watch.version == version
    finally:
        page.close()
        restore_scenario_graph(swarm)

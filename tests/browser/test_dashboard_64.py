"""The dashboard of a real swarm: 64 UAVs in realtime (``corral new 64``, the shipped
vehicle and rates), one page in headless Chromium at 1400 x 1000.

- every tab fits: no part of the page scrolls past two screens (2,000 px);
- no two labels in the scene overlap: with the camera on the swarm, the page says which
  UAVs it labels, and their labels' boxes, where that camera projects them (the
  dashboard's own camera rule, as the figure tests check), do not meet; and each one's text
  is drawn there (then the page is saved for the README, ``artifacts/dashboard-64.png``);
- an edge added and removed from the Topology tab's form is accepted and rewires the agents
  within 2 s of the page getting the press;

On 2 cores the 64 agents, the plant, the router, the dashboard and a software-rendered
browser share the machine: the module's swarm takes about 15 s to come up and the page
30-60 s to draw its first frame.
"""

from __future__ import annotations

import itertools
import re
import time

import numpy as np
import pytest

from corral import scene
from corral.commands.edit import send
from corral.dashboard import labels
from corral.messages import Pause
from corral.new_scenario import scenario_text

from conftest import ROOT
from procs import wait_for
from swarm_page import canvas_rgb, chromium, click_now, close_notices, pick, running_swarm, tab, text_pixels_above

pytestmark = pytest.mark.slow  # (its own timeout: the swarm and the page take minutes to come up under load)
ARTIFACTS = ROOT / "artifacts"
N = 64
TWO_SCREENS_PX = 2000
SLOW_PAGE_MS = 180_000  # the first frame of a software-rendered page beside 66 processes on 2 cores


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dashboard64")
    path = tmp / "swarm-64.toml"
    path.write_text(scenario_text(N, duration_s=600.0))
    with running_swarm(tmp, scenario=path) as s:
        yield s


@pytest.fixture(scope="module")
def page(swarm, tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium64")) as browser:
        browser.set_default_timeout(SLOW_PAGE_MS)
        page = browser.new_page()
        page.set_viewport_size({"width": 1400, "height": 1000})
        page.goto(swarm.url)
        page.get_by_text("UAVs 1–12 of 64").first.wait_for(timeout=SLOW_PAGE_MS)
        close_notices(page)
        yield page
        page.close()


def tallest_px(page) -> int:
    """The largest scroll height of any element of the page, px."""
    return page.evaluate("() => Math.max(...[...document.querySelectorAll('*')].map(e => e.scrollHeight))")


def test_every_tab_fits_within_two_screens_at_64_uavs(page):
    from playwright.sync_api import expect

    expect(page.get_by_text("agents (64)").first).to_be_visible(timeout=SLOW_PAGE_MS)
    heights = {}
    for name, shown in (
        ("Status", "sort UAVs by"),
        ("Topology", "from j"),
        ("Formation", "its constant offset (m)"),
        ("Faults", "Process faults"),
        ("Run", "Pause"),
    ):
        tab(page, name)
        expect(page.get_by_text(shown).first).to_be_visible(timeout=SLOW_PAGE_MS)
        heights[name] = tallest_px(page)
    print("tallest part of the page by tab (px):", heights)
    assert max(heights.values()) <= TWO_SCREENS_PX, heights
    assert page.locator(".u-over").count() == 4  # the plots: spread, margin, and the beta percentiles
    expect(page.get_by_text("median").first).to_be_visible()


def labelled(page) -> list[int]:
    text = page.get_by_text(re.compile(r"^Labelled: ")).first.inner_text(timeout=SLOW_PAGE_MS)
    if text.startswith("Labelled: every UAV"):
        return list(range(1, N + 1))
    if text.startswith("Labelled: UAV none"):
        return []
    return [int(x) for x in re.match(r"Labelled: UAV ([\d, ]+) \(", text).group(1).split(", ")]


def settled_labels(page) -> list[int]:
    """The labelled UAVs once the page's list has stayed the same for a second."""
    seen: dict = {"list": None, "since": 0.0}

    def steady() -> bool:
        now, at = labelled(page), time.monotonic()
        if now != seen["list"]:
            seen["list"], seen["since"] = now, at
        return at - seen["since"] >= 1.0

    wait_for(steady, timeout_s=60.0, what="the labelled UAVs to settle")
    return seen["list"]


def test_no_two_labels_overlap_in_the_scene_and_each_is_drawn(swarm, page):
    """The swarm paused (the labels are picked again ten times a second as the UAVs move:
    a check of a moving swarm would race the page), with the camera on the swarm (the
    Status tab's "camera on: the swarm"; gathered at consensus, it then fills the canvas)
    and then on the box: the labels the page lists, at the UAVs' positions, as that camera
    sees them, are pairwise apart, and each one's text is drawn above its UAV."""
    tab(page, "Status")
    wait_for(lambda: len(swarm.watch.latest()) == N, timeout_s=60.0, what="every UAV's state")
    reply = send(swarm.info["router"], swarm.info["swarm"], Pause(True))
    assert reply is not None and reply.accepted, reply
    try:
        for view in ("the swarm", "the box"):
            page.get_by_role("button", name=view).click()
            latest = swarm.watch.latest()
            positions = [s.pos_world_m for s in latest.values()]
            if view == "the swarm":
                camera = scene.initial_camera(*scene.swarm_extent(positions))
                wait_for(lambda: len(labelled(page)) >= 4, timeout_s=120.0, what="four labels, the camera on the swarm")
            else:
                lo, hi = scene.page_box(swarm.scenario.box.bounds, [u.position for u in swarm.scenario.uav])
                camera = scene.initial_camera(lo, hi)
            shown = settled_labels(page)
            rgb = canvas_rgb(page)
            h, w = rgb.shape[:2]
            above = [np.asarray(latest[i].pos_world_m) + [0, 0, scene.UAV_LABEL_ABOVE_M] for i in shown]
            anchors = scene.project_px(above, camera, (w, h))
            boxes = [labels.label_box_px(a, f"UAV {i}") for a, i in zip(anchors, shown)]
            touching = [
                (shown[a], shown[b])
                for a, b in itertools.combinations(range(len(shown)), 2)
                if labels.overlap(boxes[a], boxes[b])
            ]
            print(f"camera on {view}: labelled {shown}")
            assert shown and touching == [], f"labels overlap: {touching}"
            for i, anchor in zip(shown, anchors):
                assert text_pixels_above(rgb, anchor[None, :]) >= 10, f"no label text above UAV {i}"
            if view == "the swarm":
                ARTIFACTS.mkdir(exist_ok=True)
                page.screenshot(path=str(ARTIFACTS / "dashboard-64.png"))  # for the README: the checks above hold
    finally:
        reply = send(swarm.info["router"], swarm.info["swarm"], Pause(False))
        assert reply is not None and reply.accepted, reply


def test_an_edge_added_and_removed_from_the_topology_tab_rewires_within_2_s(swarm, page):
    from playwright.sync_api import expect

    j, i = 1, 33  # not an edge of the ring with chords
    assert (j, i) not in {(e.from_, e.to) for e in swarm.scenario.edge}
    wait_for(lambda: len(swarm.watch.wires()) == len(swarm.scenario.edge), timeout_s=60.0, what="every edge wired")
    tab(page, "Topology")
    pick(page, "from j", str(j))
    pick(page, "to i", str(i))
    pressed_s = click_now(page.get_by_role("button", name="Add edge"))
    wait_for(lambda: (j, i) in swarm.watch.wires(), timeout_s=30.0, what=f"{j} -> {i} wired")
    wired_s = swarm.watch.changed_at(f"wire/{j}/{i}") - pressed_s
    expect(page.get_by_text(f"Accepted: add edge {j} → {i}").first).to_be_visible(timeout=SLOW_PAGE_MS)
    pressed_s = click_now(page.get_by_role("button", name="Remove edge"))
    wait_for(lambda: (j, i) not in swarm.watch.wires(), timeout_s=30.0, what=f"{j} -> {i} unwired")
    unwired_s = swarm.watch.changed_at(f"wire/{j}/{i}") - pressed_s
    expect(page.get_by_text(f"Accepted: remove edge {j} → {i}").first).to_be_visible(timeout=SLOW_PAGE_MS)
    print(f"{j} -> {i} wired {wired_s:.3f} s after the page got the press, unwired {unwired_s:.3f} s after")
    assert wired_s <= 2.0 and unwired_s <= 2.0

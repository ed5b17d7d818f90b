"""The Faults tab's lies and link faults in headless Chromium against a real ``corral up``
(realtime paper scenario, ``--restart on-failure``, no ``--link-*``: no agent has a link
proxy at the start), watched by this test's own Zenoh client (issue 36's "the Faults tab
does all faults").

- A frozen lie of agent 2 from the page: refused first without "force" (paper-sim's ring
  and f = 0 do not tolerate it: the supervisor's reason, as ``corral fault lie`` gets it),
  then accepted forced: the newest config holds it, the Status tab names the liar; Honest
  ends it (config and page). At the end the summary's ``resilience.adversaries`` lists it.
- A 100 ms link delay set from the page on agent 3, which had no proxy: the supervisor
  starts one and restarts agent 3 behind it (a new PID, a proxy in run.json); UAV 3's
  command delay in the plant's states rises to about the round trip, the others' do not;
  the summary says the UAV stayed in the box and records the restart.

Every wait is on a condition with a timeout. Run alone with
``.venv/bin/python -m pytest tests/browser/test_faults_tab_lies_links.py -q``.
"""

from __future__ import annotations

import json
import signal

import pytest

from procs import pid_alive, wait_for
from swarm_page import PAGE_TIMEOUT_MS, chromium, close_notices, pick, running_swarm, tab

LINK_DELAY_MS = 100.0
LIES_FOLDER, LINKS_FOLDER = "Lies (an agent lies on its own share)", "Link faults (wall time, any agent)"


def open_slowly(browser, url: str):
    """:func:`swarm_page.open_page`, waiting up to three times as long for the first draw: on
    2 cores shared at a load of 30 the software-rendered page took 29 s to show its tables."""
    page = browser.new_page()
    page.goto(url)
    page.get_by_text("UAV 1", exact=True).first.wait_for(timeout=3 * PAGE_TIMEOUT_MS)
    return page


def command_delay_s(swarm, uid: int) -> float:
    state = swarm.watch.latest().get(uid)
    return float("nan") if state is None else state.command_delay_s


DONE: dict[str, object] = {}  # what the tests before the summary's did (a test deselected did nothing)


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("faults-tab-lies-links")
    with running_swarm(tmp, "--restart", "on-failure", "--summary", str(tmp / "summary.json")) as s:
        s.summary = tmp / "summary.json"
        yield s


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium")) as ctx:
        yield ctx


def test_a_lie_started_and_stopped_from_the_page_is_refused_unforced_and_shown(swarm, browser):
    from playwright.sync_api import expect

    wait_for(lambda: len(swarm.watch.latest()) == 4, timeout_s=60.0, what="every UAV's state")
    page = open_slowly(browser, swarm.url)
    try:
        close_notices(page)
        expect(page.get_by_text("liars none").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        tab(page, "Faults")
        page.get_by_text(LIES_FOLDER, exact=True).click()  # (folded until opened: a lighter first page)
        # a lie the graph does not tolerate (the ring, f = 0): refused with the supervisor's reason
        pick(page, "liar", "agent/2")
        pick(page, "kind", "frozen")
        version = swarm.watch.version
        page.get_by_role("button", name="Lie", exact=True).click()
        refused = page.get_by_text("Refused: UAV 2 lying would steer the swarm").first
        expect(refused).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        assert refused.inner_text().endswith("(force to apply anyway) (lie agent/2 frozen from now)")
        assert swarm.watch.version == version  # nothing in force
        # forced: accepted, in force, and named in the Status tab
        page.get_by_label("force (untolerated)", exact=True).check()
        page.get_by_role("button", name="Lie", exact=True).click()
        expect(page.get_by_text("Accepted: lie agent/2 frozen from now (forced)").first).to_be_visible(
            timeout=PAGE_TIMEOUT_MS
        )
        wait_for(lambda: swarm.watch.version == version + 1, timeout_s=10.0, what="the lie's version")
        liars = swarm.watch.config.adversaries
        assert [(a.id, a.kind) for a in liars] == [(2, "frozen")] and liars[0].start_s > 0.0
        DONE["lie"] = liars[0]
        tab(page, "Status")
        expect(page.get_by_text(f"UAV 2: frozen from {liars[0].start_s:.1f} s").first).to_be_visible(
            timeout=PAGE_TIMEOUT_MS
        )
        tab(page, "Faults")
        page.get_by_role("button", name="Honest", exact=True).click()
        expect(page.get_by_text("Accepted: honest agent/2").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        wait_for(lambda: swarm.watch.config.adversaries == (), timeout_s=10.0, what="agent 2 honest")
        tab(page, "Status")
        expect(page.get_by_text("liars none").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    finally:
        page.close()


def test_a_link_delay_set_from_the_page_on_an_agent_without_a_proxy_shows_in_its_command_delay(swarm, browser):
    from playwright.sync_api import expect

    assert "agent/3" not in swarm.run_json().get("link_faults", {})  # no proxy for it (none at the start)
    wait_for(lambda: len(swarm.watch.latest()) == 4, timeout_s=60.0, what="every UAV's state")
    wait_for(lambda: command_delay_s(swarm, 3) < 0.1, timeout_s=30.0, what="UAV 3's command delay small")
    old_pid = swarm.pid_of("agent", 3)
    page = open_slowly(browser, swarm.url)
    try:
        tab(page, "Faults")
        page.get_by_text(LINKS_FOLDER, exact=True).click()
        pick(page, "link of", "agent/3")
        page.get_by_label("link delay (ms)", exact=True).fill(f"{LINK_DELAY_MS:g}")
        page.get_by_role("button", name="Set link").click()
        expect(
            page.get_by_text("Accepted: link agent/3: delay 100 ms, jitter 0 ms, loss 0: started a link proxy").first
        ).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        DONE["link"] = True
        wait_for(lambda: swarm.pid_of("agent", 3) not in (None, old_pid), timeout_s=10.0, what="a new PID")
        assert not pid_alive(old_pid)
        info = swarm.run_json()
        assert info["link_faults"]["agent/3"]["settings"]["delay_ms"] == LINK_DELAY_MS
        assert any(p["role"] == "proxy" and p["id"] == "agent-3" for p in info["processes"])
        # its command delay: its state down the link and its command back up, 100 ms each
        wait_for(lambda: command_delay_s(swarm, 3) >= 0.18, timeout_s=30.0, what="UAV 3's command delay >= 0.18 s")
        assert all(command_delay_s(swarm, u) < 0.1 for u in (1, 2, 4))
        page.get_by_role("button", name="Show link").click()
        expect(page.get_by_text("Accepted: show link agent/3: agent/3: delay 100 ms").first).to_be_visible(
            timeout=PAGE_TIMEOUT_MS
        )
    finally:
        page.close()


def test_the_summary_lists_the_liar_and_the_restart_behind_the_proxy_and_the_uavs_stayed_in_the_box(swarm):
    if not DONE:
        pytest.skip("the tests before it did not run")
    swarm.proc.send_signal(signal.SIGINT)  # (the fixture's stop finds it ended: 130, as Ctrl-C)
    swarm.proc.wait(60)
    s = json.loads(swarm.summary.read_text())
    assert s["violations"] == 0 and not s["flipped"], s.get("verdict")
    if "lie" in DONE:
        lie = DONE["lie"]
        assert s["resilience"]["adversaries"] == [f"UAV 2: frozen from {lie.start_s:g} s"], s["resilience"]
        assert s["resilience"]["normal_ids"] == [1, 3, 4]
    if "link" in DONE:
        assert s["uav"]["3"]["command_delay_s"] >= 0.18 and s["uav"]["1"]["command_delay_s"] < 0.1
        assert [(f["action"], f["process"]) for f in s["process_faults"]] == [("restart", "agent/3")]
        assert s["processes"]["proxy-agent-3"]["up_chunks"] > 100

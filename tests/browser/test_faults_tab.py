"""The dashboard's Faults tab in headless Chromium against a real ``corral up`` (realtime
paper scenario, ``--restart on-failure``), watched by this test's own Zenoh client
(issue 11's "Chromium tests drive the Faults tab").

- A 500 ms delay set on edge 1 → 2 in the page: the supervisor's newest config holds
  exactly that fault; the page draws it (purple dashes appear on the canvas, which had
  none, and the tab's table says 500 ms acts on 1 → 2); agent 2's share of UAV 1 ages to
  about 0.5 s (in agent 2's own status and in the page), the other edges' shares do not.
  "Clear all faults": no fault in force, the dashes go, the age falls back.
- A kill of agent 3 from the page: the supervisor's reply in the page, agent 3's alive
  token goes and comes back (a new PID in run.json; ``corral up`` restarted it), its wire
  token 2 → 3 too, and the page shows agent 3 alive again.
- A stop of agent 2 for 2 s from the page: its alive token goes (the 1 s lease) and comes
  back once the supervisor continues it.

Every wait is on a condition with a timeout. Run alone with
``.venv/bin/python -m pytest tests/browser/test_faults_tab.py -q``.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

from corral.commands.edit import send
from corral.faults.edge import DelayFault
from corral.messages import SetFaults

from procs import pid_alive, wait_for
from swarm_page import (
    PAGE_TIMEOUT_MS,
    canvas_rgb,
    chromium,
    click_now,
    close_notices,
    open_page,
    pick,
    running_swarm,
    tab,
)

RING = {(1, 2), (2, 3), (3, 4), (4, 1)}
DELAY_MS = 500.0
NO_DASHES_PX = 10  # purple pixels the canvas may have without a fault (it had 0 when measured)
DASHES_PX = 60  # ... and at least this many once an edge's dashes are drawn (about 150 measured)


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    with running_swarm(tmp_path_factory.mktemp("faults-tab"), "--restart", "on-failure") as s:
        yield s


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium")) as ctx:
        yield ctx


def purple_px(page) -> int:
    """Pixels of the canvas in the faulty edges' purple (scene.FAULT_COLOUR, 150 40 200):
    red and blue well above green, which no UAV colour, trail, grid or box has."""
    rgb = canvas_rgb(page)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.count_nonzero((b - g > 60) & (r - g > 40)))


def cell(page, first: str, column: int) -> str:
    """The text of ``column`` in the visible table row whose first cell is ``first``."""
    row = page.get_by_role("row").filter(has=page.get_by_role("cell", name=first, exact=True))
    return row.first.get_by_role("cell").nth(column).inner_text(timeout=PAGE_TIMEOUT_MS).strip()


def age_in_page(page, edge: str) -> float:
    """Agent i's share age for j (s) in the Faults tab's row of edge ``edge`` (nan: none yet)."""
    text = cell(page, edge, 2)
    match = re.fullmatch(r"(\d+\.\d+)( \(old\))?", text)
    return float(match.group(1)) if match else float("nan")


def share_age_s(swarm, receiver: int, sender: int) -> float:
    status = swarm.watch.status("agent", receiver)
    return float("nan") if status is None else status.share_age_s.get(sender, float("nan"))


def clear_faults(swarm) -> None:
    """After a test, whatever happened: no faults (through the supervisor, not the page)."""
    if swarm.watch.config is not None and swarm.watch.config.faults:
        send(swarm.info["router"], swarm.info["swarm"], SetFaults(()))


def test_a_delay_set_on_one_edge_in_the_page_is_drawn_and_ages_the_receivers_share(swarm, browser):
    from playwright.sync_api import expect

    wait_for(lambda: swarm.watch.wires() == RING, timeout_s=60.0, what="the ring wired")
    wait_for(lambda: share_age_s(swarm, 2, 1) < 0.1, timeout_s=30.0, what="agent 2's status, fresh shares")
    page = open_page(browser, swarm.url)
    try:
        close_notices(page)
        tab(page, "Faults")
        wait_for(lambda: age_in_page(page, "1 → 2") < 0.1, timeout_s=30.0, what="the page's share age of 1 → 2")
        assert cell(page, "1 → 2", 1) == "–"  # nothing acts on it
        assert purple_px(page) < NO_DASHES_PX
        version = swarm.watch.version

        pick(page, "edge", "1 → 2")
        page.get_by_label("delay (ms)", exact=True).fill(f"{DELAY_MS:g}")
        page.get_by_role("button", name="Apply fault").click()
        expect(page.get_by_text("Accepted: fault on 1 → 2: delay 500 ms").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        wait_for(lambda: swarm.watch.version == version + 1, timeout_s=10.0, what="one new config version")
        assert swarm.watch.config.faults == (DelayFault(edge=(1, 2), delay_ms=DELAY_MS),)

        # drawn: the dashes on the canvas, and the tab's table
        wait_for(lambda: purple_px(page) >= DASHES_PX, timeout_s=20.0, what="the faulty edge's dashes drawn")
        expect(page.get_by_role("cell", name="500 ms", exact=True)).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_text("delay 500 ms on 1 -> 2").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)

        # the receiver's share age rises to the delay: in agent 2's status, then in the page
        wait_for(
            lambda: 0.45 <= share_age_s(swarm, 2, 1) <= 0.6, timeout_s=15.0, what="agent 2's share of 1 aged 0.5 s"
        )
        wait_for(lambda: 0.45 <= age_in_page(page, "1 → 2") <= 0.6, timeout_s=15.0, what="0.5 s in the page")
        assert share_age_s(swarm, 3, 2) < 0.1 and age_in_page(page, "2 → 3") < 0.1  # one edge only
        assert float(cell(page, "agent 2", 2)) >= 0.45  # agent 2's largest share age

        page.get_by_role("button", name="Clear all faults").click()
        expect(page.get_by_text("Accepted: clear all faults").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        wait_for(lambda: swarm.watch.config.faults == (), timeout_s=10.0, what="no faults in force")
        wait_for(lambda: purple_px(page) < NO_DASHES_PX, timeout_s=20.0, what="the dashes gone")
        wait_for(lambda: share_age_s(swarm, 2, 1) < 0.1, timeout_s=15.0, what="agent 2's share of 1 fresh again")
        wait_for(lambda: age_in_page(page, "1 → 2") < 0.1, timeout_s=15.0, what="the page's share age fresh again")
        expect(page.get_by_role("cell", name="500 ms", exact=True)).to_have_count(0)
    finally:
        page.close()
        clear_faults(swarm)


def gone_then_back(events: list[tuple[str, bool]], name: str) -> bool:
    """``name`` removed and, later, present again in ``events``."""
    gone = next((k for k, (n, present) in enumerate(events) if n == name and not present), None)
    return gone is not None and any(n == name and present for n, present in events[gone + 1 :])


def test_a_kill_from_the_page_is_followed_by_a_rejoin(swarm, browser):
    from playwright.sync_api import expect

    wait_for(lambda: swarm.watch.wires() == RING, timeout_s=60.0, what="the ring wired")
    old_pid = swarm.pid_of("agent", 3)
    assert old_pid is not None and pid_alive(old_pid)
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Faults")
        pick(page, "process", "agent/3")
        seen = len(swarm.watch.events_since(0))
        page.get_by_role("button", name="Kill").click()
        expect(page.get_by_text(f"Accepted: kill agent/3: killed agent/3 (pid {old_pid})").first).to_be_visible(
            timeout=PAGE_TIMEOUT_MS
        )
        wait_for(
            lambda: gone_then_back(swarm.watch.events_since(seen), "alive/agent/3"),
            timeout_s=30.0,
            what="agent 3's alive token gone and back",
        )
        assert not pid_alive(old_pid)
        wait_for(lambda: swarm.pid_of("agent", 3) not in (None, old_pid), timeout_s=10.0, what="a new PID")
        assert pid_alive(swarm.pid_of("agent", 3))
        wait_for(lambda: swarm.watch.wires() == RING, timeout_s=30.0, what="agent 3 wired to 2 again")
        assert gone_then_back(swarm.watch.events_since(seen), "wire/2/3")
        wait_for(lambda: cell(page, "agent 3", 1) == "yes", timeout_s=15.0, what="the page: agent 3 alive")
    finally:
        page.close()


def test_a_stop_for_two_seconds_from_the_page_is_seen_and_continued(swarm, browser):
    from playwright.sync_api import expect

    wait_for(lambda: "alive/agent/2" in swarm.watch.tokens, timeout_s=30.0, what="agent 2 alive")
    page = open_page(browser, swarm.url)
    try:
        tab(page, "Faults")
        pick(page, "process", "agent/2")
        page.get_by_label("stop for (s; 0: until Continue)", exact=True).fill("2")
        seen = len(swarm.watch.events_since(0))
        pid = swarm.pid_of("agent", 2)
        assert pid is not None and pid_alive(pid)
        # (timed from the page's press: Playwright can take longer to deliver a click to a page
        # under load than the 0.5 s the stop was once given to be seen)
        pressed_s = click_now(page.get_by_role("button", name="Stop"))
        wait_for(lambda: process_state(pid) == "T", timeout_s=10.0, what="agent 2's process stopped (state T)")
        expect(page.get_by_text("Accepted: stop agent/2 for 2 s: stopped agent/2").first).to_be_visible(
            timeout=PAGE_TIMEOUT_MS
        )
        wait_for(lambda: process_state(pid) not in ("T", None), timeout_s=10.0, what="agent 2's process continued")
        assert time.time() - pressed_s >= 1.99  # stopped, after the press, for the 2 s asked (ms clocks)
        wait_for(
            lambda: gone_then_back(swarm.watch.events_since(seen), "alive/agent/2"),
            timeout_s=20.0,
            what="agent 2's alive token gone and back after the supervisor's SIGCONT",
        )
        assert swarm.pid_of("agent", 2) == pid and pid_alive(pid)  # continued, not restarted
        sent = swarm.watch.status("agent", 2).sent
        wait_for(lambda: swarm.watch.status("agent", 2).sent > sent, timeout_s=10.0, what="agent 2 sending again")
    finally:
        page.close()


def process_state(pid: int) -> str | None:
    """The kernel's one-letter state of ``pid`` (R, S, T for stopped ...), None once gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return None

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

from procs import pid_alive, wait_for
from swarm_page import PAGE_TIMEOUT_MS, chromium, close_notices, open_page, pick, running_swarm, tab

LINK_DELAY_MS = 100.0


def command_delay_s(swarm, uid: int) -> float:
    state = swarm.watch.latest().get(uid)
    return float("nan") if state is None else state.command_delay_s


def test_a_lie_and_a_link_delay_from_the_page(tmp_path):
    from playwright.sync_api import expect

    summary = tmp_path / "summary.json"
    with running_swarm(tmp_path, "--restart", "on-failure", "--summary", str(summary)) as swarm:
        assert swarm.info.get("link_faults", {}) == {}  # no proxy for anyone at the start
        wait_for(lambda: len(swarm.watch.latest()) == 4, timeout_s=60.0, what="every UAV's state")
        wait_for(lambda: command_delay_s(swarm, 3) < 0.05, timeout_s=30.0, what="UAV 3's command delay small")
        with chromium(tmp_path / "chromium") as browser:
            page = open_page(browser, swarm.url)
            try:
                close_notices(page)
                expect(page.get_by_text("liars none").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
                tab(page, "Faults")
                # a lie the graph does not tolerate: refused with the supervisor's reason
                pick(page, "liar", "agent/2")
                pick(page, "kind", "frozen")
                version = swarm.watch.version
                page.get_by_role("button", name="Lie", exact=True).click()
                expect(page.get_by_text("Refused:").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
                assert "(lie agent/2 frozen from now)" in page.get_by_text("Refused:").first.inner_text()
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
                tab(page, "Status")
                expect(page.get_by_text("UAV 2: frozen from").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
                tab(page, "Faults")
                page.get_by_role("button", name="Honest", exact=True).click()
                expect(page.get_by_text("Accepted: honest agent/2").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
                wait_for(lambda: swarm.watch.config.adversaries == (), timeout_s=10.0, what="agent 2 honest")
                tab(page, "Status")
                expect(page.get_by_text("liars none").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)

                # a link delay on agent 3, which has no proxy: one is started, agent 3 restarted behind it
                old_pid = swarm.pid_of("agent", 3)
                tab(page, "Faults")
                pick(page, "link of", "agent/3")
                page.get_by_label("link delay (ms)", exact=True).fill(f"{LINK_DELAY_MS:g}")
                page.get_by_role("button", name="Set link").click()
                expect(
                    page.get_by_text("Accepted: link agent/3: delay 100 ms, jitter 0 ms, loss 0: started a link proxy")
                ).to_be_visible(timeout=PAGE_TIMEOUT_MS)
                wait_for(lambda: swarm.pid_of("agent", 3) not in (None, old_pid), timeout_s=10.0, what="a new PID")
                assert not pid_alive(old_pid)
                info = swarm.run_json()
                assert info["link_faults"]["agent/3"]["settings"]["delay_ms"] == LINK_DELAY_MS
                assert any(p["role"] == "proxy" and p["id"] == "agent-3" for p in info["processes"])
                # its command delay: its state down the link and its command back up, 100 ms each
                wait_for(
                    lambda: command_delay_s(swarm, 3) >= 0.18, timeout_s=30.0, what="UAV 3's command delay >= 0.18 s"
                )
                assert all(command_delay_s(swarm, u) < 0.1 for u in (1, 2, 4))
                page.get_by_role("button", name="Show link").click()
                expect(page.get_by_text("Accepted: show link agent/3: agent/3: delay 100 ms").first).to_be_visible(
                    timeout=PAGE_TIMEOUT_MS
                )
            finally:
                page.close()
    s = json.loads(summary.read_text())
    assert s["resilience"]["adversaries"][0].startswith("UAV 2: frozen from"), s["resilience"]
    assert s["violations"] == 0 and not s["flipped"], s.get("verdict")
    assert s["uav"]["3"]["command_delay_s"] >= 0.18 and s["uav"]["1"]["command_delay_s"] < 0.1
    assert [(f["action"], f["process"]) for f in s["process_faults"]] == [("restart", "agent/3")]
    assert s["processes"]["proxy-agent-3"]["up_chunks"] > 100

"""The dashboard's token (issue 36, "a token, like Jupyter's") in headless Chromium against
a real ``corral up`` (realtime paper scenario), watched by this test's own Zenoh client.

- Without the token (no cookie, no ``?token=``, or a wrong one) the page is the token
  page: its text, no viser client (no canvas, no UAV, no panel); a websocket the page opens
  to the dashboard is refused, and so is one from Python (403), with or without a wrong
  token, or with the right cookie from another origin; nothing reaches the supervisor (the
  configuration's version does not move).
- The token pasted into the token page's form opens the dashboard.
- The URL ``corral up`` printed (and wrote to run.json) carries the token of
  ``RUN_DIR/dashboard-token`` (0600, as run.json): the page shows the swarm, a Pause and a
  Resume from it are accepted, and the page opened again without ``?token=`` (the cookie)
  still shows it.

Every wait is on a condition with a timeout. Run alone with
``.venv/bin/python -m pytest tests/browser/test_token_page.py -q``.
"""

from __future__ import annotations

import json
import stat
from urllib.parse import parse_qs, urlsplit

import pytest

from corral.commands.edit import send
from corral.dashboard.page_token import TOKEN_FILE, cookie_name
from corral.messages import Pause

from procs import wait_for
from swarm_page import PAGE_TIMEOUT_MS, chromium, open_page, running_swarm, tab

NEEDS_TOKEN = "This corral dashboard needs its token"


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    with running_swarm(tmp_path_factory.mktemp("dashboard-token")) as s:
        yield s


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium")) as ctx:
        yield ctx


def base_of(url: str) -> str:
    """``http://HOST:PORT/?token=T`` -> ``http://HOST:PORT``."""
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}"


def handshake(url: str, **kwargs) -> str:
    """Open a websocket to ``url`` as viser's client does: "open" (and its first message
    came), or "refused <status>". (websockets' threaded client: Playwright's sync API holds
    an event loop in this thread.)"""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    try:
        with connect(url, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=30, **kwargs) as ws:
            ws.recv(timeout=PAGE_TIMEOUT_MS / 1000)
            return "open"
    except InvalidStatus as exc:
        return f"refused {exc.response.status_code}"


PAGE_WEBSOCKET = """async (url) => await new Promise((done) => {
    const ws = new WebSocket(url, ["viser-v" + VERSION]);
    ws.onopen = () => { ws.close(); done("open"); };
    ws.onerror = () => done("refused");
})"""


def assert_token_page(page) -> None:
    from playwright.sync_api import expect

    expect(page.get_by_text(NEEDS_TOKEN)).to_be_visible(timeout=PAGE_TIMEOUT_MS)
    assert page.locator("canvas").count() == 0  # no viser client: no scene
    assert page.get_by_text("UAV 1", exact=True).count() == 0
    assert page.get_by_role("tab").count() == 0  # no panel


def test_without_the_token_the_page_shows_no_swarm_and_no_edit_gets_through(swarm, browser):
    import viser
    from playwright.sync_api import expect

    base, token = base_of(swarm.url), swarm.info["dashboard_token"]
    browser.clear_cookies()
    version = swarm.watch.version
    page = browser.new_page()
    try:
        response = page.goto(base + "/")
        assert response is not None and response.status == 403
        assert_token_page(page)
        assert "RUN_DIR/dashboard-token" in page.content()
        ws_url = base.replace("http://", "ws://") + "/"
        assert page.evaluate(PAGE_WEBSOCKET.replace("VERSION", json.dumps(viser.__version__)), ws_url) == "refused"
        page.goto(base + "/?token=" + "w" * 32)
        assert_token_page(page)
        expect(page.get_by_text("That is not this dashboard's token.")).to_be_visible()
        assert browser.cookies() == []  # nothing set without the token
        assert handshake(ws_url) == "refused 403"
        assert handshake(ws_url + "?token=" + "w" * 32) == "refused 403"
        port = urlsplit(base).port
        cookie = {"Cookie": f"{cookie_name(port)}={token}"}
        assert handshake(ws_url, additional_headers=cookie, origin="http://127.0.0.1:1") == "refused 403"
        assert swarm.watch.version == version  # nothing reached the supervisor
        # the token pasted into the token page's form: the dashboard
        page.get_by_label("Token").fill(token)
        page.get_by_role("button", name="Open the dashboard").click()
        page.get_by_text("UAV 1", exact=True).first.wait_for(timeout=PAGE_TIMEOUT_MS)
        expect(page.get_by_text("sim time").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        assert page.locator("canvas").count() >= 1
    finally:
        page.close()


def test_the_printed_url_carries_the_run_dirs_token_and_opens_the_dashboard(swarm, browser):
    from playwright.sync_api import expect

    token_file = swarm.run_dir / TOKEN_FILE
    token = token_file.read_text().strip()
    assert f"dashboard: {swarm.url}" in swarm.err_path.read_text()  # as corral up printed it
    assert parse_qs(urlsplit(swarm.url).query) == {"token": [token]}
    assert swarm.info["dashboard_token"] == token and len(token) >= 32
    for path in (token_file, swarm.run_dir / "run.json"):
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert handshake(swarm.url.replace("http://", "ws://")) == "open"  # a script's way: the token in the query
    browser.clear_cookies()
    page = open_page(browser, swarm.url)
    try:
        for uid in swarm.scenario.ids:
            expect(page.get_by_text(f"UAV {uid}", exact=True).first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        tab(page, "Run")
        page.get_by_role("button", name="Pause").click()
        expect(page.get_by_text("Accepted: pause: paused").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        page.get_by_role("button", name="Resume").click()
        expect(page.get_by_text("Accepted: resume: resumed").first).to_be_visible(timeout=PAGE_TIMEOUT_MS)
        t_s = swarm.watch.latest()[1].t_s
        wait_for(lambda: swarm.watch.latest()[1].t_s > t_s + 0.5, what="the flight going on after resume")
        # opened again without ?token=: the cookie the first load set lets it in
        page.goto(base_of(swarm.url) + "/")
        page.get_by_text("UAV 1", exact=True).first.wait_for(timeout=PAGE_TIMEOUT_MS)
        assert page.get_by_text(NEEDS_TOKEN).count() == 0
    finally:
        page.close()
        send(swarm.info["router"], swarm.info["swarm"], Pause(False))  # whatever happened: flying

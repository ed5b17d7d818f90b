"""The dashboard's token (issue 36): the gate's decisions from a request's path, cookie and
origin (pure), the gate on websockets' request objects (no socket), the flags that choose a
token and the files that keep it. The page in a browser, with and without the token:
``tests/browser/test_token_page.py``."""

from __future__ import annotations

import stat

import msgspec
import pytest
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from corral.commands import cli
from corral.dashboard import page_token as pt
from corral.dashboard.exposure import exposure_warning, no_token_warning
from corral.dashboard.page_gate import gate
from corral.exit_codes import EXIT_BAD_INPUT
from corral.up.run_dir import RunFile, read_run, write_private, write_run

from conftest import TOPOLOGIES

SCENARIO = str(TOPOLOGIES / "paper-sim.toml")
TOKEN = "k" * 20 + "-_Z9" + "q" * 8
PORT = 8080
COOKIE = f"{pt.cookie_name(PORT)}={TOKEN}"
SAME = {"origin": "http://127.0.0.1:8080", "host": "127.0.0.1:8080"}


# -- the token itself -------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["a" * 16, "new", "AZaz09-_" * 4, "x" * 256], ids=["16", "new", "mixed", "256"])
def test_a_url_safe_token_of_16_to_256_characters_is_a_token(text):
    """(``new``: one :func:`new_token` makes, drawn in the test: a random parameter would
    differ between pytest-xdist's workers, which then refuse to run.)"""
    assert pt.token_problem(pt.new_token() if text == "new" else text) is None


@pytest.mark.parametrize(
    ("text", "why"),
    [("a" * 15, "at least 16"), ("x" * 257, "at most 256"), ("a" * 16 + "/", "letters, digits"), ("", "letters")],
)
def test_anything_else_is_not_and_says_why(text, why):
    assert why in pt.token_problem(text)


def test_new_tokens_are_random_and_valid():
    tokens = {pt.new_token() for _ in range(20)}
    assert len(tokens) == 20 and all(pt.token_problem(t) is None and len(t) >= 32 for t in tokens)


def test_the_url_carries_the_token():
    assert pt.url_with_token("http://127.0.0.1:8080", TOKEN) == f"http://127.0.0.1:8080/?token={TOKEN}"
    assert pt.url_with_token("http://127.0.0.1:8080", None) == "http://127.0.0.1:8080"
    assert pt.query_token(pt.url_with_token("http://h:1", TOKEN).removeprefix("http://h:1")) == TOKEN


def test_the_cookie_is_named_after_the_port_and_kept_from_scripts_and_other_sites():
    assert pt.cookie_name(8080) != pt.cookie_name(8081)
    header = pt.set_cookie(TOKEN, 8081)
    assert header.startswith(f"corral-dashboard-8081={TOKEN};")
    assert "HttpOnly" in header and "SameSite=Strict" in header and "Path=/" in header
    assert pt.cookie_value(f"a=1; {pt.cookie_name(8081)}={TOKEN}; b=2", pt.cookie_name(8081)) == TOKEN
    assert pt.cookie_value(f"{pt.cookie_name(8080)}={TOKEN}", pt.cookie_name(8081)) is None


# -- the gate's decisions ------------------------------------------------------------------------
def test_a_page_opened_with_the_token_is_served_and_gets_the_cookie():
    d = pt.decide(TOKEN, PORT, f"/?token={TOKEN}", upgrade=False)
    assert d.action == pt.PASS and d.set_cookie == pt.set_cookie(TOKEN, PORT)


def test_with_the_cookie_the_page_and_its_files_are_served():
    for path in ("/", "/index.html", "/assets/index-abc.js"):
        assert pt.decide(TOKEN, PORT, path, upgrade=False, cookie_header=COOKIE) == pt.Decision(pt.PASS)


@pytest.mark.parametrize(
    ("path", "cookie"),
    [
        ("/", ""),
        ("/assets/index-abc.js", ""),
        ("/?token=" + "w" * 32, ""),
        ("/?token=", ""),
        ("/", f"{pt.cookie_name(PORT + 1)}={TOKEN}"),  # another port's dashboard's cookie
        ("/", f"{pt.cookie_name(PORT)}={TOKEN[:-1]}"),
        ("/?token=" + TOKEN[:-1] + "%C3%A9", ""),  # not ASCII: no exception
    ],
)
def test_without_the_token_a_page_request_gets_the_token_page(path, cookie):
    d = pt.decide(TOKEN, PORT, path, upgrade=False, cookie_header=cookie)
    assert d.action == pt.PAGE and d.set_cookie is None
    assert ("not this dashboard's token" in d.why) == ("token=" in path)


def test_an_upgrade_passes_with_the_token_in_its_query_or_the_cookie_from_the_same_origin():
    assert pt.decide(TOKEN, PORT, f"/?token={TOKEN}", upgrade=True).action == pt.PASS
    assert pt.decide(TOKEN, PORT, "/", upgrade=True, cookie_header=COOKIE, **SAME).action == pt.PASS


@pytest.mark.parametrize(
    ("path", "cookie", "where", "why"),
    [
        ("/", "", SAME, "no dashboard token"),
        ("/?token=" + "w" * 32, "", SAME, "not this dashboard's token"),
        ("/", COOKIE, {"origin": "http://127.0.0.1:9999", "host": "127.0.0.1:8080"}, "another origin"),
        ("/", COOKIE, {"origin": "http://evil.example", "host": "127.0.0.1:8080"}, "another origin"),
        ("/", COOKIE, {}, "another origin"),  # a cookie with no Origin: not a page of ours
    ],
)
def test_any_other_upgrade_is_refused(path, cookie, where, why):
    d = pt.decide(TOKEN, PORT, path, upgrade=True, cookie_header=cookie, **where)
    assert d.action == pt.REFUSE and why in d.why


def test_the_token_page_has_no_viser_client_and_says_where_the_token_is():
    page = pt.token_page("That is not this dashboard's token.")
    assert "<script" not in page and "viser" not in page.lower()
    assert "needs its token" in page and "RUN_DIR/dashboard-token" in page and "?token=" in page
    assert '<form method="get" action="/">' in page and 'name="token"' in page
    assert "not this dashboard's token" in page and "not this" not in pt.token_page()


# -- the gate on websockets' request objects (viser's hook behind it) ----------------------------
class FakeConnection:
    """What the gate uses of a websockets ServerConnection: the bound port and ``respond``."""

    local_address = ("127.0.0.1", PORT)

    def respond(self, status, text: str) -> Response:
        body = text.encode()
        return Response(status.value, status.phrase, Headers([("Content-Length", str(len(body)))]), body)


def viser_hook(connection, request: Request):
    """As viser's: None for an upgrade (the handshake goes on), the file otherwise."""
    if request.headers.get("Upgrade") == "websocket":
        return None
    return Response(200, "OK", Headers([("Content-Type", "text/html")]), b"<html>viser client</html>")


def request(path: str, **headers: str) -> Request:
    return Request(path, Headers([(k.replace("_", "-"), v) for k, v in headers.items()]))


def test_the_gate_hands_viser_what_it_passes_with_the_cookie_added():
    hook = gate(TOKEN, viser_hook)
    first = hook(FakeConnection(), request(f"/?token={TOKEN}", Host="127.0.0.1:8080"))
    assert first.status_code == 200 and first.body == b"<html>viser client</html>"
    assert first.headers["Set-Cookie"] == pt.set_cookie(TOKEN, PORT)
    again = hook(FakeConnection(), request("/", Host="127.0.0.1:8080", Cookie=COOKIE))
    assert again.status_code == 200 and "Set-Cookie" not in again.headers
    upgrade = request("/", Host="127.0.0.1:8080", Cookie=COOKIE, Origin="http://127.0.0.1:8080", Upgrade="websocket")
    assert hook(FakeConnection(), upgrade) is None  # on to the handshake


def test_the_gate_answers_the_rest_itself():
    hook = gate(TOKEN, viser_hook)
    page = hook(FakeConnection(), request("/", Host="127.0.0.1:8080"))
    assert page.status_code == 403 and b"needs its token" in page.body and b"viser client" not in page.body
    refused = hook(FakeConnection(), request("/", Host="127.0.0.1:8080", Upgrade="websocket"))
    assert refused.status_code == 403 and b"no dashboard token" in refused.body


# -- the flags ------------------------------------------------------------------------------------
def _token_of(argv: list[str], monkeypatch, capsys, env=None):
    """What ``corral up`` would hand the supervisor as the dashboard's token."""
    import corral.up.process

    seen = {}
    monkeypatch.setattr(corral.up.process, "main", lambda up, scenario: seen.update(msgspec.structs.asdict(up)) or 0)
    monkeypatch.delenv(pt.TOKEN_ENV, raising=False)
    if env is not None:
        monkeypatch.setenv(pt.TOKEN_ENV, env)
    try:
        code = cli.main(["up", SCENARIO, *argv])
    except SystemExit as exc:
        code = exc.code
    return code, seen.get("dashboard_token"), capsys.readouterr().err


def test_corral_up_makes_a_new_token_unless_given_one(monkeypatch, capsys):
    code, first, err = _token_of([], monkeypatch, capsys)
    _, second, _ = _token_of([], monkeypatch, capsys)
    assert code == 0 and err == "" and pt.token_problem(first) is None and first != second
    assert _token_of(["--dashboard-token", TOKEN], monkeypatch, capsys)[:2] == (0, TOKEN)
    assert _token_of([], monkeypatch, capsys, env=TOKEN)[:2] == (0, TOKEN)
    assert _token_of(["--dashboard-token", "y" * 16], monkeypatch, capsys, env=TOKEN)[:2] == (0, "y" * 16)
    assert _token_of(["--headless"], monkeypatch, capsys)[:2] == (0, None)


def test_no_dashboard_token_is_for_loopback_only_and_warns(monkeypatch, capsys):
    code, token, err = _token_of(["--no-dashboard-token"], monkeypatch, capsys, env=TOKEN)
    assert (code, token) == (0, None)
    assert err == no_token_warning("--no-dashboard-token", prog="corral up") + "\n"
    assert "anyone on this machine" in err and "edit the swarm" in err
    code, _, err = _token_of(["--no-dashboard-token", "--dashboard-host", "0.0.0.0"], monkeypatch, capsys)
    assert code == EXIT_BAD_INPUT
    assert err.splitlines()[-1].startswith("corral up: error: argument --no-dashboard-token: only on loopback")


@pytest.mark.parametrize(
    ("argv", "env", "named"),
    [
        (["--dashboard-token", "short"], None, "argument --dashboard-token: must be at least 16"),
        (["--dashboard-token", "a" * 16 + "&x=1"], None, "argument --dashboard-token: must be letters"),
        ([], "short", f"argument {pt.TOKEN_ENV}: must be at least 16"),
        (["--dashboard-token", TOKEN, "--no-dashboard-token"], None, "not allowed with"),
    ],
)
def test_a_bad_token_is_a_bad_input_naming_where_it_came_from(argv, env, named, monkeypatch, capsys):
    code, _, err = _token_of(argv, monkeypatch, capsys, env=env)
    assert code == EXIT_BAD_INPUT and named in err and len(err.strip().splitlines()) <= 2, err


def test_corral_dashboard_takes_the_same_choice(monkeypatch, capsys):
    import corral.dashboard.process

    seen = {}
    monkeypatch.setattr(corral.dashboard.process, "main", lambda *a, **kw: seen.update(kw) or 0)
    monkeypatch.setenv(pt.TOKEN_ENV, TOKEN)
    base = ["dashboard", SCENARIO, "--swarm", "x"]
    assert cli.main(base) == 0 and seen["token"] == TOKEN
    assert cli.main([*base, "--token", "z" * 16]) == 0 and seen["token"] == "z" * 16
    assert cli.main([*base, "--no-token"]) == 0 and seen["token"] is None
    assert "corral dashboard: warning: --no-token: anyone on this machine" in capsys.readouterr().err
    monkeypatch.delenv(pt.TOKEN_ENV)
    assert cli.main(base) == 0 and pt.token_problem(seen["token"]) is None


def test_off_loopback_the_warning_says_the_token_crosses_the_network_in_clear():
    warning = exposure_warning("0.0.0.0")
    assert "has its token" in warning and "in clear" in warning
    assert "has its token" not in exposure_warning("0.0.0.0", token=False)


# -- the files that keep it -----------------------------------------------------------------------
def test_run_json_and_the_token_file_are_their_owners_only(tmp_path):
    write_private(tmp_path / pt.TOKEN_FILE, TOKEN + "\n")
    write_run(tmp_path, RunFile(swarm="s", router="tcp/127.0.0.1:7447", dashboard_token=TOKEN))
    for name in (pt.TOKEN_FILE, "run.json"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o600, name
    assert read_run(tmp_path).dashboard_token == (tmp_path / pt.TOKEN_FILE).read_text().strip()
    (tmp_path / "run.json").chmod(0o644)  # an older run's: rewritten 0600
    write_run(tmp_path, RunFile(swarm="s", router="tcp/127.0.0.1:7447"))
    assert stat.S_IMODE((tmp_path / "run.json").stat().st_mode) == 0o600


@pytest.mark.process
def test_the_dashboards_environment_holds_the_token_and_a_restart_keeps_it(tmp_path):
    """corral up hands the dashboard its token in its environment, not on its command line,
    and a restart (the same argv in the dead one's place) has it too."""
    import sys

    from corral.up.children import Children

    children = Children(tmp_path)
    show = [sys.executable, "-c", f"import os; print(os.environ.get({pt.TOKEN_ENV!r}))"]
    first = children.start("dashboard", 0, show, env={pt.TOKEN_ENV: TOKEN})
    assert first.proc.wait(30) == 0 and TOKEN not in " ".join(first.argv)
    again = children.replace(first, show, "dashboard-0.restart-1.log")
    assert again.proc.wait(30) == 0
    for child in (first, again):
        assert child.stdout.read().decode().strip() == TOKEN
    other = children.start("plant", 0, show)
    other.proc.wait(30)
    assert TOKEN not in (tmp_path / "plant-0.log").read_text()  # only the dashboard is given it

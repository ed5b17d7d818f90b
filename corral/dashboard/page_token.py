"""The dashboard's token, as Jupyter's: who may open the page and edit the swarm.

Each run makes a random token (:func:`new_token`); the dashboard prints its URL with it
(``http://127.0.0.1:8080/?token=...``). :func:`decide` is the gate on every request the
dashboard's server gets, from the request's path, its ``Cookie`` header and (for a
websocket upgrade) its ``Origin`` and ``Host``:

- a page request with ``?token=`` the dashboard's token gets the page and a cookie
  (:func:`set_cookie`: HttpOnly, SameSite=Strict, named after the port, since a browser
  keeps cookies per host, not per port); with that cookie, the page and its files;
- a websocket upgrade (everything the page shows and every edit go over it) needs that
  cookie and an ``Origin`` of the same host and port (so that no other page, another port
  of this host's included, opens it on the cookie), or a ``token=`` query (for scripts and
  viser's ``?websocket=URL``);
- anything else: a page request gets :func:`token_page` (what the dashboard needs, where to
  find it, a form to paste it; no viser client, so no swarm data), an upgrade is refused.

Tokens are compared with :func:`hmac.compare_digest`. Pure: no sockets; the server side is
:mod:`corral.dashboard.page_gate`.
"""

from __future__ import annotations

import re
from typing import NamedTuple, Optional
from urllib.parse import parse_qs, quote, urlsplit

TOKEN_ENV = "CORRAL_DASHBOARD_TOKEN"  # the token a dashboard is given (not its command line: ps shows that)
TOKEN_FILE = "dashboard-token"  # in corral up's run dir, mode 0600
TOKEN_QUERY = "token"
MIN_TOKEN_CHARS = 16
MAX_TOKEN_CHARS = 256
TOKEN_BYTES = 24  # of randomness: 32 URL-safe characters
_TOKEN_RE = re.compile(r"[A-Za-z0-9_-]+")

PASS, PAGE, REFUSE = "pass", "page", "refuse"  # Decision.action: to viser / the token page / 403


class Decision(NamedTuple):
    """What the gate does with one request: ``action`` (:data:`PASS` it to viser,
    answer with the :data:`PAGE` asking for the token, :data:`REFUSE` it), the
    ``Set-Cookie`` header to add (a page opened with the token) and why (a line for the
    token page or the refusal)."""

    action: str
    set_cookie: Optional[str] = None
    why: str = ""


def token_problem(text: str) -> Optional[str]:
    """Why ``text`` is not a dashboard token, or None: URL-safe characters (letters,
    digits, ``-``, ``_``), :data:`MIN_TOKEN_CHARS` to :data:`MAX_TOKEN_CHARS` of them."""
    if not _TOKEN_RE.fullmatch(text):
        return "must be letters, digits, '-' and '_' only (it goes into a URL)"
    if len(text) < MIN_TOKEN_CHARS:
        return f"must be at least {MIN_TOKEN_CHARS} characters, got {len(text)}"
    if len(text) > MAX_TOKEN_CHARS:
        return f"must be at most {MAX_TOKEN_CHARS} characters, got {len(text)}"
    return None


def new_token() -> str:
    """A fresh random token (:data:`TOKEN_BYTES` from :mod:`secrets`, URL-safe)."""
    import secrets  # (here: it loads OpenSSL)

    return secrets.token_urlsafe(TOKEN_BYTES)


def url_with_token(base_url: str, token: Optional[str]) -> str:
    """``http://HOST:PORT`` -> ``http://HOST:PORT/?token=T`` (unchanged without a token)."""
    return base_url if token is None else f"{base_url.rstrip('/')}/?{TOKEN_QUERY}={quote(token)}"


def cookie_name(port: int) -> str:
    """The cookie that holds the token of the dashboard on ``port``."""
    return f"corral-dashboard-{port}"


def set_cookie(token: str, port: int) -> str:
    """The ``Set-Cookie`` header value of a page opened with the token."""
    return f"{cookie_name(port)}={token}; Path=/; HttpOnly; SameSite=Strict"


def _same(given: Optional[str], token: str) -> bool:
    import hmac  # (here: it loads OpenSSL, which the agents that import the flags do not need)

    return given is not None and hmac.compare_digest(given.encode("utf-8", "replace"), token.encode())


def cookie_value(cookie_header: str, name: str) -> Optional[str]:
    """The value of cookie ``name`` in a ``Cookie`` header (``a=1; b=2``), or None."""
    for part in cookie_header.split(";"):
        key, eq, value = part.strip().partition("=")
        if eq and key == name:
            return value.strip().strip('"')
    return None


def query_token(path: str) -> Optional[str]:
    """The ``token=`` of a request path's query, or None."""
    values = parse_qs(urlsplit(path).query, keep_blank_values=True).get(TOKEN_QUERY)
    return values[0] if values else None


def same_origin(origin: Optional[str], host: Optional[str]) -> bool:
    """Whether a request's ``Origin`` header names the host and port it was sent to (its ``Host``)."""
    if not origin or not host:
        return False
    return urlsplit(origin).netloc.lower() == host.strip().lower()


def decide(
    token: str,
    port: int,
    path: str,
    *,
    upgrade: bool,
    cookie_header: str = "",
    origin: Optional[str] = None,
    host: Optional[str] = None,
) -> Decision:
    """The gate's decision on one request to the dashboard on ``port`` (module docstring)."""
    given = query_token(path)
    by_query = _same(given, token)
    by_cookie = _same(cookie_value(cookie_header, cookie_name(port)), token)
    if upgrade:
        if by_query:
            return Decision(PASS)
        if by_cookie and same_origin(origin, host):
            return Decision(PASS)
        if by_cookie:
            return Decision(REFUSE, why="the dashboard's cookie, from a page of another origin")
        return Decision(REFUSE, why="no dashboard token" if given is None else "not this dashboard's token")
    if by_query:
        return Decision(PASS, set_cookie=set_cookie(token, port))
    if by_cookie:
        return Decision(PASS)
    return Decision(PAGE, why="" if given is None else "That is not this dashboard's token.")


def token_page(why: str = "") -> str:
    """The page served instead of the dashboard without its token: no viser client, no
    swarm data; where the token is, and a form that opens the page with it."""
    wrong = f'<p class="why">{why}</p>' if why else ""
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>corral dashboard: token needed</title>
<style>body{{font-family:sans-serif;max-width:44em;margin:3em auto;line-height:1.5}}
code{{background:#eee;padding:0 .2em}} .why{{color:#b00}} input{{width:24em}}</style></head>
<body><h1>This corral dashboard needs its token</h1>{wrong}
<p>Open the URL that <code>corral up</code> (or <code>corral dashboard</code>) printed:
<code>dashboard: http://HOST:PORT/?token=...</code>. The token of a <code>corral up</code> run
is also in <code>RUN_DIR/dashboard-token</code> and in <code>RUN_DIR/run.json</code>
(<code>dashboard_token</code>), readable by the run's owner only.</p>
<form method="get" action="/"><label>Token <input name="token" type="password"
autocomplete="off" autofocus></label> <button type="submit">Open the dashboard</button></form>
</body></html>
"""

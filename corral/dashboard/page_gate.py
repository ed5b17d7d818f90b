"""The dashboard's server behind its token: :func:`gated` puts the gate of
:mod:`corral.dashboard.page_token` before viser's own handling of every request.

viser (1.1) has no hook on its server's requests: its websocket server calls
``websockets.asyncio.server.serve(handler, host, port, process_request=<its file
server>, ...)`` from its own thread while ``viser.ViserServer()`` is constructed (once a
port it tries, the next if one is busy), and that request hook sees every request, page,
files and websocket upgrades alike. :func:`gated` replaces that ``serve``, only while the
``with`` block constructs the server, by one that hands viser's hook composed after the
gate. A request the gate passes goes to viser (the page opened with the token gets the
cookie too); the others get the token page or a 403.
"""

from __future__ import annotations

import http
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Optional

import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from corral.dashboard.page_token import PAGE, PASS, decide, token_page

Hook = Callable[[Any, Request], Optional[Response]]


def gate(token: str, inner: Optional[Hook]) -> Hook:
    """A websockets ``process_request`` hook: :func:`corral.dashboard.page_token.decide`,
    then ``inner`` (viser's) for what it passes."""

    def process_request(connection: websockets.asyncio.server.ServerConnection, request: Request) -> Optional[Response]:
        headers = request.headers
        decision = decide(
            token,
            int(connection.local_address[1]),
            request.path,
            upgrade=headers.get("Upgrade", "").lower() == "websocket",
            cookie_header="; ".join(headers.get_all("Cookie")),
            origin=headers.get("Origin"),
            host=headers.get("Host"),
        )
        if decision.action == PASS:
            response = inner(connection, request) if inner is not None else None
            if response is not None and decision.set_cookie is not None:
                response.headers["Set-Cookie"] = decision.set_cookie
                response.headers["Cache-Control"] = "no-store"
            return response
        if decision.action == PAGE:
            body = token_page(decision.why).encode()
            page_headers = Headers(
                [
                    ("Content-Type", "text/html; charset=utf-8"),
                    ("Content-Length", str(len(body))),
                    ("Cache-Control", "no-store"),
                ]
            )
            return Response(http.HTTPStatus.FORBIDDEN, "Forbidden", page_headers, body)
        return connection.respond(http.HTTPStatus.FORBIDDEN, f"corral dashboard: {decision.why}\n")

    return process_request


@contextmanager
def gated(token: Optional[str]) -> Iterator[None]:
    """While the block runs, every websockets server started gets :func:`gate` before its
    own request hook (None: no gate, the page is open to whoever reaches it)."""
    if token is None:
        yield
        return
    module = websockets.asyncio.server
    serve = module.serve

    def gated_serve(*args: Any, process_request: Optional[Hook] = None, **kwargs: Any) -> Any:
        return serve(*args, process_request=gate(token, process_request), **kwargs)

    module.serve = gated_serve  # type: ignore[assignment,misc]
    try:
        yield
    finally:
        module.serve = serve  # type: ignore[misc]

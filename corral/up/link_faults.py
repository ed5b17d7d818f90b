"""The supervisor's side of live link faults: the ``fault/link`` queryable (docs/design.md#link-faults).

``corral link`` and the dashboard's Faults tab send one :class:`corral.faults.link.LinkFault`
(JSON: a target and a :class:`corral.faults.link.LinkRequest`); the supervisor answers
with a :class:`corral.faults.link.LinkReply`, on a thread of its own (a restart waits for
a process, as process faults do):

- a target that has a proxy (``--link-*`` at the start, or one started before by this
  path): the request goes to that proxy on ``link/<target>`` and its reply comes back
  (accepted: its reason the settings in force and the counts, :func:`corral.faults.link.describe`);
- an agent without one, and a request that changes something: the supervisor checks the
  settings it would make (the proxy's own rules, :func:`corral.faults.link.apply_request`),
  starts a ``corral proxy`` with them (:meth:`corral.up.proxies.Proxies.start_live`), restarts
  the agent behind it as a client of the proxy with the lease of a slow link
  (:meth:`corral.up.faults.ProcessFaults.restart_with`: an injected restart, in the
  summary's ``process_faults`` and ``restarts``), then asks the proxy (a stall from now is
  set then) and says all of it in the reply's reason. So a link nobody faults costs
  nothing: no proxy, no hop;
- refused, with the reason: a malformed request or target, an unknown process, the plant,
  recorder or dashboard without a proxy of the start (the plant is never restarted), a
  secure run (as ``corral up --secure --link-*``), settings out of range, a run that is ending.
"""

from __future__ import annotations

import queue
import sys
import threading
from collections.abc import Callable
from typing import Any, Optional

import msgspec
import zenoh

from corral import keys
from corral.codec import Rejected, encode_json, json_decoder
from corral.faults.link import (
    LinkFault,
    LinkReply,
    LinkRequest,
    LinkSettings,
    apply_request,
    describe,
    is_change,
    parse_target,
    why_no_live_proxy,
)
from corral.net.receive import Counts, get
from corral.up.proxies import Proxies

PROXY_TIMEOUT_S = 5.0  # one question to a proxy
PROXY_ANSWERS_S = 10.0  # a proxy just started: how long its queryable may take to be reachable
ASK_AGAIN_S = 0.2


def refused(reason: str, target: str = "") -> LinkReply:
    return LinkReply(False, reason, target, LinkSettings(), None, {})


class LinkFaults:
    """``fault/link`` of one run: its ``proxies``, ``restart_with`` (the process faults'),
    ``start`` (the supervisor's ``_start``), the names of its running processes, whether it
    is secure, its stop event and counts."""

    def __init__(
        self,
        proxies: Proxies,
        *,
        restart_with: Callable[..., Any],
        start: Callable[..., Any],
        running: Callable[[], set[str]],
        swarm: str,
        secure: bool,
        stop: threading.Event,
        counts: Counts,
    ) -> None:
        self.proxies, self.restart_with, self.start, self.running = proxies, restart_with, start, running
        self.swarm, self.secure, self.stop, self.counts = swarm, secure, stop, counts
        self.queries: queue.Queue[zenoh.Query] = queue.Queue()
        self.decode = json_decoder(LinkFault)
        self.decode_reply = json_decoder(LinkReply)
        self.lock = threading.Lock()  # one request at a time
        self.session: Optional[zenoh.Session] = None

    def declare(self, session: zenoh.Session) -> None:
        self.session = session
        threading.Thread(target=self._worker, name="link-faults", daemon=True).start()
        self.queryable = session.declare_queryable(keys.link_fault(self.swarm), self.queries.put)

    def _worker(self) -> None:
        key = keys.link_fault(self.swarm)
        while True:
            query = self.queries.get()
            try:
                reply = self.handle(query.payload.to_bytes() if query.payload is not None else b"")
                query.reply(key, encode_json(reply))
            except Exception as exc:  # a broken link must not end the worker
                print(f"corral up: could not answer a link fault request: {exc}", file=sys.stderr, flush=True)
            finally:
                query.drop()

    def handle(self, data: bytes) -> LinkReply:
        """Decode one request and carry it out (the module docstring); the reply."""
        fault = self.decode(data)
        if isinstance(fault, Rejected):
            self.counts.rejected(fault, keys.link_fault(self.swarm))
            return refused(f"malformed link fault request: {fault.reason}")
        try:
            target = parse_target(fault.target)
        except ValueError as exc:
            return refused(str(exc), fault.target)
        with self.lock:
            if self.stop.is_set():
                return refused("the run is ending", target)
            if target in self.proxies.endpoints:
                reply = self.ask_proxy(target, fault.request, PROXY_TIMEOUT_S)
                if reply is None:
                    return refused(f"the link proxy of {target} did not answer", target)
                return msgspec.structs.replace(reply, reason=describe(reply)) if reply.accepted else reply
            if not is_change(fault.request):  # only asked: a link without a proxy is clean
                return LinkReply(
                    True, f"{target} has no link proxy: its link is clean", target, LinkSettings(), None, {}
                )
            why = why_no_live_proxy(target, secure=self.secure, running=self.running())
            if why is not None:
                return refused(why, target)
            try:
                settings = apply_request(LinkSettings(), fault.request)
            except ValueError as exc:
                return refused(str(exc), target)
            return self._start_proxy(target, settings, fault.request.stall_s)

    def _start_proxy(self, target: str, settings: LinkSettings, stall_s: Optional[float]) -> LinkReply:
        """A proxy for ``target`` with ``settings``, the target restarted behind it, then a
        stall from now if asked; the reply says all of it."""
        try:
            self.proxies.start_live(self.start, target, settings)
        except RuntimeError as exc:
            return refused(str(exc), target)
        role, _, ident = target.partition("/")
        restarted = self.restart_with(
            role, ident, lambda argv: self.proxies.net_args(target, argv), "behind a link proxy"
        )
        said = f"started a link proxy for {target} and {restarted.reason}" if restarted.accepted else restarted.reason
        if not restarted.accepted:
            return refused(f"started a link proxy for {target}, but {said}", target)
        reply = self._ask_until_answered(target, LinkRequest(stall_s=stall_s))
        if reply is None:  # (it runs; its queryable did not answer in time)
            return LinkReply(True, f"{said}; its proxy has not answered yet", target, settings, None, {})
        return LinkReply(
            reply.accepted, f"{said}; {describe(reply)}", target, reply.settings, reply.run_clock_s, reply.counts
        )

    def _ask_until_answered(self, target: str, request: LinkRequest) -> Optional[LinkReply]:
        """A proxy that has just started: its queryable may not be known to the router yet."""
        for _ in range(round(PROXY_ANSWERS_S / ASK_AGAIN_S)):
            reply = self.ask_proxy(target, request, ASK_AGAIN_S * 5)
            if reply is not None or self.stop.wait(ASK_AGAIN_S):
                return reply
        return None

    def ask_proxy(self, target: str, request: LinkRequest, timeout_s: float) -> Optional[LinkReply]:
        assert self.session is not None
        payload = encode_json(request)
        for reply in get(
            self.session, keys.link(self.swarm, target), self.decode_reply, timeout_s=timeout_s, payload=payload
        ):
            return reply
        return None

"""The supervisor's side of process faults: signals by PID, restarts with backoff, the record.

``corral up`` owns its children, so it is the one that injects faults into them and the one
that knows a death was injected. :class:`ProcessFaults` answers the ``fault/process``
queryable (:class:`corral.messages.ProcessFault` in, :class:`corral.messages.ProcessFaultReply`
out, JSON; on a thread of its own, as edits are), sends the signal to the child by its
``Popen`` (never by name), and restarts children by the rule of
:mod:`corral.faults.processes` (``--restart on-failure|never``): the same command line
again, after a backoff, at most ``MAX_RESTARTS`` times per process.

What counts as a failure (``failures``, exit 1): a death nobody asked for, restarted or not
(something crashed); a death after the last allowed restart; the plant's death (it ends
the run). Not a failure: a death injected by ``kill`` or ``restart``; its restart is listed
in ``restarts`` all the same. A request that targets the router is answered first and
carried out ``REPLY_PASSES_S`` later (the reply goes through the router).

A restarted child writes its log to ``DIR/<role>-<id>.restart-<n>.log``; a restarted
recorder records to ``F.<n>.mcap`` (a new recorder would otherwise overwrite the file);
a restarted router listens on the same endpoint (every session reconnects to it,
:mod:`corral.net.session`); an agent rejoins by itself (:mod:`corral.agents.rejoin`).
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Optional

import zenoh

from corral import keys
from corral.codec import Rejected, encode_json, json_decoder
from corral.faults.processes import (
    MAX_RESTARTS,
    RESTARTED,
    Target,
    backoff_s,
    check_request,
    how_it_ended,
    parse_target,
    restarts,
)
from corral.messages import ProcessFault, ProcessFaultReply
from corral.net.receive import Counts
from corral.summary import InjectedFault, Restart
from corral.up.children import GRACE_S, Child, Children, router_ready, watch_dashboard

# A request on the router is carried out this long after its reply left: the reply goes
# through that router, and Zenoh does not tell the replier when it has arrived (killed at
# once, the router took the reply with it: corral fault heard nothing)
REPLY_PASSES_S = 0.2
_SIGNALS = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "cont": signal.SIGCONT}


def target_of(child: Child) -> Target:
    return Target(child.role, str(child.ident))


class ProcessFaults:
    """Faults and restarts of the run's ``children`` under restart ``policy``. From the
    supervisor it takes only what it needs: the swarm's id, the run's stop event, the
    counts of rejected requests, the router's endpoint and whether the run started it (not
    with ``--router``), the recording's path, and where a restarted dashboard's URL goes."""

    def __init__(
        self,
        children: Children,
        policy: str,
        *,
        swarm: str,
        stop: threading.Event,
        counts: Counts,
        router: Callable[[], str],
        own_router: bool,
        record: Optional[Path],
        on_dashboard_url: Callable[[str], None],
    ) -> None:
        self.children, self.policy = children, policy
        self.swarm, self.stop, self.counts, self.record = swarm, stop, counts, record
        self.router, self.own_router, self.on_dashboard_url = router, own_router, on_dashboard_url
        self.t0 = time.monotonic()
        self.lock = threading.RLock()  # one action on the children at a time
        self.expected: dict[int, str] = {}  # pid -> the action whose death of it is expected (kill, restart)
        self.injected_deaths: set[int] = set()  # pids that died of an injected kill (not failures)
        self.stopped: set[int] = set()  # pids we stopped and have not continued
        self.count: dict[Target, int] = {}  # automatic restarts so far, per process
        self.due: list[tuple[float, Child, str, float]] = []  # (when, the dead child, why, backoff)
        self.restarts: list[Restart] = []
        self.injected: list[InjectedFault] = []
        self.queries: queue.Queue[zenoh.Query] = queue.Queue()
        self.decode = json_decoder(ProcessFault)
        self.closing = False

    def _now_s(self) -> float:
        return round(time.monotonic() - self.t0, 3)

    # -- the queryable -----------------------------------------------------------------------
    def declare(self, session: zenoh.Session) -> None:
        """Answer ``fault/process`` on ``session`` (a worker thread: a restart waits for a process)."""
        threading.Thread(target=self._worker, name="process-faults", daemon=True).start()
        self.queryable = session.declare_queryable(keys.process_fault(self.swarm), self.queries.put)

    def _worker(self) -> None:
        key = keys.process_fault(self.swarm)
        while True:
            query = self.queries.get()
            then: Optional[Callable[[], None]] = None
            try:
                reply, then = self.handle(query.payload.to_bytes() if query.payload is not None else b"")
                query.reply(key, encode_json(reply))
            except Exception as exc:  # a broken link must not end the worker
                print(f"corral up: could not answer a fault request: {exc}", file=sys.stderr, flush=True)
            finally:
                query.drop()
            if then is not None:
                self.stop.wait(REPLY_PASSES_S)
                with self.lock:
                    if not self.closing:
                        then()

    # -- requests ----------------------------------------------------------------------------
    def handle(self, data: bytes) -> tuple[ProcessFaultReply, Optional[Callable[[], None]]]:
        """Decode one request and carry it out; the reply and, for the router, what is done
        once the reply has gone (None: done already)."""
        request = self.decode(data)
        if isinstance(request, Rejected):
            self.counts.rejected(request, keys.process_fault(self.swarm))
            return ProcessFaultReply(False, f"malformed fault request: {request.reason}"), None
        reason = check_request(request)
        if reason is not None:
            return ProcessFaultReply(False, reason), None
        target = parse_target(request.target)
        with self.lock:
            if self.closing or self.stop.is_set():
                return ProcessFaultReply(False, "the run is ending"), None
            if target.role == "router" and not self.own_router:
                return ProcessFaultReply(
                    False, f"this run's router {self.router()} is not corral up's (--router)"
                ), None
            child = self.children.find(target.role, target.ident)
            if child is None:
                names = ", ".join(str(target_of(c)) for c in self.children)
                return ProcessFaultReply(False, f"no process {target} in this run (it has {names})"), None
            if child.proc.poll() is not None and request.action != "restart":
                return ProcessFaultReply(False, f"{target} (pid {child.proc.pid}) is not running"), None
            return self._act(request, target, child)

    def _act(
        self, request: ProcessFault, target: Target, child: Child
    ) -> tuple[ProcessFaultReply, Optional[Callable[[], None]]]:
        pid, action = child.proc.pid, request.action
        later = target.role == "router"  # the reply goes through the router: send it first
        self.injected.append(InjectedFault(action, str(target), self._now_s(), pid, request.for_s))
        if action == "restart":
            if later:
                return ProcessFaultReply(True, f"restarting {target} (pid {pid})", pid), (
                    lambda: self._restart_now(child, "requested")
                )
            new = self._restart_now(child, "requested")
            if new is None:
                return ProcessFaultReply(
                    False, f"{target} (pid {pid}) was stopped but could not be started again"
                ), None
            return ProcessFaultReply(True, f"restarted {target}: pid {pid} -> {new.proc.pid}", new.proc.pid), None

        def send() -> None:
            if action == "kill":
                self.expected[pid] = "kill"
            child.proc.send_signal(_SIGNALS[action])
            if action == "stop":
                self.stopped.add(pid)
                if request.for_s is not None:
                    timer = threading.Timer(request.for_s, self._timed_cont, args=(child,))
                    timer.daemon = True
                    timer.start()
            else:
                self.stopped.discard(pid)

        was_stopped = pid in self.stopped
        what = {"kill": "killed", "stop": "stopped", "cont": "continued"}[action]
        reason = f"{what} {target} (pid {pid})"
        if action == "kill":
            reason += "; " + self._after_death(target)
        elif action == "stop" and request.for_s is not None:
            reason += f"; SIGCONT in {request.for_s:g} s"
        elif action == "cont" and not was_stopped:
            reason += " (it had not been stopped by a fault)"
        if later:
            return ProcessFaultReply(True, reason, pid), send
        send()
        return ProcessFaultReply(True, reason, pid), None

    def _after_death(self, target: Target) -> str:
        if target.role == "plant":
            return "the plant's death ends the run"
        n = self.count.get(target, 0)
        if restarts(self.policy, target.role, n):
            return (
                f"it is started again in {backoff_s(n):g} s (--restart on-failure, restart {n + 1} of {MAX_RESTARTS})"
            )
        if self.policy == "never":
            return "it is not started again (--restart never)"
        return f"it is not started again: restarted {n} times already (the limit)"

    def _timed_cont(self, child: Child) -> None:
        with self.lock:
            pid = child.proc.pid
            if pid in self.stopped and child.proc.poll() is None:
                child.proc.send_signal(signal.SIGCONT)
                self.stopped.discard(pid)

    # -- deaths and restarts -------------------------------------------------------------------
    def exited(self, child: Child, code: int) -> None:
        """``child`` (not the plant) ended before the run's end with ``code``: a failure unless
        injected; started again after a backoff if the policy says so."""
        target = target_of(child)
        with self.lock:
            pid = child.proc.pid
            self.stopped.discard(pid)
            expected = self.expected.pop(pid, None)
            if expected == "restart":  # the worker is starting it again
                return
            why = how_it_ended(code) + (f" (injected: {expected})" if expected else "")
            if expected:
                self.injected_deaths.add(pid)
            else:
                self.children.failed(child, code)
            if self.closing or self.stop.is_set():
                return
            n = self.count.get(target, 0)
            if restarts(self.policy, child.role, n):
                delay = backoff_s(n)
                self.count[target] = n + 1
                self.due.append((time.monotonic() + delay, child, why, delay))
                print(
                    f"corral up: {target} (pid {pid}) {why}: starting it again in {delay:g} s "
                    f"(restart {n + 1} of {MAX_RESTARTS})",
                    file=sys.stderr,
                    flush=True,
                )
            elif self.policy == "on-failure" and child.role in RESTARTED:
                self.children.failure(
                    f"{target.role} {target.ident} (pid {pid}) {why} after {n} restarts: not started again (the limit)"
                )

    def was_injected(self, child: Child) -> bool:
        """Whether ``child`` died of a kill or restart that was asked for (not a failure)."""
        # (a kill whose death the supervisor's loop had not yet seen when the run stopped counts too)
        return child.proc.pid in self.injected_deaths or self.expected.get(child.proc.pid) in ("kill", "restart")

    def restart_due(self) -> None:
        """Start again every child whose backoff is over (the supervisor's loop calls this)."""
        now = time.monotonic()
        with self.lock:
            ready = [d for d in self.due if d[0] <= now]
            self.due = [d for d in self.due if d[0] > now]
            for _, child, why, delay in ready:
                if self.closing or self.stop.is_set():
                    return
                if child in self.children:  # (not already started again by a request)
                    self._spawn(child, why, delay)

    def restart_with(
        self, role: str, ident: str, argv_of: Callable[[list[str]], list[str]], why: str
    ) -> ProcessFaultReply:
        """Restart ``role/ident`` at once with the command line ``argv_of(its command line)``
        (a link fault started during the run: behind its new proxy, :mod:`corral.up.link_faults`),
        recorded as an injected restart; the reply says what happened."""
        target = Target(role, ident)
        with self.lock:
            if self.closing or self.stop.is_set():
                return ProcessFaultReply(False, "the run is ending")
            child = self.children.find(role, ident)
            if child is None:
                return ProcessFaultReply(False, f"no process {target} in this run")
            pid = child.proc.pid
            self.injected.append(InjectedFault("restart", str(target), self._now_s(), pid, None))
            new = self._restart_now(child, why, argv_of(list(child.argv)))
            if new is None:
                return ProcessFaultReply(False, f"{target} (pid {pid}) was stopped but could not be started again")
            return ProcessFaultReply(True, f"restarted {target}: pid {pid} -> {new.proc.pid}", new.proc.pid)

    def _restart_now(self, child: Child, why: str, argv: Optional[list[str]] = None) -> Optional[Child]:
        """Stop ``child`` (SIGTERM, SIGKILL after the grace period) and start it again at once
        (with ``argv``, if given, instead of its own command line)."""
        self.due = [d for d in self.due if d[1] is not child]
        proc = child.proc
        if proc.poll() is None:
            self.expected[proc.pid] = "restart"
            if proc.pid in self.stopped:
                proc.send_signal(signal.SIGCONT)  # (a stopped process would not see the SIGTERM)
                self.stopped.discard(proc.pid)
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            self.injected_deaths.add(proc.pid)
            why = f"{why} ({how_it_ended(proc.returncode)})"
        child.expected_exit = True
        return self._spawn(child, why, 0.0, argv)

    def _spawn(self, old: Child, why: str, delay: float, argv: Optional[list[str]] = None) -> Optional[Child]:
        """The same command as ``old`` (dead; or ``argv``) in its place; recorded in ``restarts``."""
        target = target_of(old)
        n = 1 + sum(r.process == str(target) for r in self.restarts)
        argv = list(old.argv if argv is None else argv)
        if (
            old.role == "recorder" and self.record is not None
        ):  # a new file (F.<n>.mcap): the old one holds the run so far
            out = Path(self.record)
            argv[argv.index("--out") + 1] = str(out.with_name(f"{out.stem}.{n}{out.suffix}"))
        new: Optional[Child] = self.children.replace(old, argv, f"{target.role}-{target.ident}.restart-{n}.log")
        assert new is not None
        if new.role == "router" and not router_ready(new):
            self.children.failure(f"router 0 (pid {new.proc.pid}) did not listen on {self.router()} again")
            new = None
        elif new.role == "dashboard":
            watch_dashboard(new, self.on_dashboard_url)
        self.restarts.append(Restart(str(target), self._now_s(), why, old.proc.pid, new and new.proc.pid, delay))
        print(
            f"corral up: {target} started again: pid {old.proc.pid} -> {new.proc.pid if new else 'none'} ({why})",
            file=sys.stderr,
            flush=True,
        )
        self.children.changed()
        return new

    # -- the end -------------------------------------------------------------------------------
    def before_stop(self) -> None:
        """No more restarts; continue every stopped child so that it sees the coming SIGTERM."""
        with self.lock:
            self.closing = True
            self.due.clear()
            for c in self.children:
                if c.proc.pid in self.stopped and c.proc.poll() is None:
                    c.proc.send_signal(signal.SIGCONT)
            self.stopped.clear()

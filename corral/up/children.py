"""The child processes of ``corral up``: how each is started, how it tells it is ready, how it
is stopped, and what went wrong with them.

Each child is a ``python -m corral ...`` in its own session, so that a terminal's Ctrl-C
reaches only the supervisor, and holds the supervisor's lifeline
(:mod:`corral.up.lifeline`), so that it ends by itself if the supervisor dies, and the
run dir's lock (:mod:`corral.up.run_lock`, :attr:`Children.hold_fds`), so that no other
``corral up`` takes the dir while it may still write there. Its
stderr (and stdout, but for the roles whose stdout is read: :data:`READ_STDOUT`) goes to
``<run dir>/<role>-<id>.log``.

:class:`Children` is the run's one list of them, used by the supervisor (start, wait, stop)
and by process faults (:mod:`corral.up.faults`: signal, restart in place).
It imports neither of them.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, Optional

from corral.faults.processes import how_it_ended
from corral.up import lifeline
from corral.up.child_output import first_line

GRACE_S = 5.0  # a stop's SIGTERM, then SIGKILL
READY_S = 30.0  # longest wait for a child's first stdout line (the router's "listening")
READ_STDOUT = ("router", "dashboard", "proxy", "foxglove", "ros2")  # roles that say something on stdout
ROUTER_READY = b"corral router listening"
DASHBOARD_URL = b"dashboard: "
LAST = ("router", "proxy")  # stopped after the others: the links they carry go last


class Child:
    """One child process: its role (``agent``, ``plant``, ...), id, command and log."""

    def __init__(
        self,
        role: str,
        ident: Any,
        argv: list[str],
        log_path: Path,
        hold_fds: tuple[int, ...] = (),
        env: Optional[dict[str, str]] = None,
    ) -> None:
        self.role, self.ident, self.argv = role, ident, argv
        self.env = dict(env or {})  # added to its environment (a secret, not on its command line), and a restart's
        self.log = open(log_path, "wb")  # noqa: SIM115  (the child's log, open for its whole life)
        options = lifeline.child_options()  # it ends when this process ends, by any signal
        options["pass_fds"] = (*options["pass_fds"], *hold_fds)  # (the run dir's lock: held until it ends)
        options["env"] = {**options["env"], **self.env}
        self.proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE if role in READ_STDOUT else self.log,
            stderr=self.log,
            start_new_session=True,
            **options,
        )
        self.expected_exit = False  # its end is ours (a stop) or accounted for (a fault, a restart)

    @property
    def stdout(self) -> IO[bytes]:
        assert self.proc.stdout is not None, f"{self.role}'s stdout is its log"
        return self.proc.stdout


def router_ready(router: Child, timeout_s: float = READY_S) -> bool:
    """Whether ``router``'s first line says it listens (None or another line: it did not)."""
    line = first_line(router.stdout, timeout_s)
    return line is not None and line.startswith(ROUTER_READY)


def watch_dashboard(dashboard: Child, on_url: Callable[[str], None]) -> None:
    """Call ``on_url`` (on a thread of its own) with each URL ``dashboard`` says it serves."""

    def read() -> None:
        for line in dashboard.stdout:
            if line.startswith(DASHBOARD_URL):
                on_url(line.decode().split(" ", 1)[1].strip())

    threading.Thread(target=read, name="dashboard-url", daemon=True).start()


class Children:
    """The run's children in start order, the plant among them, and the run's failures;
    ``changed`` is called after every change worth writing down (``run.json``)."""

    def __init__(self, run_dir: Path, changed: Callable[[], None] = lambda: None) -> None:
        self.run_dir = run_dir
        self.changed = changed
        self.all: list[Child] = []
        self.plant: Optional[Child] = None
        self.failures: list[str] = []
        self.lock = threading.RLock()
        self.hold_fds: tuple[int, ...] = ()  # every child inherits these (the run dir's lock)

    def start(
        self,
        role: str,
        ident: Any,
        argv: list[str],
        log_name: Optional[str] = None,
        env: Optional[dict[str, str]] = None,
    ) -> Child:
        child = Child(role, ident, argv, self.run_dir / (log_name or f"{role}-{ident}.log"), self.hold_fds, env)
        with self.lock:
            self.all.append(child)
            if role == "plant":
                self.plant = child
        return child

    def forget(self, child: Child) -> None:
        """``child`` ended before it was part of the run (a router that could not listen)."""
        with self.lock:
            self.all.remove(child)

    def replace(self, old: Child, argv: list[str], log_name: str) -> Child:
        """Start ``argv`` in ``old``'s place (``old`` has ended)."""
        old.log.close()
        new = Child(old.role, old.ident, argv, self.run_dir / log_name, self.hold_fds, old.env)
        with self.lock:
            self.all[self.all.index(old)] = new
            if old is self.plant:
                self.plant = new
        return new

    def find(self, role: str, ident: str) -> Optional[Child]:
        """The running (newest) child of ``role`` and ``ident``."""
        with self.lock:
            return next((c for c in self.all if c.role == role and str(c.ident) == ident), None)

    def __iter__(self) -> Iterator[Child]:
        """Over a copy: a restart may replace a child meanwhile."""
        with self.lock:
            return iter(list(self.all))

    def __contains__(self, child: Child) -> bool:
        with self.lock:
            return child in self.all

    def failed(self, child: Child, code: int) -> None:
        """``child`` died by itself with ``code``: a failure of the run."""
        self.failure(f"{child.role} {child.ident} (pid {child.proc.pid}) died: {how_it_ended(code)}", echo=True)

    def failure(self, message: str, *, echo: bool = False) -> None:
        if echo:
            print(f"corral up: {message}", file=sys.stderr, flush=True)
        with self.lock:
            self.failures.append(message)
        self.changed()

    def has_failed(self, child: Child) -> bool:
        return any(f.startswith(f"{child.role} {child.ident} ") for f in self.failures)

    def stop(self, ours: Callable[[Child], bool]) -> None:
        """SIGTERM every child still running (the others first, then :data:`LAST`), then
        SIGKILL what is left after :data:`GRACE_S`; wait for all. A child that ended with a
        nonzero code is a failure unless we stopped it or ``ours(child)`` (an injected fault)."""
        everyone = list(self)
        groups = ([c for c in everyone if c.role not in LAST], [c for c in everyone if c.role in LAST])
        for group in groups:
            for c in group:
                if c.proc.poll() is None:
                    c.expected_exit = True
                    c.proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + GRACE_S
            for c in group:
                try:
                    c.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    c.proc.kill()
                    c.proc.wait()
                    self.failures.append(
                        f"{c.role} {c.ident} (pid {c.proc.pid}) did not stop on SIGTERM and was killed"
                    )
        for c in groups[0] + groups[1]:
            code = c.proc.returncode
            stopped_by_us = (c.expected_exit and code == -signal.SIGTERM) or ours(c)
            if code not in (0, None) and not stopped_by_us and not self.has_failed(c):
                self.failures.append(f"{c.role} {c.ident} (pid {c.proc.pid}) ended with code {code}")
            c.log.close()
        self.changed()

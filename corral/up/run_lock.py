"""A run dir belongs to one ``corral up`` at a time: ``DIR/up.lock``.

Two ``corral up`` with the same ``--run-dir`` once shared it silently: the second rewrote the
first's ``run.json`` and logs while the first flew on, and ``corral edit DIR`` then asked the
second. :func:`take` is called before anything is written into the dir (the supervisor's
``prepare``): it takes an exclusive ``flock(2)`` on ``DIR/up.lock``, or raises :class:`InUse`,
whose one line says who holds it (``corral up`` makes it ``argument --run-dir: ...``, exit 2).

The lock is the kernel's, not the file's: it is held by an open file description, so it goes
when every process holding it has ended, however it ended (SIGKILL included), and a lock
file left behind by a run that crashed holds nothing. The file is never removed (unlinking a
lock file races whoever has just opened it); what is written in it, the holder's PID and
since when (:func:`holder`), is only for the message.

The supervisor's children hold it too (:attr:`RunLock.fd` goes to every child through
``pass_fds``, :mod:`corral.up.children`): the run dir is in use while any process of
the run may still write its log, its counts or the plant's summary there. When a supervisor
is SIGKILLed its children end within :data:`corral.up.lifeline.GRACE_S` and a moment, so
a ``corral up`` that finds the lock held by a run whose supervisor is gone waits up to
:data:`WAIT_S` for them before it refuses (a child stopped by ``corral fault stop`` holds it
until it is continued and leaves). A holder still running is refused at once.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import threading
import time
from pathlib import Path
from typing import Optional

from corral.up.lifeline import GRACE_S

LOCK_FILE = "up.lock"
WAIT_S = GRACE_S + 1.5  # a dead supervisor's children: gone within GRACE_S and a moment
POLL_S = 0.05


class InUse(Exception):
    """The run dir is held by another run; the message says whose, on one line."""


class RunLock:
    """The held lock of one run dir: ``fd`` holds it (give it to the run's children)."""

    def __init__(self, fd: int, path: Path) -> None:
        self.fd, self.path = fd, path

    def release(self) -> None:
        """Let go of it (the process's end does the same)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def take(run_dir: Path, *, wait_s: float = WAIT_S, command: str = "corral up") -> RunLock:
    """Make ``run_dir`` if need be and take its lock for this process, writing ``command``,
    this PID and the time into it; :class:`InUse` if another run holds it (see the module
    docstring: a live holder is refused at once, a gone one's children are waited for up to
    ``wait_s``)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)  # (no O_TRUNC: the holder's words stay)
    try:
        _lock(fd, path, run_dir, wait_s)
    except BaseException:
        os.close(fd)
        raise
    since = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    text = json.dumps({"command": command, "pid": os.getpid(), "since": since}) + "\n"
    os.ftruncate(fd, 0)
    os.pwrite(fd, text.encode(), 0)
    return RunLock(fd, path)


def _lock(fd: int, path: Path, run_dir: Path, wait_s: float) -> None:
    deadline = time.monotonic() + wait_s
    pause = threading.Event()  # (never set: a timed wait between tries)
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
        who = holder(path)
        alive = who is not None and pid_alive(who["pid"])
        if alive or time.monotonic() >= deadline:
            raise InUse(_in_use(run_dir, who, alive))
        pause.wait(POLL_S)


def holder(path: Path) -> Optional[dict]:
    """What the lock file says of its holder (``command``, ``pid``, ``since``), or None if
    it says nothing usable (being written, or not a lock file of ours)."""
    try:
        info = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(info, dict) and isinstance(info.get("pid"), int) and info["pid"] > 0
    return info if ok else None


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (another user's counts; a zombie does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return True  # (no /proc: macOS; kill said it exists)


def _in_use(run_dir: Path, who: Optional[dict], alive: bool) -> str:
    d = repr(str(run_dir))
    if who is None:
        return f"{d} is in use by another corral up (its {LOCK_FILE} is held); stop that run or give another run dir"
    by = f"{who.get('command', 'corral up')} (pid {who['pid']}, since {who.get('since', '?')})"
    if alive:
        return f"{d} is in use by {by}; stop that run or give another run dir"
    return (
        f"{d} is still held by a process of the run of {by}, which has ended "
        f"(a child stopped by corral fault stop? its run.json lists them); give another run dir"
    )

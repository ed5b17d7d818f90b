"""Nothing left behind: every child of ``corral up`` ends when its supervisor ends, however
it ends (SIGKILL included), within :data:`GRACE_S` and a moment.

The supervisor makes one pipe (:func:`child_options`) and keeps both ends for its whole
life; nobody ever writes to it. Its write end is close-on-exec, so no child holds it; every
child gets the read end (``pass_fds``) and its number in :data:`ENV`. When the supervisor's
process ends, by any signal, the kernel closes the write end and every child's read returns
end of file at once. The child (:func:`hold`, called first thing by
:func:`corral.commands.cli.main`) then sends SIGTERM to its process group (each child is the
leader of a session of its own: the group is the child and anything it started), so its
normal shutdown runs: the plant and agents write their counts, tokens are undeclared,
the recorder closes its file. Whatever is left after :data:`GRACE_S` gets SIGKILL.

Why a pipe rather than Linux's ``prctl(PR_SET_PDEATHSIG)``: the death signal follows the
*thread* that forked the child, not the process (a child started again from a thread that
then ends would be killed with it: the supervisor starts children from its main thread and
from its fault worker, and a restart from a timer would break it silently); setting it in a
``preexec_fn`` runs Python between fork and exec in a process full of threads (Zenoh's),
which CPython warns can deadlock, and setting it after exec needs a second check for a
parent that died in between. A pipe is per process, needs nothing between fork and exec,
has no race (a child started after its supervisor died reads end of file at once), and
works on every POSIX system, macOS included.

What it cannot do: a child stopped by ``corral fault stop`` when the supervisor dies stays
stopped (nothing runs in a stopped process) until someone sends it SIGCONT; then it leaves
at once.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import stat
import sys
import threading
from typing import Any, Optional

ENV = "CORRAL_LIFELINE_FD"
GRACE_S = 2.0  # SIGTERM to the group, then SIGKILL after this (the requirement: gone within 3 s)

_lock = threading.Lock()
_pipe: Optional[tuple[int, int]] = None  # the supervisor's (read, write) ends


# -- the supervisor's side -----------------------------------------------------------------------
def child_options() -> dict[str, Any]:
    """``subprocess.Popen`` keyword arguments that give a child this process's lifeline
    (the pipe is made at the first call and kept open until this process ends)."""
    global _pipe
    with _lock:
        if _pipe is None:
            _pipe = os.pipe()  # (both ends not inheritable: only pass_fds hands the read end on)
        read_end = _pipe[0]
    return {"pass_fds": (read_end,), "env": {**os.environ, ENV: str(read_end)}}


# -- the child's side ----------------------------------------------------------------------------
def hold(prog: str) -> bool:
    """If this process was given a supervisor's lifeline (:data:`ENV`), watch it on a daemon
    thread and return True: this process then ends with its supervisor. Else False (started
    by hand). ``prog`` names the process in what it prints."""
    raw = os.environ.pop(ENV, None)  # (not handed on to anything this process starts)
    if raw is None:
        return False
    try:
        fd = int(raw)
        if not stat.S_ISFIFO(os.fstat(fd).st_mode):
            raise OSError(f"fd {fd} is not a pipe")
        os.set_inheritable(fd, False)
    except (ValueError, OSError) as exc:
        print(f"{prog}: ignoring {ENV}={raw!r}: {exc}", file=sys.stderr, flush=True)
        return False
    threading.Thread(target=_watch, args=(fd, prog), name="lifeline", daemon=True).start()
    return True


def _watch(fd: int, prog: str) -> None:
    while True:
        try:
            if not os.read(fd, 64):  # end of file: the supervisor's process is gone
                break
        except OSError:
            break
    print(f"{prog}: its supervisor (corral up) is gone: stopping", file=sys.stderr, flush=True)
    _signal_group(signal.SIGTERM)
    threading.Event().wait(GRACE_S)  # (the process normally ends before this)
    print(f"{prog}: not stopped {GRACE_S:g} s after SIGTERM: SIGKILL; where its threads were:", file=sys.stderr)
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)  # (for the log: what did not stop)
    sys.stderr.flush()
    _signal_group(signal.SIGKILL)


def _signal_group(sig: int) -> None:
    """``sig`` to this process's group if it leads one (a child of corral up does), else to itself."""
    pid = os.getpid()
    if os.getpgid(0) == pid:
        os.killpg(pid, sig)
    else:
        os.kill(pid, sig)

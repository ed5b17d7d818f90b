"""The first line a child process writes to its stdout, waited for with a timeout.

``corral up`` learns from it that a child is ready: the router's ``corral router listening
on ...``, a link proxy's endpoint. The read runs on a daemon thread, so a child that says
nothing costs the caller the timeout and no more.
"""

from __future__ import annotations

import threading
from typing import IO, Optional


def first_line(stream: IO[bytes], timeout_s: float) -> Optional[bytes]:
    """The first line of ``stream`` (b"" at its end), or None if none came within ``timeout_s``."""
    line: list[bytes] = []
    done = threading.Event()

    def read() -> None:
        line.append(stream.readline())
        done.set()

    threading.Thread(target=read, daemon=True).start()
    return line[0] if done.wait(timeout_s) else None

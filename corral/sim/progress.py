"""A one-line progress display for long runs on a terminal (stderr, at most 4 updates/s)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``Progress(total_s)``; ``update(t_s, note)`` redraws "label  t / total s  RTF  note";
    silent off a tty."""

    def __init__(
        self, total_s: float, *, label: str = "", stream: TextIO | None = None, period_s: float = 0.25
    ) -> None:
        self.total_s, self.label = total_s, label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.period_s = period_s
        self.wall0 = time.perf_counter()
        self.next_draw = self.wall0
        self.t_s = 0.0
        self.note = ""

    def update(self, t_s: float, note: str = "") -> None:
        self.t_s, self.note = t_s, note
        now = time.perf_counter()
        if self.enabled and now >= self.next_draw:
            self.next_draw = now + self.period_s
            self._draw(now)

    def _draw(self, now: float) -> None:
        wall = now - self.wall0
        rtf = f"{self.t_s / wall:6.1f}x real time" if wall > 0 else ""
        frac = self.t_s / self.total_s if self.total_s > 0 else 1.0
        bar = "#" * int(20 * frac)
        note = f"  {self.note}" if self.note else ""
        self.stream.write(f"\r{self.label}  [{bar:<20}] {self.t_s:7.2f} / {self.total_s:.2f} s  {rtf}{note}\x1b[K")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()

"""A process started by hand leaves with its plant: :class:`PlantWatch`, the Zenoh shell of
:class:`corral.plant_presence.PlantPresence` (the rule and its reasons are there).

Declares, on the process's own session, a subscriber on ``plant/end`` and on
``status/plant/0`` (about 1 Hz; both decoded and counted as every receiver does,
:func:`corral.net.receive.subscribe`) and a liveliness subscriber on ``alive/plant/0`` (with
history: a plant already up is seen at once), and runs a small clock thread. When the rule
says so it prints why on stderr, once, and calls ``on_leave`` (the process's own stop: it
then shuts down as on SIGTERM).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import Optional

import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import PlantEnd, Status
from corral.net.receive import Counts, subscribe
from corral.plant_presence import SILENT, Leave, PlantPresence

CLOCK_S = 0.1  # how often the silence is looked at


class PlantWatch:
    """Watch swarm ``swarm``'s plant on ``session`` for the process ``who`` (``agent 3``);
    ``on_leave(leave)`` is called once, from a Zenoh callback or the watch's thread."""

    def __init__(
        self,
        session: zenoh.Session,
        swarm: str,
        *,
        period_s: float,
        silence_s: float,
        on_leave: Callable[[Leave], None],
        who: str,
        counts: Optional[Counts] = None,
    ) -> None:
        self.who, self.on_leave = who, on_leave
        self.lock = threading.Lock()
        self.presence = PlantPresence(period_s=period_s, silence_s=silence_s, now=time.monotonic())
        self.left: Optional[Leave] = None
        self.closed = threading.Event()
        counts = Counts() if counts is None else counts
        self.handles = [
            subscribe(session, keys.plant_end(swarm), decoder(PlantEnd), self._on_end, counts),
            subscribe(session, keys.status(swarm, "plant", 0), decoder(Status), self._on_status, counts),
            session.liveliness().declare_subscriber(keys.alive(swarm, "plant", 0), self._on_token, history=True),
        ]
        threading.Thread(target=self._clock, name="plant-watch", daemon=True).start()

    def _on_end(self, end: PlantEnd) -> None:
        with self.lock:
            leave = self.presence.on_end(end, time.monotonic())
        self._leave(leave)

    def _on_status(self, status: Status) -> None:
        with self.lock:
            self.presence.on_status(status, time.monotonic())

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self.lock:
            leave = self.presence.on_token(sample.kind == zenoh.SampleKind.PUT, time.monotonic())
        self._leave(leave)

    def _clock(self) -> None:
        while not self.closed.wait(CLOCK_S):
            with self.lock:
                leave = self.presence.due(time.monotonic())
            self._leave(leave)

    def _leave(self, leave: Optional[Leave]) -> None:
        if leave is None:
            return
        with self.lock:
            if self.left is not None:
                return
            self.left = leave
        self.closed.set()
        print(f"corral {self.who}: {leave.describe()}: leaving", file=sys.stderr, flush=True)
        self.on_leave(leave)

    def rejected(self) -> dict[str, dict[str, int]]:
        """The ends of run refused (key ``plant/end`` -> reason -> count)."""
        with self.lock:
            return {k: dict(v) for k, v in self.presence.rejected.by_key.items()}

    def exit_code(self) -> int:
        """The process's exit code: 1 if it left because the plant went silent (the run did
        not end), else 0."""
        return 1 if self.left is not None and self.left.why == SILENT else 0

    def close(self) -> None:
        self.closed.set()

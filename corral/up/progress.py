"""``corral up``'s one-line progress on a terminal, as ``corral sim``'s: the simulated time of
the run's length, the swarm's spread and margin, and how many UAVs fly a failsafe step now.

Off when stderr is not a terminal: then it asks and subscribes to nothing. On one, twice a
second it asks the plant's ``plant/states`` (one reply: what the dashboard asks 30 times a
second) and keeps the newest valid ``status/plant/0`` for the watchdog's steps (realtime).
"""

from __future__ import annotations

import sys
import time
from typing import Optional, TextIO

import zenoh

from corral import keys
from corral.codec import decoder
from corral.config import initial_config
from corral.messages import Config, Status
from corral.metrics import margin, spread
from corral.net.plant_states import ask_states
from corral.net.receive import Counts, subscribe
from corral.scenario import Scenario
from corral.sim.progress import Progress
from corral.swarm import SwarmView
from corral.validate import check_status
from corral.watchdog import FLY, WAITING

PERIOD_S = 0.5
ASK_S = 0.2  # longest wait for the plant's answer (the supervisor's loop waits meanwhile)


class RunProgress:
    """``update()`` from the supervisor's loop; ``config(c)`` for each version it puts."""

    def __init__(
        self,
        session: zenoh.Session,
        swarm: str,
        scenario: Scenario,
        total_s: float,
        counts: Counts,
        stream: Optional[TextIO] = None,
    ) -> None:
        self.session, self.swarm, self.counts = session, swarm, counts
        self.bar = Progress(total_s, label=f"corral up {scenario.name}", stream=stream or sys.stderr)
        self.enabled = self.bar.enabled
        self.ids, self.bounds = scenario.ids, scenario.box.bounds
        self.view = SwarmView(list(scenario.ids), initial_config(scenario))
        self.watchdog: dict[int, str] = {}
        self.next_s = 0.0
        if self.enabled:
            subscribe(session, keys.status(swarm, "plant", 0), decoder(Status), self._on_status, counts)

    def _on_status(self, status: Status) -> None:
        if check_status(status) is None:
            self.watchdog = dict(status.watchdog)

    def config(self, config: Config) -> None:
        self.view.add_config(config)

    def update(self) -> None:
        now = time.monotonic()
        if not self.enabled or now < self.next_s:
            return
        self.next_s = now + PERIOD_S
        states = ask_states(self.session, self.swarm, timeout_s=ASK_S, counts=self.counts)
        if not states or len(states) != len(self.ids):
            return
        betas = [self.view.beta(uid, st) for uid, st in zip(self.ids, states)]
        least = margin(betas, self.bounds)
        failsafe = sum(step not in (FLY, WAITING) for step in self.watchdog.values())
        note = f"spread {spread(betas) * 100:.1f} cm" + (f", margin {least:.2f} m" if least is not None else "")
        self.bar.update(states[0].t_s, note + f", failsafe {failsafe}")

    def close(self) -> None:
        self.bar.close()

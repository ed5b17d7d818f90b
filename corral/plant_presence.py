"""When a process started by hand leaves: at the plant's end of run, or once the plant has
been silent for a while. Pure: the events and the clock are the caller's
(:mod:`corral.net.plant_watch` feeds it from Zenoh).

A child of ``corral up`` leaves with its supervisor (:mod:`corral.up.lifeline`); an agent,
recorder, dashboard or Foxglove bridge started by hand (docs/machines.md, "Several machines") has no
supervisor, and without this it would wait for a plant forever. It leaves

- at the end: a valid :class:`corral.messages.PlantEnd` on ``plant/end``
  (:func:`corral.validate.check_end`) *and* the plant's liveliness token ``alive/plant/0``,
  seen before, going within :data:`END_WINDOW_S` of it, in either order (the plant puts the
  end, then undeclares its token). The token is what a foreign message cannot fake away: an
  end while the plant still holds its token is held for :data:`END_WINDOW_S`, then dropped
  and counted as :data:`corral.validate.UNCONFIRMED`. (On an open network a session can
  declare and undeclare a token ``alive/plant/0`` of its own as well; in secure mode the ACL
  lets only the plant hold it and put the end, :mod:`corral.acl`.)
- on silence: no token ``alive/plant/0`` and no message of the plant (its status) for
  ``silence_s`` (``--plant-silence-s``, :data:`DEFAULT_SILENCE_S`). While the token is held
  the plant is not silent, so a plant that waits for its agents before tick 0 or is paused
  keeps everyone; a frozen plant loses its token within the 1 s link lease
  (:mod:`corral.net.session`), a killed one at once. Before the plant has been heard at all, the
  allowance is at least :data:`FIRST_CONTACT_S`, as long as the plant waits for its agents,
  so that processes may be started in either order.

A plant that dies, or one restarted, never sends an end: its silence is what they leave on.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from corral import keys
from corral.messages import PlantEnd, Status
from corral.validate import UNCONFIRMED, Rejections, check_end, check_status

# Ten of the plant session's 1 s leases, five times the longest link stall the tests ride out
# (2 s, tests/test_link_faults.py) and past a router's restart (< 3 s, tests/test_process_faults.py);
# the same as the longest either side of the lockstep loop waits for the other (an agent for a
# share, the plant for a command: 10 s). Orphans of a dead plant are gone in that time.
DEFAULT_SILENCE_S = 10.0
FIRST_CONTACT_S = 60.0  # the plant waits this long for its agents (plant.process.START_TIMEOUT_S)
END_WINDOW_S = 2.0  # the end and the token's going belong together within this (measured: ms apart)

END = "end"
SILENT = "silent"


class Leave(NamedTuple):
    """Why a process leaves: ``why`` is :data:`END` or :data:`SILENT`; ``end`` the plant's
    message (END); ``quiet_s`` how long nothing was heard (SILENT)."""

    why: str
    end: Optional[PlantEnd] = None
    quiet_s: float = 0.0

    def describe(self) -> str:
        if self.why == END and self.end is not None:
            e = self.end
            return f"the plant ended its run ({e.reason}) at tick {e.tick}, {e.t_s:.2f} s"
        return f"no plant for {self.quiet_s:.1f} s (no alive/plant/0 token, no message of it)"


class PlantPresence:
    """Whether the plant of a swarm is still there, for a process that leaves without it
    after ``silence_s``; ``period_s``: the scenario's control period; ``now``: the caller's
    clock (s) at the start."""

    def __init__(
        self, *, period_s: float, silence_s: float, now: float, first_contact_s: float = FIRST_CONTACT_S
    ) -> None:
        self.period_s = period_s
        self.silence_s = silence_s
        self.first_wait_s = max(silence_s, first_contact_s)
        self.present = False  # the plant's token is held now
        self.seen = False  # ... has been held at some time
        self.heard = False  # anything of the plant so far (token or message)
        self.last_heard = now
        self.gone_at: Optional[float] = None  # when the token last went
        self.pending: Optional[tuple[float, PlantEnd]] = None  # an end waiting for the token to go
        self.newest_t_s = -math.inf  # the newest plant time heard (its status)
        self.rejected = Rejections()

    # -- events ---------------------------------------------------------------------------------
    def on_token(self, present: bool, now: float) -> Optional[Leave]:
        """The plant's liveliness token came (``present``) or went."""
        self.last_heard, self.heard = now, True
        if present:
            self.present = self.seen = True
            self.gone_at = None
            return None
        self.present, self.gone_at = False, now
        if self.pending is not None and now - self.pending[0] <= END_WINDOW_S:
            return Leave(END, self.pending[1])
        return None

    def on_status(self, status: Status, now: float) -> None:
        """A status on ``status/plant/0``: heard, and the plant's time (a valid plant status only)."""
        if status.role != "plant" or check_status(status) is not None:
            return
        self.last_heard, self.heard = now, True
        self.newest_t_s = max(self.newest_t_s, status.t_s)

    def on_end(self, end: PlantEnd, now: float) -> Optional[Leave]:
        """An end of run on ``plant/end``: leave if it is valid and the token went with it."""
        reason = check_end(end, self.period_s, self.newest_t_s)
        if reason is not None:
            self.rejected.add(keys.PLANT_END, reason)
            return None
        if self.present:
            if self.pending is not None:  # (the newer waits; the older was not confirmed)
                self.rejected.add(keys.PLANT_END, UNCONFIRMED)
            self.pending = (now, end)
            return None
        if self.seen and self.gone_at is not None and now - self.gone_at <= END_WINDOW_S:
            return Leave(END, end)
        self.rejected.add(keys.PLANT_END, UNCONFIRMED)  # no plant whose token could go with it
        return None

    def due(self, now: float) -> Optional[Leave]:
        """The caller's clock: an unconfirmed end expires; leave after the silence."""
        if self.pending is not None and now - self.pending[0] > END_WINDOW_S:
            self.pending = None
            self.rejected.add(keys.PLANT_END, UNCONFIRMED)
        if self.present:
            self.last_heard = now
            return None
        quiet_s = now - self.last_heard
        if quiet_s >= (self.silence_s if self.heard else self.first_wait_s):
            return Leave(SILENT, quiet_s=quiet_s)
        return None

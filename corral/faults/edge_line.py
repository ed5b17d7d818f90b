"""When each of UAV j's shares reaches UAV i under the edge's faults: a seeded delay line.

One :class:`EdgeLine` per faulted edge j -> i, inside agent i's protocol
(:mod:`corral.agents.lockstep`). Time is the plant's: tick m is at t = m h (h the control period).
For every share tick m, in order, the line draws what the faults (:mod:`corral.faults.edge`)
do to that share:

- its delay: the sum of the active faults' delays, clipped to [0, MAX_DELAY_MS], rounded
  to the nearest tick (half up): d(m) = floor(delay / h + 1/2); the share of tick m
  *arrives* at tick m + d(m);
- or that it is lost (any active loss fault loses it): it never arrives.

:meth:`EdgeLine.newest_at` answers the rule the agent applies at tick k: **the newest
share that has arrived by then**, the largest m with m + d(m) <= k (so a share overtaken
under jitter is never used after a newer one), or -1 when none has arrived yet.

Every random draw is a pure function of (seed, j, i, the fault's index, m), a counter-based
hash (SplitMix64's finaliser), not a stream: so the schedule does not depend on which
shares came over the wire or when, and ``corral sim`` and every agent process compute the
same arrivals. The Gilbert-Elliott chain of a ``burst`` fault steps once per share tick,
starting in the good state at the first tick its window covers.
Pure: no I/O, no clocks.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

from corral.faults.edge import (
    MAX_DELAY_MS,
    BurstFault,
    DelayFault,
    EdgeFault,
    JitterFault,
    LossFault,
    TraceFault,
    max_delay_ms,
    trace_delay_ms,
)

_M64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_UNIT = 2.0**-53


def _mix(z: int) -> int:
    """SplitMix64's finaliser: a 64-bit integer to a well-scrambled one."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
    return z ^ (z >> 31)


def fault_key(seed: int, from_id: int, to_id: int, index: int) -> int:
    """The key of fault ``index``'s draws on edge from_id -> to_id."""
    z = _mix((seed * _GOLDEN + 1) & _M64)
    for x in (from_id, to_id, index):
        z = _mix((z + (x + 1) * _GOLDEN) & _M64)
    return z


def uniform(key: int, tick: int, stream: int = 0) -> float:
    """A uniform number in [0, 1), a pure function of (key, tick, stream)."""
    return (_mix((key + (2 * tick + stream + 1) * _GOLDEN) & _M64) >> 11) * _UNIT


def delay_ticks(delay_ms: float, period_s: float) -> int:
    """A delay in ms as whole control periods: the nearest, half up; clipped to [0, MAX]."""
    delay_ms = min(max(delay_ms, 0.0), MAX_DELAY_MS)
    return math.floor(delay_ms / (1000.0 * period_s) + 0.5)


class EdgeLine:
    """The shares of ``from_id`` as ``to_id`` receives them under ``faults`` (those that
    apply to this edge, in the configuration's order; ``indices`` their positions there,
    which key their draws). ``first_tick``: the line starts there; the shares before it
    arrived without faults (at a configuration edit, the tick it takes effect)."""

    def __init__(
        self,
        from_id: int,
        to_id: int,
        faults: Sequence[EdgeFault],
        indices: Sequence[int],
        *,
        seed: int,
        period_s: float,
        first_tick: int = 0,
    ) -> None:
        self.from_id, self.to_id = from_id, to_id
        self.seed, self.period_s = seed, period_s
        self.first_tick = first_tick
        self.next_tick = first_tick  # the first share tick not yet drawn
        self.newest = first_tick - 1  # the newest share tick arrived
        self.pending: list[tuple[int, int]] = []  # heap of (arrival tick, share tick)
        self.lost = 0  # shares the faults lost
        self.set_faults(faults, indices)

    def set_faults(self, faults: Sequence[EdgeFault], indices: Sequence[int]) -> None:
        """New faults from the next undrawn tick on (shares in flight keep their arrival)."""
        self.faults, self.indices = tuple(faults), tuple(indices)
        self.keys = tuple(fault_key(self.seed, self.from_id, self.to_id, k) for k in indices)
        self.bad = [False] * len(self.faults)  # each burst fault's chain: in the bad state
        self.max_delay_ticks = delay_ticks(sum(max_delay_ms(f) for f in self.faults), self.period_s)

    def arrival(self, tick: int) -> int:
        """Draw the fate of the share of ``tick`` (the next undrawn one): its arrival
        tick, or -1 if it is lost."""
        t_s = tick * self.period_s
        delay_ms, lost = 0.0, False
        for k, fault in enumerate(self.faults):
            if not fault.active_at(t_s):
                if self.bad[k]:
                    self.bad[k] = False  # a window that ends resets the chain
                continue
            if isinstance(fault, DelayFault):
                delay_ms += fault.delay_ms
            elif isinstance(fault, JitterFault):
                delay_ms += (2.0 * uniform(self.keys[k], tick) - 1.0) * fault.jitter_ms
            elif isinstance(fault, TraceFault):
                delay_ms += trace_delay_ms(fault.points_ms, t_s)
            elif isinstance(fault, LossFault):
                lost = uniform(self.keys[k], tick) < fault.probability or lost
            elif isinstance(fault, BurstFault):
                bad = self.bad[k]
                lost = uniform(self.keys[k], tick, 1) < (fault.loss_bad if bad else fault.loss_good) or lost
                step = uniform(self.keys[k], tick, 0)
                self.bad[k] = step >= fault.p_bad_good if bad else step < fault.p_good_bad
        if lost:
            return -1
        return tick + delay_ticks(delay_ms, self.period_s)

    def newest_at(self, tick: int) -> int:
        """The newest share tick that has arrived by ``tick`` (-1: none yet). Ticks are
        asked in order; every share tick up to ``tick`` is drawn, heard or not. Before
        the line's first tick, shares arrive at once: ``tick`` itself."""
        if tick < self.first_tick:
            return tick
        pending = self.pending
        while self.next_tick <= tick:
            m = self.next_tick
            self.next_tick = m + 1
            at = self.arrival(m)
            if at < 0:
                self.lost += 1
            elif at <= tick and not pending:
                if m > self.newest:
                    self.newest = m
            else:
                heapq.heappush(pending, (at, m))
        while pending and pending[0][0] <= tick:
            m = heapq.heappop(pending)[1]
            if m > self.newest:
                self.newest = m
        return self.newest

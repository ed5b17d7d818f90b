"""Swarm metrics of a run, fed one tick at a time, and the summary they end in.

- spread = max_i |beta_i - mean beta| (m); yaw spread likewise about the circular mean.
- time_to_consensus = first time after which the spread stays < ``CONSENSUS_SPREAD_M``
  (None if the last tick is not below it).
- margin = min over UAVs and bounded axes of the distance of beta to the box (m);
  a violation is a tick whose margin is <= 0.
- tilt = the angle between a UAV's body z axis and the world's (deg); a UAV has *flipped*
  if its tilt ever passed 90 deg.
The summary takes them as :class:`corral.summary.Outcome`. Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Optional

from corral.rotation import wrap_angle

CONSENSUS_SPREAD_M = 0.05

Vec3 = tuple[float, float, float]
Bounds = tuple[Optional[tuple[float, float]], Optional[tuple[float, float]], Optional[tuple[float, float]]]


def spread(betas: Sequence[Sequence[float]]) -> float:
    n = len(betas)
    xs, ys, zs = zip(*betas)
    mx, my, mz = sum(xs) / n, sum(ys) / n, sum(zs) / n
    return max(math.sqrt((x - mx) ** 2 + (y - my) ** 2 + (z - mz) ** 2) for x, y, z in betas)


def mean_yaw(yaws: Sequence[float]) -> float:
    return math.atan2(sum(math.sin(y) for y in yaws), sum(math.cos(y) for y in yaws))


def yaw_spread(yaws: Sequence[float]) -> float:
    centre = mean_yaw(yaws)
    return max(abs(wrap_angle(y - centre)) for y in yaws)


def cos_tilt(quat_wxyz: Sequence[float]) -> float:
    """cos of the angle between the body z axis and the world z axis (R(q)[2][2])."""
    _, x, y, _ = quat_wxyz
    return 1.0 - 2.0 * (x * x + y * y)


def margin(betas: Sequence[Sequence[float]], bounds: Bounds) -> Optional[float]:
    """Distance of the closest beta to the box, m; None if no axis is bounded."""
    out = None
    for k, b in enumerate(bounds):
        if b is None:
            continue
        lower, upper = b
        values = [beta[k] for beta in betas]
        d = min(min(values) - lower, upper - max(values))
        out = d if out is None or d < out else out
    return out


class SwarmMetrics:
    """Accumulates the per-tick figures of one run."""

    def __init__(self, bounds: Bounds, n_uav: int = 0) -> None:
        self.bounds = bounds
        self.min_cos_tilt = [1.0] * n_uav  # per UAV, scenario order (see observe_attitude)
        self.max_rate2 = [0.0] * n_uav  # the largest |body rate|^2, (rad/s)^2
        self.ticks = 0
        self.violations = 0
        self.min_margin_m: Optional[float] = None
        self.settled_since_s: Optional[float] = 0.0
        self.last_t_s = 0.0
        self.final_spread_m = math.inf
        self._last: Optional[tuple[Sequence[Sequence[float]], Sequence[float]]] = None  # the last tick's betas, yaws

    def observe(
        self, t_s: float, betas: Sequence[Sequence[float]], yaws: Sequence[float]
    ) -> tuple[float, Optional[float]]:
        """Take one tick; return (spread, margin) of it."""
        s = spread(betas)
        m = margin(betas, self.bounds)
        self.ticks += 1
        self.last_t_s = t_s
        if m is not None:
            if m <= 0.0:
                self.violations += 1
            if self.min_margin_m is None or m < self.min_margin_m:
                self.min_margin_m = m
        if s >= CONSENSUS_SPREAD_M:
            self.settled_since_s = None
        elif self.settled_since_s is None:
            self.settled_since_s = t_s
        self.final_spread_m = s
        self._last = (betas, yaws)
        return s, m

    def observe_attitude(self, states: Sequence) -> None:
        """Take one tick's states (scenario order) for the tilt and body-rate figures."""
        low, high = self.min_cos_tilt, self.max_rate2
        for k, s in enumerate(states):
            c = cos_tilt(s.quat_wxyz)
            if c < low[k]:
                low[k] = c
            p, q, r = s.rate_body_rad_s
            w2 = p * p + q * q + r * r
            if w2 > high[k]:
                high[k] = w2

    def max_body_rate_rad_s(self, index: int) -> float:
        return math.sqrt(self.max_rate2[index])

    def max_tilt_deg(self, index: int) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, self.min_cos_tilt[index]))))

    def flipped(self, index: int) -> bool:
        return self.min_cos_tilt[index] < 0.0

    @property
    def final_yaw_spread_rad(self) -> float:
        return math.inf if self._last is None else yaw_spread(self._last[1])

    @property
    def final_mean_beta_m(self) -> Vec3:
        if self._last is None:
            return (math.nan, math.nan, math.nan)
        betas = self._last[0]
        n = len(betas)
        return tuple(sum(b[k] for b in betas) / n for k in range(3))  # type: ignore[return-value]

    @property
    def time_to_consensus_s(self) -> Optional[float]:
        return self.settled_since_s

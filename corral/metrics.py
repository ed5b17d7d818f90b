"""Swarm metrics of a run, fed one tick at a time, and the summary they end in.

- spread = max_i |beta_i - mean beta| (m); yaw spread likewise about the circular mean.
- time_to_consensus = first time after which the spread stays < ``CONSENSUS_SPREAD_M``
  (None if the last tick is not below it).
- margin = min over UAVs and bounded axes of the distance of beta to the box (m);
  a violation is a tick whose margin is <= 0.
- the normals (with ``[[adversary]]`` agents: the UAVs that are not one): their own
  spread, time to consensus and mean beta, the same way (W-MSR's claim is about them).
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


CONTACT_M = 0.03  # beta this close to the box's floor or ceiling touches it (the frame's half height is 1 cm)
CONTACT_S = 0.5  # touching it this long, after being away from it: a ground contact


class SwarmMetrics:
    """Accumulates the per-tick figures of one run. ``predicted_beta_m``: the predicted
    consensus point, if known; a floor or ceiling it lies at counts no contact."""

    def __init__(
        self,
        bounds: Bounds,
        n_uav: int = 0,
        predicted_beta_m: Optional[Sequence[float]] = None,
        normals: Optional[Sequence[int]] = None,
    ) -> None:
        """``normals``: the indices (scenario order) of the UAVs whose agents are honest, when
        some are not; their figures are kept apart (None: no adversary)."""
        self.bounds = bounds
        self.normals = None if normals is None else list(normals)
        self.normals_spread_m = math.inf
        self.normals_settled_since_s: Optional[float] = 0.0
        self.flip_t_s: list[Optional[float]] = [None] * n_uav  # when each UAV first tilted past 90 deg
        self.contact: list[Optional[tuple[str, float]]] = [None] * n_uav  # ("floor"|"ceiling", since when)
        self.event_count = 0  # flips and ground contacts seen so far (each is set once: a change is a new one)
        self._near: list[Optional[tuple[str, float]]] = [None] * n_uav  # the bound it touches now, since when
        self._away = [False] * n_uav  # it has been away from both z bounds (so it did not start there)
        self._z_bounds: list[tuple[str, float, float]] = []  # (name, bound, sign of the inside)
        z = bounds[2] if len(bounds) > 2 else None
        if z is not None:
            for name, bound, sign in (("floor", z[0], 1.0), ("ceiling", z[1], -1.0)):
                if predicted_beta_m is None or abs(predicted_beta_m[2] - bound) >= CONTACT_M:
                    self._z_bounds.append((name, bound, sign))
        self.min_cos_tilt = [1.0] * n_uav  # per UAV, scenario order (see observe_attitude)
        self.max_rate2 = [0.0] * n_uav  # the largest |body rate|^2, (rad/s)^2
        self.ticks = 0
        self.violations = 0
        self.min_margin_m: Optional[float] = None
        self.settled_since_s: Optional[float] = 0.0
        self.last_t_s = 0.0
        self.final_spread_m = math.inf
        self._last: Optional[tuple[Sequence[Sequence[float]], Sequence[float]]] = None  # the last tick's betas, yaws

    def set_normals(self, normals: Optional[Sequence[int]]) -> None:
        """The normals from now on (a live lie made one more UAV a liar). Time to their
        consensus goes on from the swarm's or the former normals' (a subset of UAVs that
        agreed agrees), and is taken anew at the next tick."""
        if normals is None or (self.normals is not None and list(normals) == self.normals):
            return
        if self.normals is None:
            self.normals_settled_since_s = self.settled_since_s
        self.normals = list(normals)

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
        if self.normals:  # (None: no liar; never empty, the loader and the edits leave a normal)
            ns = self.normals_spread_m = spread([betas[k] for k in self.normals])
            if ns >= CONSENSUS_SPREAD_M:
                self.normals_settled_since_s = None
            elif self.normals_settled_since_s is None:
                self.normals_settled_since_s = t_s
        if self._z_bounds:
            self._observe_contacts(t_s, betas)
        return s, m

    def _observe_contacts(self, t_s: float, betas: Sequence[Sequence[float]]) -> None:
        for k, beta in enumerate(betas):
            near = next((name for name, b, sign in self._z_bounds if sign * (beta[2] - b) < CONTACT_M), None)
            if near is None:
                self._away[k], self._near[k] = True, None
            elif self._away[k]:
                if self._near[k] is None or self._near[k][0] != near:
                    self._near[k] = (near, t_s)
                elif self.contact[k] is None and t_s - self._near[k][1] >= CONTACT_S:
                    self.contact[k] = self._near[k]
                    self.event_count += 1

    def observe_attitude(self, states: Sequence) -> None:
        """Take one tick's states (scenario order) for the tilt and body-rate figures."""
        low, high = self.min_cos_tilt, self.max_rate2
        for k, s in enumerate(states):
            c = cos_tilt(s.quat_wxyz)
            if c < low[k]:
                low[k] = c
                if c < 0.0 and self.flip_t_s[k] is None:
                    self.flip_t_s[k] = s.t_s
                    self.event_count += 1
            p, q, r = s.rate_body_rad_s
            w2 = p * p + q * q + r * r
            if w2 > high[k]:
                high[k] = w2

    def events(self, index: int) -> dict:
        """UAV ``index``'s flip and ground contact, as :class:`corral.summary.UavResult`'s fields."""
        contact = self.contact[index]
        return {
            "flipped_at_s": self.flip_t_s[index],
            "ground_contact": contact[0] if contact else None,
            "ground_contact_at_s": contact[1] if contact else None,
        }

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
    def normals_mean_beta_m(self) -> Vec3:
        """The normals' mean beta at the last tick (all UAVs' without ``normals``), m."""
        if self._last is None or self.normals is None:
            return self.final_mean_beta_m
        betas = [self._last[0][k] for k in self.normals]
        n = len(betas)
        return tuple(sum(b[k] for b in betas) / n for k in range(3))  # type: ignore[return-value]

    @property
    def time_to_consensus_s(self) -> Optional[float]:
        return self.settled_since_s

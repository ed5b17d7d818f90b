"""A lying agent: the share it puts on its own key in place of the honest one. Pure.

An ``[[adversary]]`` of the scenario (:class:`corral.scenario.Adversary`) holds valid
credentials and lies on ``uav/<i>/share`` from ``start_s`` (simulation time) on; its own UAV
goes on flying the honest law (its commands are computed from its true state). Zenoh keys
are broadcast, so every out-neighbour hears the same lie: a *malicious* agent in W-MSR's
sense, not a two-faced Byzantine one (docs/theory.md#resilient-consensus).

The share carries the law's coordinates, so a claimed beta goes out as the p-bar a UAV at
that beta would share, ``transform.pbar_of(beta)`` per axis (beta = p - Delta; p-bar of (2)),
with the p-bar-dot said below; the tick and time stay the true ones (the lie must pass
:func:`corral.validate.check_share`, as a liar with credentials would make sure of):

- ``constant``: beta = ``value_m``; p-bar-dot 0 (a UAV that stands there);
- ``ramp``: beta = the true beta + ``rate_m_s`` (t - start_s); p-bar-dot = c(beta) times
  (the true beta-dot + rate), the rate transformed;
- ``noise``: beta = the true beta + Gaussian noise of ``sigma_m`` per axis, drawn from
  ``(seed, tick)`` alone (the same lie for the same tick in every runner, a restarted agent
  included); p-bar-dot its true one;
- ``frozen``: the share of the first tick at or after ``start_s``, again and again (p-bar,
  p-bar-dot, yaw and yaw rate frozen), the tick and time moving on.

A claimed beta is kept inside the box on a bounded axis, at least
``transform.CLAMP_FRACTION`` of the width from a wall (where the validator's p-bar bound
is: a share beyond would be rejected, and so would not lie at all); a ramp that reaches it
stays there, its p-bar-dot then 0. Yaw is the true one except when frozen. A liar's agent
restarted by ``corral up --restart`` lies again from its first share (``frozen``: it freezes
anew there); its UAV rejoins at its true p-bar (agents.process).
"""

from __future__ import annotations

import random
from typing import Optional

from corral.messages import Share
from corral.scenario import Adversary, Scenario
from corral.transform import CLAMP_FRACTION, Bounds, beta_of, c_of, pbar_of

Vec3 = tuple[float, float, float]
START_TOLERANCE_S = 1e-9  # a tick's stamp tick * period may fall an ulp short of start_s


def adversary_of(scenario: Scenario, uav_id: int) -> Optional[Adversary]:
    """UAV ``uav_id``'s ``[[adversary]]`` in ``scenario``, or None (an honest agent)."""
    return next((a for a in scenario.adversary if a.id == uav_id), None)


def _inside(beta_m: float, bounds: Bounds) -> tuple[float, bool]:
    """(``beta_m`` kept inside the box as the module docstring says, whether it was moved)."""
    if bounds is None:
        return beta_m, False
    lower, upper = bounds
    margin = CLAMP_FRACTION * (upper - lower)
    if beta_m < lower + margin:
        return lower + margin, True
    if beta_m > upper - margin:
        return upper - margin, True
    return beta_m, False


class Liar:
    """The lie of one adversary: :meth:`lie` maps each honest share to the one sent."""

    def __init__(self, adversary: Adversary, bounds: tuple[Bounds, Bounds, Bounds]) -> None:
        self.adversary, self.bounds = adversary, bounds
        self.frozen: Optional[Share] = None
        self.lies = 0  # shares sent that were not the honest one

    def lying(self, share: Share) -> bool:
        """Whether the share of this tick goes out as a lie (from ``start_s`` on)."""
        return share.t_s >= self.adversary.start_s - START_TOLERANCE_S

    def lie(self, share: Share) -> Share:
        """The share to send in place of the honest ``share`` (itself before ``start_s``)."""
        if not self.lying(share):
            return share
        self.lies += 1
        adv, bounds = self.adversary, self.bounds
        kind = adv.kind
        if kind == "frozen":
            if self.frozen is None:
                self.frozen = share
            f = self.frozen
            return Share(share.tick, share.t_s, f.pbar, f.pbar_dot, f.yaw_rad, f.yaw_rate_rad_s)
        betas = [beta_of(share.pbar[k], bounds[k]) for k in range(3)]
        if kind == "constant":
            claimed = [_inside(adv.value_m[k], bounds[k])[0] for k in range(3)]  # type: ignore[index]
            pbar = tuple(pbar_of(claimed[k], bounds[k]) for k in range(3))
            return Share(share.tick, share.t_s, pbar, (0.0, 0.0, 0.0), share.yaw_rad, share.yaw_rate_rad_s)
        if kind == "ramp":
            rate = adv.rate_m_s
            since_s = max(0.0, share.t_s - adv.start_s)
            pbar_l, pbar_dot_l = [], []
            for k in range(3):
                beta, clamped = _inside(betas[k] + rate[k] * since_s, bounds[k])  # type: ignore[index]
                pbar_l.append(pbar_of(beta, bounds[k]))
                # the true beta-dot is p-bar-dot / c at the true beta; the claim moves at beta-dot + rate
                true_rate = share.pbar_dot[k] / c_of(betas[k], bounds[k])  # (c = 1 on an unbounded axis)
                pbar_dot_l.append(0.0 if clamped else c_of(beta, bounds[k]) * (true_rate + rate[k]))  # type: ignore[index]
            return Share(share.tick, share.t_s, tuple(pbar_l), tuple(pbar_dot_l), share.yaw_rad, share.yaw_rate_rad_s)
        # noise
        rng = random.Random(f"{adv.seed}:{share.tick}")
        sigma = adv.sigma_m
        pbar = tuple(pbar_of(_inside(betas[k] + rng.gauss(0.0, sigma), bounds[k])[0], bounds[k]) for k in range(3))
        return Share(share.tick, share.t_s, pbar, share.pbar_dot, share.yaw_rad, share.yaw_rate_rad_s)

"""How much link delay the position loop tolerates, from the gains and the vehicle (pure).

Near its reference the law (6)-(8) makes each axis' error e = p-bar - p-bar_d obey

    e'' = u,   u = -(q_p + lambda_p) e' - q_p lambda_p e         (poles -q_p and -lambda_p)

(the division by c in (6) and the plant's multiplication by c cancel to first order, so
every axis is the same, bounded or not). Between the measurement and the acceleration the
vehicle gives lie the link's round trip tau, the loop's own tick (a command flies from the
next tick and is held one period: 1.5 periods) and the onboard attitude controller, whose
tilt follows its set-point through s^2 + R s + R A (plant/onboard.py: R = 100, A = 20 1/s;
poles at 27.6 and 72.4 rad/s). The loop gain is

    L(s) = ((q_p + lambda_p) s + q_p lambda_p) / s^2 * R A / (s^2 + R s + R A) * e^(-s (1.5 h + tau)).

At its crossover w_c (|L| = 1, found by bisection) the phase margin without the link is
PM = atan2((q_p + lambda_p) w_c, q_p lambda_p) - arg(attitude) - 1.5 h w_c, and the loop stays
stable while the round trip tau < PM / w_c: the link's delay margin, half of it each way.

With the agents' prediction (agents/predictor.py) the link's delay leaves the loop, to the
accuracy of the prediction; what bounds it then is the watchdog, which flies no command
answering a state older than ``[failsafe] max_age_s``: a round trip of at most max_age_s less
one period. Measured against both in docs/design.md#the-watchdog.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

from corral.scenario import Scenario

# plant/onboard.py's attitude controller (tests/test_predictor.py holds them equal)
ANGLE_GAIN_1_S = 20.0
RATE_GAIN_1_S = 100.0
OWN_PERIODS = 1.5  # a command flies from the next tick and is held one period


class LoopMargin(NamedTuple):
    """One UAV's position loop: crossover, phase margin and delay margins."""

    uav_id: int
    crossover_rad_s: float
    phase_margin_deg: float  # with the loop's own lags, before the link's
    link_margin_s: float  # round trip of the link, without prediction, s
    predicted_link_margin_s: float  # round trip of the link, with the agents' prediction (the watchdog's bound), s


def attitude_response(w_rad_s: float) -> complex:
    """The onboard attitude controller's tilt per set-point at frequency ``w_rad_s``."""
    s = 1j * w_rad_s
    ra = RATE_GAIN_1_S * ANGLE_GAIN_1_S
    return ra / (s * s + RATE_GAIN_1_S * s + ra)


def position_loop_margin(lambda_p: float, q_p: float, period_s: float) -> tuple[float, float, float]:
    """(crossover rad/s, phase margin rad, link delay margin s: a round trip) of one axis'
    loop with its own lags (module docstring); the margin is 0 where there is none left."""
    kd, kp = q_p + lambda_p, q_p * lambda_p

    def gain(w: float) -> float:
        return abs(kd * 1j * w + kp) * abs(attitude_response(w)) / (w * w)

    lo, hi = 1e-6, 1e6  # |L| falls from above 1 to below 1 once: bisect on a log scale
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if gain(mid) > 1.0 else (lo, mid)
    w = math.sqrt(lo * hi)
    pm = math.atan2(kd * w, kp) + cmath.phase(attitude_response(w)) - OWN_PERIODS * period_s * w
    return w, pm, max(0.0, pm / w)


def margins(scenario: Scenario) -> list[LoopMargin]:
    """Every UAV's :class:`LoopMargin` in ``scenario`` (its own gains)."""
    h = scenario.control_period_s
    out = []
    for u in scenario.uav:
        g = scenario.gains_of(u)
        w, pm, tau = position_loop_margin(g.lambda_p, g.q_p, h)
        out.append(LoopMargin(u.id, w, math.degrees(pm), tau, max(0.0, scenario.failsafe.max_age_s - h)))
    return out


def link_delay_report(scenario: Scenario, delay_each_way_ms: float) -> dict:
    """What ``corral check --link-delay-ms MS`` reports: per UAV the margins, and whether a
    delay of ``delay_each_way_ms`` each way on every link is inside them (the smallest UAV's)."""
    rows = margins(scenario)
    rtt_s = 2.0 * delay_each_way_ms / 1e3
    without = min(r.link_margin_s for r in rows)
    with_prediction = min(r.predicted_link_margin_s for r in rows)
    return {
        "link_delay_ms": delay_each_way_ms,
        "round_trip_s": rtt_s,
        "margin_each_way_ms": {"without_prediction": 500.0 * without, "with_prediction": 500.0 * with_prediction},
        "inside_without_prediction": rtt_s < without,
        "inside_with_prediction": rtt_s < with_prediction,
        "prediction": scenario.control.delay_prediction,
        "uav": [r._asdict() for r in rows],
    }

"""How much link delay the position loop tolerates, from the gains and the vehicle (pure).

Near its reference the law (6)-(8) makes each axis of UAV i obey, in p-bar (the division by
c in (6) and the plant's multiplication by c cancel to first order, so every axis is the same,
bounded or not), with its neighbours' p-bar held (they move slower than the loop):

    x'' = u,   e = x - p-bar_d,   p-bar_d' = -k1 d x,   p-bar_d'' = -k1 d x'
    u = p-bar_d'' - q_p (lambda_p e + e') - lambda_p e'

where x is its own p-bar and d = sum_j a_ij its in-weight: the reference (3a) feeds the own
measured position back too. So u = -C(s) x with

    C(s) = (k1 d + q_p + lambda_p) s + (q_p lambda_p + (q_p + lambda_p) k1 d) + q_p lambda_p k1 d / s.

The neighbours do move, and every UAV's loop is delayed alike: decomposed into the modes of
L-bar = diag(k1) L (exact where every UAV has the same lambda_p and q_p), mode mu obeys the same
loop with k1 d replaced by mu, the neighbours' shares taken as delayed as the own state. The
margin is the smallest over the nonzero eigenvalues mu (a directed ring of 4: mu = 1 - i, 2,
1 + i; its alternating mode, mu = 2, is the worst) and over the UAVs' own gains.

Between the measurement and the acceleration the vehicle gives lie the link's round trip
tau, the loop's own tick (a command flies from the next tick and is held one period: 1.5
periods) and the onboard attitude controller, whose tilt follows its set-point through
A(s) = R A' / (s^2 + R s + R A') (corral/plant/onboard.py: R = 100, A' = 20 1/s; poles at 27.6 and
72.4 rad/s). The loop gain is L(s) = C(s) A(s) e^(-s (1.5 h + tau)) / s^2.

At its crossover w_c (|L| = 1, found by bisection) the phase margin without the link is
PM = arg C(j w_c) + arg A(j w_c) - 1.5 h w_c, and the loop stays stable while the round trip
tau < PM / w_c: the link's delay margin, half of it each way.

With the agents' prediction (corral/agents/predictor.py) the link's delay leaves the loop, to the
accuracy of the prediction; what bounds it then is the watchdog, which flies no command
answering a state older than ``[failsafe] max_age_s``: a round trip of at most max_age_s less
one period. Measured against both in docs/design.md#the-watchdog.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

import numpy as np

from corral import graph as G
from corral.scenario import Scenario

# corral/plant/onboard.py's attitude controller (tests/test_predictor.py holds them equal)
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


def position_loop_margin(
    lambda_p: float, q_p: float, period_s: float, k1_in: float = 0.0
) -> tuple[float, float, float]:
    """(crossover rad/s, phase margin rad, link delay margin s: a round trip) of one axis'
    loop with its own lags (module docstring); ``k1_in`` = k1 times the in-weight sum_j a_ij.
    The margin is 0 where there is none left."""
    kd, kp, kr = q_p + lambda_p + k1_in, q_p * lambda_p + (q_p + lambda_p) * k1_in, q_p * lambda_p * k1_in

    def loop(w: float) -> complex:  # C(jw) A(jw) / (jw)^2, without the delays
        s = 1j * w
        return (kd * s + kp + kr / s) * attitude_response(w) / (s * s)

    lo, hi = 1e-6, 1e6  # |L| falls from above 1 to below 1 once: bisect on a log scale
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if abs(loop(mid)) > 1.0 else (lo, mid)
    w = math.sqrt(lo * hi)
    pm = math.pi + cmath.phase(loop(w)) - OWN_PERIODS * period_s * w
    pm = (pm + math.pi) % (2.0 * math.pi) - math.pi
    return w, pm, max(0.0, pm / w)


def margins(scenario: Scenario) -> list[LoopMargin]:
    """Every UAV's :class:`LoopMargin` in ``scenario`` (its own gains)."""
    h = scenario.control_period_s
    graph = G.Graph.of(scenario.ids, [(e.from_, e.to, e.weight) for e in scenario.edge])
    lbar = np.diag([scenario.gains_of(u).k1 for u in scenario.uav]) @ G.laplacian(graph)
    eig = np.linalg.eigvals(lbar)
    modes = [complex(mu) for mu in eig if abs(mu) > 1e-9] or [0.0]  # (one UAV, or no edge: its own loop)
    out = []
    for u in scenario.uav:
        g = scenario.gains_of(u)
        w, pm, tau = min((position_loop_margin(g.lambda_p, g.q_p, h, mu) for mu in modes), key=lambda m: m[2])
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

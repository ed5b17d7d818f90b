"""The position loop's delay margin (corral.theory.delay_margin), pure: the frequency-domain figure
against a time-domain simulation of the same linear loop, and the report of corral check."""

from __future__ import annotations

import math
from collections import deque

import pytest

from corral.plant import onboard
from corral.scenario import load
from corral.theory import delay_margin as dm

from conftest import TOPOLOGIES


def test_the_attitude_gains_are_the_vehicle_s():
    assert (dm.ANGLE_GAIN_1_S, dm.RATE_GAIN_1_S) == (onboard.ANGLE_GAIN_1_S, onboard.RATE_GAIN_1_S)


def grows(lambda_p: float, q_p: float, k1_in: float, period_s: float, link_s: float, t_end_s: float = 30.0) -> bool:
    """Simulate the module docstring's loop in time: x'' = the tilt, which follows
    u = p-bar_d'' - q_p (lambda_p e + e') - lambda_p e' (e = x - p-bar_d, p-bar_d' = -k1_in x)
    through the attitude's s^2 + R s + R A, u delayed by 1.5 periods and the link's round trip;
    True when the error ends larger than it started."""
    dt = 1e-4
    r, a = dm.RATE_GAIN_1_S, dm.ANGLE_GAIN_1_S
    line = deque([0.0] * max(1, round((dm.OWN_PERIODS * period_s + link_s) / dt)))
    x, v, pd, tilt, tilt_rate = 1.0, 0.0, 0.0, 0.0, 0.0
    for _ in range(round(t_end_s / dt)):
        e, e_dot = x - pd, v + k1_in * x
        line.append(-k1_in * v - q_p * (lambda_p * e + e_dot) - lambda_p * e_dot)
        u = line.popleft()
        tilt_acc = r * a * (u - tilt) - r * tilt_rate
        tilt_rate += dt * tilt_acc
        tilt += dt * tilt_rate
        pd += dt * -k1_in * x
        v += dt * tilt
        x += dt * v
    return abs(x) + abs(v) > 1.0


@pytest.mark.parametrize(
    ("lambda_p", "q_p", "k1_in"), [(3.0, 2.0, 1.0), (3.0, 2.0, 2.0), (3.0, 2.0, 0.0), (20.0, 2.0, 0.4), (1.0, 1.0, 2.0)]
)
def test_the_margin_is_where_the_linear_loop_turns_unstable(lambda_p, q_p, k1_in):
    period_s = 0.01
    w, pm, margin = dm.position_loop_margin(lambda_p, q_p, period_s, k1_in)
    kd, kp, kr = q_p + lambda_p + k1_in, q_p * lambda_p + (q_p + lambda_p) * k1_in, q_p * lambda_p * k1_in
    s = 1j * w
    assert abs((kd * s + kp + kr / s) * dm.attitude_response(w) / s**2) == pytest.approx(1.0, rel=1e-9)
    assert margin > 0.0 and pm == pytest.approx(margin * w)
    assert not grows(lambda_p, q_p, k1_in, period_s, 0.8 * margin)
    assert grows(lambda_p, q_p, k1_in, period_s, 1.2 * margin)


def test_corral_check_s_report_for_paper_sim():
    """paper-sim's gains (lambda_p 3, q_p 2, k1 1) on its directed ring: the worst mode is the
    alternating one (mu = 2), crossover near 6.9 rad/s, about 58 ms each way without
    prediction; with it the watchdog's max_age_s bounds the round trip (0.5 s less a period)."""
    report = dm.link_delay_report(load(TOPOLOGIES / "paper-sim.toml"), 150.0)
    assert report["margin_each_way_ms"]["without_prediction"] == pytest.approx(58.0, abs=2.0)
    assert report["margin_each_way_ms"]["with_prediction"] == pytest.approx(245.0)
    assert report["inside_with_prediction"] and not report["inside_without_prediction"]
    assert all(math.isclose(r["crossover_rad_s"], 6.89, abs_tol=0.05) for r in report["uav"])
    assert len(report["uav"]) == 4 and report["prediction"] == "on"

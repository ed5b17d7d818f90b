"""The position loop's delay margin (corral.delay_margin), pure: the frequency-domain figure
against a time-domain simulation of the same linear loop, and the report of corral check."""

from __future__ import annotations

import math
from collections import deque

import pytest

from corral import delay_margin as dm
from corral.scenario import load
from plant import onboard

from conftest import TOPOLOGIES


def test_the_attitude_gains_are_the_vehicle_s():
    assert (dm.ANGLE_GAIN_1_S, dm.RATE_GAIN_1_S) == (onboard.ANGLE_GAIN_1_S, onboard.RATE_GAIN_1_S)


def grows(lambda_p: float, q_p: float, period_s: float, link_s: float, t_end_s: float = 30.0) -> bool:
    """Simulate e'' = tilt, the tilt following u = -(q_p + lambda_p) e' - q_p lambda_p e through
    the attitude's s^2 + R s + R A, u delayed by 1.5 periods and the link's round trip; True
    when the error ends larger than it started."""
    dt = 1e-4
    kd, kp = q_p + lambda_p, q_p * lambda_p
    r, a = dm.RATE_GAIN_1_S, dm.ANGLE_GAIN_1_S
    line = deque([0.0] * max(1, round((dm.OWN_PERIODS * period_s + link_s) / dt)))
    e, v, tilt, tilt_rate = 1.0, 0.0, 0.0, 0.0
    for _ in range(round(t_end_s / dt)):
        line.append(-kd * v - kp * e)
        u = line.popleft()
        tilt_acc = r * a * (u - tilt) - r * tilt_rate
        tilt_rate += dt * tilt_acc
        tilt += dt * tilt_rate
        v += dt * tilt
        e += dt * v
    return abs(e) + abs(v) / kd > 1.0


@pytest.mark.parametrize(("lambda_p", "q_p"), [(3.0, 2.0), (20.0, 2.0), (1.0, 1.0)])
def test_the_margin_is_where_the_linear_loop_turns_unstable(lambda_p, q_p):
    period_s = 0.01
    w, pm, margin = dm.position_loop_margin(lambda_p, q_p, period_s)
    kd, kp = q_p + lambda_p, q_p * lambda_p
    assert abs(kd * 1j * w + kp) * abs(dm.attitude_response(w)) / w**2 == pytest.approx(1.0, rel=1e-9)
    assert margin > 0.0 and pm == pytest.approx(margin * w)
    assert not grows(lambda_p, q_p, period_s, 0.8 * margin)
    assert grows(lambda_p, q_p, period_s, 1.2 * margin)


def test_corral_check_s_report_for_paper_sim():
    """paper-sim's gains (lambda_p 3, q_p 2): crossover near 5 rad/s, about 100 ms each way
    without prediction; with it the watchdog's max_age_s bounds the round trip (0.5 s less a period)."""
    report = dm.link_delay_report(load(TOPOLOGIES / "paper-sim.toml"), 150.0)
    assert report["margin_each_way_ms"]["without_prediction"] == pytest.approx(100.0, abs=5.0)
    assert report["margin_each_way_ms"]["with_prediction"] == pytest.approx(245.0)
    assert report["inside_with_prediction"] and not report["inside_without_prediction"]
    assert all(math.isclose(r["crossover_rad_s"], 5.04, abs_tol=0.05) for r in report["uav"])
    assert len(report["uav"]) == 4 and report["prediction"] == "on"

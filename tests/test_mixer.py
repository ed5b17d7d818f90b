"""The X mixer: layout and signs, exact inverse when nothing clips, limits always hold."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from corral.plant.mixer import MOTOR_POSITIONS_ARM, MOTOR_SPIN_SIGN, clipped_wrench, motor_thrusts, wrench
from corral.vehicle import CRAZYFLIE2

P = CRAZYFLIE2
F_MAX = P.max_thrust_per_motor_n


def close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= 1e-12 * scale + 1e-15


def test_one_motor_wrench_matches_layout() -> None:
    """Motor k alone: thrust f at (x_k, y_k) gives (y f, -x f) and -k * spin * f about z."""
    for k, ((x_arm, y_arm), spin) in enumerate(zip(MOTOR_POSITIONS_ARM, MOTOR_SPIN_SIGN)):
        f = [0.0] * 4
        f[k] = 0.1
        thrust, (tx, ty, tz) = wrench(tuple(f), P)
        assert thrust == pytest.approx(0.1)
        assert tx == pytest.approx(y_arm * P.arm_m * 0.1)
        assert ty == pytest.approx(-x_arm * P.arm_m * 0.1)
        assert tz == pytest.approx(-spin * P.yaw_torque_per_thrust_m * 0.1)


def test_signs_in_words() -> None:
    """More thrust on the left motors (M3, M4) lowers the right side (+roll about body x);
    on the rear ones (M2, M3) lowers the nose (+pitch about body y, y pointing left); on
    the clockwise ones (M2, M4) turns the body counter-clockwise (+yaw about body z)."""
    base = 0.05
    _, (tx, _, _) = wrench((base, base, base + 0.01, base + 0.01), P)
    _, (_, ty, _) = wrench((base, base + 0.01, base + 0.01, base), P)
    _, (_, _, tz) = wrench((base, base + 0.01, base, base + 0.01), P)
    assert tx > 0.0 and ty > 0.0 and tz > 0.0


def test_hover_splits_evenly() -> None:
    f = motor_thrusts(P.hover_thrust_n, (0.0, 0.0, 0.0), P)
    assert f == pytest.approx((P.hover_thrust_n / 4,) * 4, abs=1e-15)


def test_matches_crazyflie_firmware_force_torque_distribution() -> None:
    """powerDistributionForceTorque: m_k = T/4 -+ roll/(4a) -+ pitch/(4a) -+ yaw/(4k)."""
    thrust, tau = 0.3, (1e-3, -5e-4, 2e-5)
    r = 0.25 * tau[0] / P.arm_m
    p = 0.25 * tau[1] / P.arm_m
    y = 0.25 * tau[2] / P.yaw_torque_per_thrust_m
    t = 0.25 * thrust
    expected = (t - r - p - y, t - r + p + y, t + r + p - y, t + r - p + y)
    assert motor_thrusts(thrust, tau, P) == pytest.approx(expected, abs=1e-15)


def test_clipping_and_non_finite() -> None:
    f = motor_thrusts(1.0, (0.05, 0.0, 0.0), P)  # far beyond the motors
    assert f == (0.0, 0.0, F_MAX, F_MAX)
    assert motor_thrusts(-1.0, (0.0, 0.0, 0.0), P) == (0.0, 0.0, 0.0, 0.0)
    assert motor_thrusts(math.nan, (0.0, 0.0, 0.0), P) == (0.0, 0.0, 0.0, 0.0)
    assert motor_thrusts(math.inf, (0.0, 0.0, 0.0), P) == (F_MAX,) * 4
    f, thrust, (tx, ty, tz) = clipped_wrench(1.0, (0.05, 0.0, 0.0), P)
    assert thrust == pytest.approx(2 * F_MAX) and tx == pytest.approx(2 * F_MAX * P.arm_m)
    assert ty == pytest.approx(0.0, abs=1e-18) and tz == pytest.approx(0.0, abs=1e-18)


def test_full_thrust_keeps_the_moment() -> None:
    """Capping: at full collective a moderate moment is produced exactly, thrust gives way."""
    tau = (2e-3, -1e-3, 5e-4)
    f, thrust, torque = clipped_wrench(4 * F_MAX, tau, P)
    assert max(f) == pytest.approx(F_MAX) and min(f) > 0.0
    assert torque == pytest.approx(tau, rel=1e-12)
    assert thrust < 4 * F_MAX


motor = st.floats(min_value=0.0, max_value=F_MAX)
anything = st.floats(allow_nan=True, allow_infinity=True)


@given(st.tuples(motor, motor, motor, motor))
def test_motor_thrusts_inverts_wrench(f: tuple[float, float, float, float]) -> None:
    thrust, tau = wrench(f, P)
    back = motor_thrusts(thrust, tau, P)
    for a, b in zip(back, f):
        assert abs(a - b) <= 1e-12


@given(
    st.floats(min_value=0.1, max_value=0.5),
    st.floats(min_value=-2e-3, max_value=2e-3),
    st.floats(min_value=-2e-3, max_value=2e-3),
    st.floats(min_value=-1e-4, max_value=1e-4),
)
def test_wrench_recovers_demand_within_limits(thrust: float, tx: float, ty: float, tz: float) -> None:
    a, k = P.arm_m, P.yaw_torque_per_thrust_m
    x, y, z = 0.25 * tx / a, 0.25 * ty / a, 0.25 * tz / k
    unclipped = (
        0.25 * thrust - x - y - z,
        0.25 * thrust - x + y + z,
        0.25 * thrust + x + y - z,
        0.25 * thrust + x - y + z,
    )
    assume(all(0.0 <= u <= F_MAX for u in unclipped))
    got_thrust, (gx, gy, gz) = wrench(motor_thrusts(thrust, (tx, ty, tz), P), P)
    assert abs(got_thrust - thrust) <= 1e-15
    assert abs(gx - tx) <= 1e-17 and abs(gy - ty) <= 1e-17
    assert abs(gz - tz) <= 1e-18


@settings(max_examples=300)
@given(anything, anything, anything, anything)
def test_every_motor_within_limits_always(thrust: float, tx: float, ty: float, tz: float) -> None:
    f = motor_thrusts(thrust, (tx, ty, tz), P)
    assert len(f) == 4
    assert all(0.0 <= fk <= F_MAX for fk in f)
    got_thrust, torque = wrench(f, P)
    assert 0.0 <= got_thrust <= 4 * F_MAX
    assert all(math.isfinite(t) for t in torque)

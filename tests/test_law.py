"""The law against the paper: derivatives, (8), (10), the command filter, omega^T p-bar_d."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from corral import graph as g
from corral.agents import law
from corral.agents.controller import from_scenario
from corral.messages import TorqueCommand
from corral.offsets import CircleOffset, ConstantOffset, Transition, offset_at
from corral.plant.ideal import IdealPlant
from corral.rotation import (
    body_rates_from_euler,
    body_z,
    euler_from_quat,
    euler_rates_from_body,
    quat_from_euler,
    wrap_angle,
)
from corral.scenario import load
from corral.theory.prediction import scenario_graph
from corral.transform import axis_kinematics, beta_of, c_of, dc_of, pbar_of

from conftest import TOPOLOGIES

bounds_st = st.tuples(st.floats(-10, 5), st.floats(0.5, 10)).map(lambda lw: (lw[0], lw[0] + lw[1]))


@given(bounds_st, st.floats(0.02, 0.98))
def test_transform_derivatives_by_finite_differences(bounds, frac):
    lower, upper = bounds
    beta = lower + frac * (upper - lower)
    h = 1e-6 * (upper - lower)
    fd_c = (pbar_of(beta + h, bounds) - pbar_of(beta - h, bounds)) / (2 * h)
    fd_dc = (c_of(beta + h, bounds) - c_of(beta - h, bounds)) / (2 * h)
    assert c_of(beta, bounds) == pytest.approx(fd_c, rel=1e-6)
    assert dc_of(beta, bounds) == pytest.approx(fd_dc, rel=1e-5, abs=1e-6 * c_of(beta, bounds) ** 2)
    assert beta_of(pbar_of(beta, bounds), bounds) == pytest.approx(beta, abs=1e-12 * (upper - lower) + 1e-12)


def test_inverse_transform_does_not_overflow():
    assert beta_of(800.0, (0.0, 4.0)) == 4.0 and beta_of(-800.0, (0.0, 4.0)) == 0.0


@settings(max_examples=200)
@given(
    bounds_st,
    st.floats(0.2, 0.8),
    st.floats(-1, 1),
    st.floats(-2, 2),
    st.floats(0.0, 0.5),
    st.floats(-1, 1),
    st.floats(0, 6.3),
    st.floats(0, 10),
)
def test_eta_is_the_second_derivative_of_pbar(bounds, frac, v0, a0, radius, rate, phase, t0):
    """Along nu(t) = nu0 + v0 t + a0 t^2 / 2 with a circle offset: p-bar-ddot = c nu-ddot + eta (4)."""
    lower, upper = bounds
    offset = CircleOffset(radius=radius * (upper - lower) * 0.2, rate=rate, phase=phase)
    d0 = offset_at(offset, t0).value[0]
    nu0 = lower + frac * (upper - lower) + d0

    def at(t):
        nu = nu0 + v0 * (t - t0) + 0.5 * a0 * (t - t0) ** 2
        dnu = v0 + a0 * (t - t0)
        d = offset_at(offset, t)
        return axis_kinematics(nu, dnu, d.value[0], d.rate[0], d.accel[0], bounds)

    h = 1e-4
    beta, pbar, pbar_dot, c, eta = at(t0)
    assume(min(beta - lower, upper - beta) > 0.05 * (upper - lower))
    fd1 = (at(t0 + h)[1] - at(t0 - h)[1]) / (2 * h)
    fd2 = (at(t0 + h)[1] - 2 * pbar + at(t0 - h)[1]) / (h * h)
    assert pbar_dot == pytest.approx(fd1, rel=1e-5, abs=1e-6)
    assert c * a0 + eta == pytest.approx(fd2, rel=2e-3, abs=2e-3 * (1 + abs(c)))


def test_eta_uses_delta_ddot_not_delta_dot():
    """A constant-speed offset has Delta-dot != 0, Delta-ddot = 0: eta must vanish at rest in beta."""
    bounds = (0.0, 4.0)
    # beta-dot = nu-dot - Delta-dot = 0 and Delta-ddot = 0  =>  eta = 0
    _, _, _, _, eta = axis_kinematics(2.5, 0.7, 0.5, 0.7, 0.0, bounds)
    assert eta == 0.0
    _, _, _, c, eta = axis_kinematics(2.5, 0.0, 0.5, 0.0, 0.3, bounds)
    assert eta == pytest.approx(-c * 0.3)


@settings(max_examples=300)
@given(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.05, 40), st.floats(-math.pi, math.pi))
def test_tilt_from_8_points_thrust_along_alpha(ax, ay, az, yaw_d):
    thrust, roll_d, pitch_d = law.thrust_and_tilt((ax, ay, az), yaw_d, 0.027, 1e9)
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    rbar = body_z(quat_from_euler(roll_d, pitch_d, yaw_d))
    np.testing.assert_allclose(rbar, (ax / norm, ay / norm, az / norm), atol=1e-9)
    assert thrust == pytest.approx(0.027 * norm)


def test_thrust_is_bounded_and_alpha_z_floored():
    alpha = law.virtual_control(
        (0.0, 0.0, 5.0),
        (0.0, 0.0, 0.0),
        (1.0, 1.0, 1.0),
        (0.0, 0.0, 0.0),
        [0.0, 0.0, -5.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        3.0,
        2.0,
        alpha_z_min_m_s2=2.0,
    )
    assert alpha[2] == 2.0  # the law asks for -g - 45 m/s^2 down; a quadrotor cannot
    thrust, _, _ = law.thrust_and_tilt((0.0, 0.0, 100.0), 0.0, 0.027, 0.6)
    assert thrust == 0.6


@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.1, 3.1), st.tuples(*[st.floats(-5, 5)] * 3))
def test_euler_quaternion_and_rates_round_trip(roll, pitch, yaw, rates):
    q = quat_from_euler(roll, pitch, yaw)
    assert sum(x * x for x in q) == pytest.approx(1.0)
    np.testing.assert_allclose(euler_from_quat(q), (roll, pitch, yaw), atol=1e-9)
    body = body_rates_from_euler((roll, pitch, yaw), rates)
    np.testing.assert_allclose(euler_rates_from_body((roll, pitch, yaw), body), rates, atol=1e-9)


def test_torque_10_on_the_model_gives_the_designed_error_dynamics():
    """With gamma-ddot = f + J^-1 tau (model (1)), (10) makes s-dot = -K s - ... : check one step."""
    inertia = (2.4e-5, 2.4e-5, 3.2e-5)
    euler, rate = (0.1, -0.05, 0.3), (0.2, 0.1, -0.4)
    euler_d, rate_d, acc_d = (0.0, 0.0, 0.2), (0.0, 0.0, 0.1), (0.0, 0.0, 0.0)
    gain, lam = 7.0, 10.0
    tau = law.torque(euler, rate, euler_d, rate_d, acc_d, gain, lam, inertia)
    ix, iy, iz = inertia
    f = ((iy - iz) / ix * rate[1] * rate[2], (iz - ix) / iy * rate[0] * rate[2], (ix - iy) / iz * rate[1] * rate[0])
    accel = [f[k] + tau[k] / inertia[k] for k in range(3)]
    for k in range(3):
        e, de = euler[k] - euler_d[k], rate[k] - rate_d[k]
        s = lam * e + de
        s_dot = lam * de + accel[k] - acc_d[k]
        assert s_dot == pytest.approx(-gain * s, rel=1e-9)


def test_attitude_gain_is_the_papers_expression():
    t, c, m = 0.3, 4.0, 0.027
    expect = 9 * t * t * c * c / (2 * 10.0**2 * 2.0 * m * m) + 0.5
    assert law.attitude_gain(t, c, m, 10.0, 2.0, 0.5) == pytest.approx(expect)


@pytest.mark.parametrize("dt", [0.004, 0.001])
def test_command_filter_tracks_a_sinusoids_derivatives(dt):
    f = law.CommandFilter(2 * math.pi * 8.0)
    w = 1.5
    worst_rate = worst_acc = 0.0
    for k in range(int(6.0 / dt)):
        t = k * dt
        rate, acc = f.update(0.3 * math.sin(w * t), dt if k else 0.0)
        if t > 2.0:
            worst_rate = max(worst_rate, abs(rate - 0.3 * w * math.cos(w * t)))
            worst_acc = max(worst_acc, abs(acc + 0.3 * w * w * math.sin(w * t)))
    # the filter lags by ~2/omega = 40 ms: errors ~ (amplitude * w^2 * lag) and below
    assert worst_rate < 0.3 * w * w * 0.05
    assert worst_acc < 0.3 * w**3 * 0.06


def test_transition_offsets_are_smooth():
    old = ConstantOffset(value=(1.0, 0.0, 0.0))
    new = CircleOffset(radius=0.5, rate=0.4, phase=1.0)
    tr = Transition(old, new, start_s=2.0, duration_s=3.0)
    assert offset_at(tr, 1.0) == offset_at(old, 1.0)
    assert offset_at(tr, 6.0) == offset_at(new, 6.0)
    h = 1e-5
    for t in np.linspace(1.5, 5.5, 41):
        a = offset_at(tr, t)
        fd = [(offset_at(tr, t + h).value[k] - offset_at(tr, t - h).value[k]) / (2 * h) for k in range(3)]
        fd2 = [(offset_at(tr, t + h).rate[k] - offset_at(tr, t - h).rate[k]) / (2 * h) for k in range(3)]
        np.testing.assert_allclose(a.rate, fd, atol=1e-6)
        np.testing.assert_allclose(a.accel, fd2, atol=1e-4)


@pytest.mark.parametrize("name", ["paper-sim", "paper-sim-leader", "swarm-12-weighted"])
def test_omega_weighted_reference_is_conserved_without_delay(name):
    """omega^T p-bar_d(t) = omega^T p-bar_d(0) at every tick of a lockstep run (Euler on (3a));
    the paper's law (governor off: its reference shaping would move the point, by design)."""
    s = load(TOPOLOGIES / f"{name}.toml")
    s = msgspec.structs.replace(s, control=msgspec.structs.replace(s.control, governor="off"))
    w = g.omega(scenario_graph(s), [s.gains_of(u).k1 for u in s.uav])
    plant = IdealPlant(s)
    ctrls = [from_scenario(s, k, rigid_body=False) for k in range(len(s.uav))]
    first = np.asarray([c.pbar_d for c in ctrls])
    start = w @ first
    for _ in range(500):
        states = plant.states()
        shares = {c.uav_id: c.share(x) for c, x in zip(ctrls, states)}
        for k, (c, x) in enumerate(zip(ctrls, states)):
            cmd = c.command(x, shares)
            assert isinstance(cmd, TorqueCommand)
            plant.apply(k, cmd)
        plant.step()
        now = w @ np.asarray([c.pbar_d for c in ctrls])
        np.testing.assert_allclose(now, start, atol=1e-12)
    assert np.abs(np.asarray([c.pbar_d for c in ctrls]) - first).max() > 0.05  # the references did move


def _spec_commands(s, index, ticks):
    """The commands of UAV ``index`` composed from agents.law's functions (the spec)."""
    from corral.vehicle import vehicle_params

    uav, g, ctl = s.uav[index], s.gains_of(s.uav[index]), s.control
    veh, bounds = vehicle_params(s.vehicle), s.box.bounds
    neighbours = {e.from_: e.weight for e in s.edge if e.to == uav.id}
    pbar_d, yaw_d = list(uav.reference), uav.yaw_reference
    rate, yaw_rate, t_last = [0.0, 0.0, 0.0], 0.0, None
    omega = 2 * math.pi * ctl.command_filter_hz
    filters = (law.CommandFilter(omega), law.CommandFilter(omega))
    gain_max = ctl.attitude_gain_period_max / s.control_period_s - g.lambda_gamma
    for state, shares in ticks:
        dt = 0.0 if t_last is None else state.t_s - t_last
        t_last = state.t_s
        pbar_d = [p + dt * r for p, r in zip(pbar_d, rate)]
        yaw_d += dt * yaw_rate
        d = offset_at(uav.offset, state.t_s)
        kin = [
            axis_kinematics(state.pos_world_m[k], state.vel_world_m_s[k], d.value[k], d.rate[k], d.accel[k], bounds[k])
            for k in range(3)
        ]
        _, pbar, pbar_dot, c, eta = (tuple(col) for col in zip(*kin))
        euler = euler_from_quat(state.quat_wxyz)
        euler_rate = euler_rates_from_body(euler, state.rate_body_rad_s)
        nb = [(w, shares[j]) for j, w in neighbours.items()]
        rate, accel, _ = law.reference_rates(g.k1, pbar, pbar_dot, nb)
        yaw_rate, yaw_accel = law.yaw_reference_rates(g.k2, euler[2], euler_rate[2], nb)
        alpha = law.virtual_control(
            pbar,
            pbar_dot,
            c,
            eta,
            pbar_d,
            rate,
            accel,
            g.lambda_p,
            g.q_p,
            alpha_z_min_m_s2=ctl.alpha_z_min_g * law.GRAVITY_M_S2,
            tan_max_tilt=math.tan(math.radians(ctl.max_tilt_deg)),
        )
        thrust, roll_d, pitch_d = law.thrust_and_tilt(alpha, yaw_d, veh.mass_kg, veh.max_thrust_n)
        droll, ddroll = filters[0].update(roll_d, dt)
        dpitch, ddpitch = filters[1].update(pitch_d, dt)
        gain = min(law.attitude_gain(thrust, max(c), veh.mass_kg, g.lambda_gamma, g.q_p, g.q_gamma), gain_max)
        if ctl.torque_map == "euler":
            tau = law.torque(
                euler,
                euler_rate,
                (roll_d, pitch_d, yaw_d),
                (droll, dpitch, yaw_rate),
                (ddroll, ddpitch, yaw_accel),
                gain,
                g.lambda_gamma,
                veh.inertia_kg_m2,
            )
        else:  # the same Euler accelerations of (10), through the rigid-body kinematics
            lam = g.lambda_gamma
            wanted = [
                acc - gain * lam * wrap_angle(x - xd) - (gain + lam) * (dx - dxd)
                for acc, x, xd, dx, dxd in zip(
                    (ddroll, ddpitch, yaw_accel), euler, (roll_d, pitch_d, yaw_d), euler_rate, (droll, dpitch, yaw_rate)
                )
            ]
            tau = law.rigid_body_torque(euler, euler_rate, wanted, state.rate_body_rad_s, veh.inertia_kg_m2)
        yield thrust, tau


@pytest.mark.parametrize("torque_map", ["euler", "rigid"])
def test_the_controllers_fused_arithmetic_is_the_spec(torque_map):
    """agents.controller inlines agents.law for speed: both give the same commands (the
    paper's law: governor off; either torque map)."""
    s = load(TOPOLOGIES / "paper-sim.toml")
    s = msgspec.structs.replace(s, control=msgspec.structs.replace(s.control, governor="off", torque_map=torque_map))
    plant = IdealPlant(s)
    ctrls = [from_scenario(s, k) for k in range(len(s.uav))]
    ticks, got = [], []
    for _ in range(400):  # the climb from the floor: large errors, tilt limit, filters busy
        states = plant.states()
        shares = {c.uav_id: c.share(x) for c, x in zip(ctrls, states)}
        for k, (c, x) in enumerate(zip(ctrls, states)):
            cmd = c.command(x, shares)
            plant.apply(k, cmd)
            if k == 3:
                ticks.append((x, shares))
                got.append(cmd)
        plant.step()
    for cmd, (thrust, tau) in zip(got, _spec_commands(s, 3, ticks)):
        assert cmd.thrust_n == pytest.approx(thrust, rel=1e-9)
        scale = max(abs(t) for t in tau) + 1e-12
        assert max(abs(a - b) for a, b in zip(cmd.torque_body_n_m, tau)) <= 1e-9 * scale


@settings(max_examples=200, deadline=None)
@given(
    st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    st.tuples(*[st.floats(-20.0, 20.0)] * 3),
)
def test_a_rigid_body_given_the_rigid_body_torque_has_the_laws_euler_accelerations(euler, euler_rate, euler_accel):
    """torque_map = "rigid": tau = J (W gamma-ddot* + W-dot gamma-dot) + omega x J omega, so
    Euler's equations J omega-dot = tau - omega x J omega give omega-dot = d/dt W(gamma) gamma-dot
    along gamma-ddot = gamma-ddot* (checked by a finite difference of the kinematics)."""
    inertia = (2.3951e-5, 2.3951e-5, 3.2347e-5)
    omega = body_rates_from_euler(euler, euler_rate)
    tau = law.rigid_body_torque(euler, euler_rate, euler_accel, omega, inertia)
    ix, iy, iz = inertia
    p, q, r = omega
    gyro = ((iz - iy) * q * r, (ix - iz) * r * p, (iy - ix) * p * q)
    omega_dot = [(tau[k] - gyro[k]) / inertia[k] for k in range(3)]
    h = 1e-6
    later = body_rates_from_euler(
        tuple(euler[k] + h * euler_rate[k] + 0.5 * h * h * euler_accel[k] for k in range(3)),
        tuple(euler_rate[k] + h * euler_accel[k] for k in range(3)),
    )
    for k in range(3):
        assert (later[k] - omega[k]) / h == pytest.approx(omega_dot[k], rel=1e-4, abs=1e-3)

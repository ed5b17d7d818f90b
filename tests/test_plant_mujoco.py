"""The MuJoCo plant and its model: compiles and steps cleanly, carries the parameters
exactly, and flies like a rigid quadrotor (hover, free fall, torque signs, attitude mode,
resting on the ground)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from corral.messages import AttitudeCommand, TorqueCommand
from corral.plant.model import FRAME_HALF_SIZE_M, build_model
from corral.plant.mujoco_plant import MujocoPlant
from corral.rotation import euler_from_quat, quat_from_euler, rotate
from corral.scenario import Scenario, decode
from corral.vehicle import CRAZYFLIE2, GRAVITY_M_S2, vehicle_params

G = GRAVITY_M_S2
ZERO3 = (0.0, 0.0, 0.0)


def scenario(
    positions: list[tuple[float, float, float]],
    *,
    attitudes: list[tuple[float, float, float]] | None = None,
    mode: str = "torque",
    extra: str = "",
) -> Scenario:
    """A minimal scenario: UAVs at ``positions`` (ids 1..N), 1 ms physics, 250 Hz control."""
    clock = "" if "[clock]" in extra else "[clock]\nphysics_dt_s = 0.001\ncontrol_rate_hz = 250.0\n"
    text = f'name = "t"\n{clock}{extra}\n[control]\nmode = "{mode}"\n'
    for k, pos in enumerate(positions):
        text += f"[[uav]]\nid = {k + 1}\nposition = [{pos[0]!r}, {pos[1]!r}, {pos[2]!r}]\n"
        if attitudes is not None:
            a = attitudes[k]
            text += f"attitude = [{a[0]!r}, {a[1]!r}, {a[2]!r}]\n"
    return decode(text)


def one(z: float = 1.0, **kw: object) -> MujocoPlant:
    return MujocoPlant(scenario([(0.0, 0.0, z)], **kw))  # type: ignore[arg-type]


def run(plant: MujocoPlant, seconds: float) -> None:
    for _ in range(round(seconds / plant.scenario.control_period_s)):
        plant.step()


def no_warnings(plant: MujocoPlant) -> None:
    assert all(w.number == 0 for w in plant.data.warning), plant.warnings()


def hover(plant: MujocoPlant, index: int = 0, torque: tuple[float, float, float] = ZERO3) -> None:
    plant.apply(index, TorqueCommand(0, plant.params.hover_thrust_n, torque))


# (a) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n_uav", [1, 2, 4, 8, 16, 32, 64])
def test_compiles_and_steps_without_warnings(n_uav: int) -> None:
    side = math.ceil(math.sqrt(n_uav))
    # every third UAV starts on the ground (frame resting on z = 0), the rest at 1 m
    positions = [
        (0.3 * (k % side), 0.3 * (k // side), FRAME_HALF_SIZE_M[2] if k % 3 == 2 else 1.0) for k in range(n_uav)
    ]
    plant = MujocoPlant(scenario(positions))
    m = plant.model
    assert (m.nbody, m.nq, m.nv, m.nu) == (n_uav + 1, 7 * n_uav, 6 * n_uav, 0)
    assert m.ngeom == 1 + n_uav and m.nsite == 4 * n_uav
    assert [m.body(k + 1).name for k in range(n_uav)] == [f"uav{k}" for k in range(n_uav)]
    assert m.opt.timestep == 0.001 and tuple(m.opt.gravity) == (0.0, 0.0, -G)
    for k in range(n_uav):
        if k % 3 != 2:
            hover(plant, k, torque=(1e-7 * (k % 5), -1e-7, 1e-8))
    for _ in range(50):  # 50 ticks of 4 physics steps
        plant.step()
    assert plant.data.time == pytest.approx(0.2)
    no_warnings(plant)
    assert np.isfinite(plant.data.qpos).all()


def test_uav_uav_collisions_are_off_and_ground_is_on() -> None:
    """Two UAVs started overlapping pass through each other; both stop on the ground."""
    plant = MujocoPlant(scenario([(0.0, 0.0, 0.5), (0.01, 0.0, 0.5)]))
    run(plant, 0.1)
    assert plant.data.ncon == 0
    run(plant, 0.6)
    no_warnings(plant)
    for s in plant.states():
        assert s.pos_world_m[2] == pytest.approx(FRAME_HALF_SIZE_M[2], abs=2e-3)
        assert s.pos_world_m[1] == pytest.approx(0.0, abs=1e-9)  # never pushed apart
    assert plant.data.ncon == 8  # four box corners each, on the plane only


# (b) ---------------------------------------------------------------------------------
def test_compiled_mass_and_inertia_equal_params() -> None:
    model = build_model(
        3,
        CRAZYFLIE2,
        physics_dt_s=0.001,
        initial_positions=[(0.0, 0.0, 1.0)] * 3,
        initial_quats_wxyz=[(1.0, 0.0, 0.0, 0.0)] * 3,
    )
    assert model.body_mass[0] == 0.0
    assert model.body_mass[1:].tolist() == [CRAZYFLIE2.mass_kg] * 3
    assert model.body_inertia[1:].tolist() == [list(CRAZYFLIE2.inertia_kg_m2)] * 3
    assert model.body_ipos[1:].tolist() == [[0.0, 0.0, 0.0]] * 3
    assert model.body_iquat[1:].tolist() == [[1.0, 0.0, 0.0, 0.0]] * 3


def test_vehicle_overrides_reach_the_model() -> None:
    extra = "[vehicle]\nmass_kg = 0.031\ninertia_kg_m2 = [1.7e-5, 1.8e-5, 2.9e-5]\n"
    plant = MujocoPlant(scenario([(0.0, 0.0, 1.0)], extra=extra))
    assert plant.params == vehicle_params(plant.scenario.vehicle)
    assert plant.model.body_mass[1] == 0.031
    assert plant.model.body_inertia[1].tolist() == [1.7e-5, 1.8e-5, 2.9e-5]


# (c) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("attitude", [ZERO3, (0.0, 0.0, 0.7)])
def test_hover_on_mg_stays_put(attitude: tuple[float, float, float]) -> None:
    plant = one(1.0, attitudes=[attitude])
    start = plant.states()[0]
    hover(plant)
    run(plant, 1.0)
    s = plant.states()[0]
    assert (s.tick, s.t_s) == (250, 1.0)
    assert math.dist(s.pos_world_m, start.pos_world_m) < 1e-6
    assert max(abs(v) for v in s.vel_world_m_s) < 1e-6
    assert max(abs(r) for r in s.rate_body_rad_s) < 1e-9
    assert s.quat_wxyz == pytest.approx(start.quat_wxyz, abs=1e-9)
    assert plant.motor_thrusts_n[0] == pytest.approx((plant.params.hover_thrust_n / 4,) * 4)
    no_warnings(plant)


# (d) ---------------------------------------------------------------------------------
def test_zero_thrust_falls_with_g() -> None:
    plant = one(2.0)
    plant.apply(0, TorqueCommand(0, 0.0, ZERO3))
    run(plant, 0.3)
    s = plant.states()[0]
    assert s.t_s == pytest.approx(0.3)
    assert s.pos_world_m[2] == pytest.approx(2.0 - 0.5 * G * 0.3**2, abs=1e-3)
    assert s.vel_world_m_s[2] == pytest.approx(-G * 0.3, abs=1e-3)
    assert abs(s.pos_world_m[0]) < 1e-12 and abs(s.pos_world_m[1]) < 1e-12


def test_no_command_means_zero_thrust() -> None:
    plant = one(1.0)
    run(plant, 0.2)
    assert plant.states()[0].pos_world_m[2] == pytest.approx(1.0 - 0.5 * G * 0.2**2, abs=1e-3)
    assert plant.motor_thrusts_n[0] == (0.0, 0.0, 0.0, 0.0)


def test_thrust_is_limited_by_the_motors() -> None:
    plant = one(1.0)
    plant.apply(0, TorqueCommand(0, 10.0, ZERO3))  # far above 4 x 0.15 N
    run(plant, 0.2)
    f_max = plant.params.max_thrust_per_motor_n
    assert plant.motor_thrusts_n[0] == pytest.approx((f_max,) * 4, rel=1e-12)
    accel = 4 * f_max / plant.params.mass_kg - G
    assert plant.states()[0].vel_world_m_s[2] == pytest.approx(accel * 0.2, rel=1e-6)


# (e) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("attitude", [ZERO3, (0.3, -0.2, 1.0)])
def test_positive_torque_gives_positive_body_rate(axis: int, attitude: tuple[float, float, float]) -> None:
    """tau = 1e-6 N*m about body axis ``axis`` for 0.1 s: rate = tau / J * t about that
    axis only (in the body frame, whatever the attitude)."""
    plant = one(1.0, attitudes=[attitude])
    torque = [0.0, 0.0, 0.0]
    torque[axis] = 1e-6
    hover(plant, torque=tuple(torque))  # type: ignore[arg-type]
    run(plant, 0.1)
    rates = plant.states()[0].rate_body_rad_s
    expected = 1e-6 / plant.params.inertia_kg_m2[axis] * 0.1
    assert rates[axis] == pytest.approx(expected, rel=1e-3)
    assert all(abs(rates[k]) < 1e-6 * expected for k in range(3) if k != axis)


def test_free_joint_angular_velocity_is_body_frame() -> None:
    plant = one(1.0, attitudes=[(0.4, -0.3, 1.2)])
    plant.data.qvel[3:6] = (0.5, -0.2, 0.9)
    mujoco.mj_forward(plant.model, plant.data)
    local = np.zeros(6)
    mujoco.mj_objectVelocity(plant.model, plant.data, mujoco.mjtObj.mjOBJ_BODY, 1, local, 1)
    world = np.zeros(6)
    mujoco.mj_objectVelocity(plant.model, plant.data, mujoco.mjtObj.mjOBJ_BODY, 1, world, 0)
    s = plant.states()[0]
    assert s.rate_body_rad_s == pytest.approx(tuple(local[:3]), abs=1e-12)
    assert rotate(s.quat_wxyz, s.rate_body_rad_s) == pytest.approx(tuple(world[:3]), abs=1e-12)


# (f) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("setpoint", [(0.2, 0.0, 0.0), (0.0, -0.2, 0.0), (0.1, 0.15, 0.5), (0.0, 0.0, -3.0)])
def test_attitude_mode_reaches_setpoint(setpoint: tuple[float, float, float]) -> None:
    roll_d, pitch_d, yaw_d = setpoint
    plant = one(1.0, mode="attitude", attitudes=[(0.0, 0.0, 3.0)] if yaw_d == -3.0 else None)
    thrust = plant.params.hover_thrust_n / (math.cos(roll_d) * math.cos(pitch_d))
    plant.apply(0, AttitudeCommand(0, thrust, roll_d, pitch_d, yaw_d))
    run(plant, 0.5)
    roll, pitch, yaw = euler_from_quat(plant.states()[0].quat_wxyz)
    assert abs(roll - roll_d) < 0.01 and abs(pitch - pitch_d) < 0.01
    assert abs(math.remainder(yaw - yaw_d, 2 * math.pi)) < 0.01  # 3.0 -> -3.0 the short way
    if yaw_d == 0.0:  # (a yaw step saturates the motors, and plain clipping adds thrust)
        assert abs(plant.states()[0].vel_world_m_s[2]) < 0.02  # T compensates the tilt
    no_warnings(plant)


# (g) ---------------------------------------------------------------------------------
@pytest.mark.parametrize("command", [None, TorqueCommand(0, 0.0, ZERO3)])
def test_rests_on_the_ground(command: TorqueCommand | None) -> None:
    z0 = FRAME_HALF_SIZE_M[2]
    plant = one(z0)
    if command is not None:
        plant.apply(0, command)
    run(plant, 1.0)
    s = plant.states()[0]
    assert z0 - 2e-3 < s.pos_world_m[2] <= z0 + 1e-6
    assert abs(s.pos_world_m[0]) < 1e-6 and abs(s.pos_world_m[1]) < 1e-6
    assert max(abs(v) for v in s.vel_world_m_s) < 1e-3
    no_warnings(plant)


# plant protocol details ----------------------------------------------------------------
def test_states_follow_scenario_order_and_clock() -> None:
    positions = [(1.0, 2.0, 1.0), (-1.0, 0.5, 2.0), (0.0, -3.0, 1.5)]
    attitudes = [(0.1, 0.0, 0.3), ZERO3, (0.0, -0.1, -2.0)]
    plant = MujocoPlant(scenario(positions, attitudes=attitudes))
    states = plant.states()
    assert [s.pos_world_m for s in states] == positions
    for s, a in zip(states, attitudes):
        assert s.quat_wxyz == pytest.approx(quat_from_euler(*a), abs=1e-15)
        assert (s.tick, s.t_s) == (0, 0.0)
    for _ in range(7):
        plant.step()
    assert plant.tick == 7 and plant.t_s == 7 * plant.scenario.control_period_s
    assert all(s.tick == 7 for s in plant.states())


def test_apply_rejects_bad_index_and_type() -> None:
    plant = one(1.0)
    with pytest.raises(IndexError):
        plant.apply(1, TorqueCommand(0, 0.1, ZERO3))
    with pytest.raises(IndexError):
        plant.apply(-1, TorqueCommand(0, 0.1, ZERO3))
    with pytest.raises(TypeError):
        plant.apply(0, (0.1, ZERO3))  # type: ignore[arg-type]


def test_manoeuvre_is_second_order_accurate() -> None:
    """A 1 s torque-mode manoeuvre at 1 ms physics agrees with 0.1 ms to 1e-5 m (the
    mid-step attitude of the held wrench; rotating by the start-of-step attitude alone
    leaves about 1e-3 m)."""

    def final(dt_s: float) -> tuple[float, float, float]:
        plant = MujocoPlant(scenario([(0.0, 0.0, 1.0)], extra=f"[clock]\nphysics_dt_s = {dt_s}"))
        mg = plant.params.hover_thrust_n
        for k in range(250):
            t = 0.004 * k
            tau = (1e-5 * math.sin(3 * t), 1e-5 * math.cos(2.5 * t), 2e-6 * math.sin(t))
            plant.apply(0, TorqueCommand(k, mg * (1 + 0.2 * math.sin(2 * t)), tau))
            plant.step()
        return plant.states()[0].pos_world_m

    assert math.dist(final(0.001), final(0.0001)) < 1e-5


# the on-board controller and purity --------------------------------------------------
def test_onboard_equals_rotation_helpers_and_wraps_yaw() -> None:
    from corral.plant.onboard import ANGLE_GAIN_1_S, RATE_GAIN_1_S, torque_body_n_m
    from corral.rotation import body_rates_from_euler, wrap_angle

    j = CRAZYFLIE2.inertia_kg_m2
    rng = np.random.default_rng(7)
    for _ in range(50):
        euler = tuple(rng.uniform(-1.0, 1.0, 3) * (0.8, 0.8, 3.0))
        rate = tuple(rng.normal(0.0, 2.0, 3))
        sp = tuple(rng.uniform(-1.0, 1.0, 3) * (0.5, 0.5, 3.1))
        got = torque_body_n_m(quat_from_euler(*euler), rate, *sp, j)
        now = euler_from_quat(quat_from_euler(*euler))
        err = (sp[0] - now[0], sp[1] - now[1], wrap_angle(sp[2] - now[2]))
        rate_d = body_rates_from_euler(now, tuple(ANGLE_GAIN_1_S * e for e in err))
        h = tuple(jk * wk for jk, wk in zip(j, rate))
        gyro = np.cross(rate, h)
        want = [j[k] * RATE_GAIN_1_S * (rate_d[k] - rate[k]) + gyro[k] for k in range(3)]
        assert got == pytest.approx(want, rel=1e-9, abs=1e-15)
    # yaw 3.0 -> -3.0 is +0.283 rad the short way: positive yaw torque
    assert torque_body_n_m(quat_from_euler(0.0, 0.0, 3.0), ZERO3, 0.0, 0.0, -3.0, j)[2] > 0.0
    assert torque_body_n_m((1.0, 0.0, 0.0, 0.0), ZERO3, 0.0, 0.0, 0.0, j) == (0.0, 0.0, 0.0)


@pytest.mark.process
def test_pure_modules_do_not_import_mujoco() -> None:
    import subprocess
    import sys

    code = "import sys, corral.plant.mixer, corral.plant.onboard, corral.vehicle; print('mujoco' in sys.modules)"
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=root)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"

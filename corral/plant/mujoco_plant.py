"""MuJoCo plant: every UAV of a scenario in one MuJoCo model, stepped one control period at a
time. Its interface, shared with :class:`corral.plant.ideal.IdealPlant`: ``states()`` (every UAV's
state at the current tick, scenario order), ``apply(index, command)`` (hold it until
replaced), ``step()`` (one control period; ``tick`` += 1, ``t_s = tick * control_period_s``
computed as a product, never accumulated).

Commands are held (zero-order hold) until replaced. At every physics step, for every UAV:

- :class:`~corral.messages.TorqueCommand`: (T, tau) -> :func:`corral.plant.mixer.motor_thrusts`
  (capped, then clipped to [0, max] per motor) -> :func:`corral.plant.mixer.wrench`. This does not depend on
  the state, so it is computed once, in :meth:`MujocoPlant.apply`.
- :class:`~corral.messages.AttitudeCommand`: the on-board controller
  (:mod:`corral.plant.onboard`, ``[vehicle] attitude_controller``) recomputes tau from the current state at every
  physics step, lets yaw give way to thrust, roll and pitch
  (:func:`corral.plant.onboard.yaw_gives_way`, as a flight controller's mixer does), then the
  same mixer and clipping.
- The wrench the motors really produce is applied through ``data.xfrc_applied`` (world
  frame, at the centre of mass): force R(q) [0, 0, T], torque R(q) tau, where R is taken
  at the attitude predicted for the middle of the physics step (see
  :meth:`MujocoPlant._apply_wrenches`; this keeps the RK4 trajectory second order).

The command's type decides the path, whatever ``scenario.control.mode`` says (the mode is
what the agents are configured to send). Before its first command a UAV gets zero thrust:
it rests on the ground, or falls if it starts in the air.

Hot loop: per physics step one ``tolist()`` of qpos and qvel, scalar Python per UAV, one
numpy assignment into ``xfrc_applied``, one ``mj_step``. Reads no keys, writes no keys (the
plant process does the wire).
"""

from __future__ import annotations

import mujoco

from corral.messages import AttitudeCommand, Command, State, TorqueCommand
from corral.plant.mixer import MotorThrusts, motor_thrusts, wrench
from corral.plant.model import INTEGRATOR, build_model
from corral.plant.onboard import CONTROLLERS, yaw_gives_way
from corral.rotation import quat_from_euler
from corral.scenario import Scenario
from corral.vehicle import VehicleParams, vehicle_params

_ZERO_MOTORS: MotorThrusts = (0.0, 0.0, 0.0, 0.0)
_ZERO_WRENCH = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class MujocoPlant:
    """All UAVs of ``scenario`` in MuJoCo; UAV ``index`` is ``scenario.uav[index]``.

    Attributes: ``model``/``data`` (MuJoCo), ``params`` (:class:`VehicleParams`),
    ``n_uav``, ``tick``, ``t_s`` (= tick * control_period_s), ``motor_thrusts_n`` (per
    UAV, the four motor thrusts M1..M4 in N applied at the last physics step; for a
    torque command, which does not depend on the state, already those of the command
    just applied).
    ``integrator`` is for measurements only (``bench/plant_step.py``).
    """

    def __init__(self, scenario: Scenario, *, integrator: mujoco.mjtIntegrator = INTEGRATOR) -> None:
        self.scenario = scenario
        self.params: VehicleParams = vehicle_params(scenario.vehicle)
        self.n_uav = len(scenario.uav)
        self.model: mujoco.MjModel = build_model(
            self.n_uav,
            self.params,
            physics_dt_s=scenario.clock.physics_dt_s,
            initial_positions=[u.position for u in scenario.uav],
            initial_quats_wxyz=[quat_from_euler(*u.attitude) for u in scenario.uav],
            integrator=integrator,
        )
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.tick = 0
        self.t_s = 0.0
        self._substeps = scenario.ticks_per_control
        self._onboard = CONTROLLERS[scenario.vehicle.attitude_controller]  # attitude mode
        self._half_dt_s = 0.5 * scenario.clock.physics_dt_s
        self._period_s = scenario.control_period_s
        # Per UAV: None (no command yet), or (thrust_n, tau_x, tau_y, tau_z) for a torque
        # command (already mixed and clipped), or an AttitudeCommand.
        self._held: list[object] = [None] * self.n_uav
        self.motor_thrusts_n: list[MotorThrusts] = [_ZERO_MOTORS] * self.n_uav
        # Views into MjData's buffers (they never move), so the hot loop skips the
        # attribute lookups; rows 1..n of xfrc_applied (row 0 is the world body), flat.
        self._qpos = self.data.qpos
        self._qvel = self.data.qvel
        self._xfrc_flat = self.data.xfrc_applied[1:].reshape(-1)
        assert self._xfrc_flat.base is not None  # a view, not a copy

    # -- Plant protocol ---------------------------------------------------------------
    def states(self) -> list[State]:
        """Every UAV's state now: position and velocity in the world frame (m, m/s),
        quaternion wxyz body to world, angular velocity in the body frame (rad/s; MuJoCo's
        free-joint qvel[3:6] is body-frame)."""
        qpos = self._qpos.tolist()
        qvel = self._qvel.tolist()
        tick, t_s = self.tick, self.t_s
        out = []
        for k in range(self.n_uav):
            j, v = 7 * k, 6 * k
            out.append(
                State(
                    tick,
                    t_s,
                    (qpos[j], qpos[j + 1], qpos[j + 2]),
                    (qvel[v], qvel[v + 1], qvel[v + 2]),
                    (qpos[j + 3], qpos[j + 4], qpos[j + 5], qpos[j + 6]),
                    (qvel[v + 3], qvel[v + 4], qvel[v + 5]),
                )
            )
        return out

    def apply(self, index: int, command: Command) -> None:
        """Hold ``command`` for UAV ``index`` (scenario order) until it is replaced."""
        if not 0 <= index < self.n_uav:
            raise IndexError(f"UAV index {index} out of range 0..{self.n_uav - 1}")
        if isinstance(command, TorqueCommand):
            f = motor_thrusts(command.thrust_n, command.torque_body_n_m, self.params)
            thrust_n, (tx, ty, tz) = wrench(f, self.params)
            self._held[index] = (thrust_n, tx, ty, tz)
            self.motor_thrusts_n[index] = f
        elif isinstance(command, AttitudeCommand):
            self._held[index] = command
        else:
            raise TypeError(f"not a command: {type(command).__name__}")

    def step(self) -> None:
        """Advance one control period (``ticks_per_control`` physics steps); tick += 1."""
        model, data = self.model, self.data
        for _ in range(self._substeps):
            self._apply_wrenches()
            mujoco.mj_step(model, data)
        self.tick += 1
        self.t_s = self.tick * self._period_s

    # -- diagnostics ------------------------------------------------------------------
    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far (name -> count), empty when all is well."""
        return {mujoco.mjtWarning(k).name: int(w.number) for k, w in enumerate(self.data.warning) if w.number}

    # -- hot loop ---------------------------------------------------------------------
    def _apply_wrenches(self) -> None:
        """Write every UAV's wrench for the current state into ``xfrc_applied``.

        The motors hold their thrusts in the *body* frame during a physics step, while
        MuJoCo holds ``xfrc_applied`` fixed in the *world* frame. So the body-frame wrench
        (0, 0, T), tau is rotated by the attitude predicted for the middle of the step,
        R(q) (I + h/2 [omega]x) to first order, which makes the applied wrench the step
        average to O(h^2) (with RK4 a torque-mode trajectory is then second order in h;
        rotating by R(q) alone leaves a first-order error, about 2 mm after 2 s of
        manoeuvring at 1 ms, see ``corral/plant/README.md``).
        """
        qpos = self._qpos.tolist()
        qvel = self._qvel.tolist()
        c = self._half_dt_s
        params = self.params
        inertia = params.inertia_kg_m2
        arm, yaw_per_thrust = params.arm_m, params.yaw_torque_per_thrust_m
        onboard = self._onboard
        out: list[float] = []
        put = out.extend
        j, v = 3, 3  # UAV k's quaternion at qpos[7k + 3], body rates at qvel[6k + 3]
        for k, hold in enumerate(self._held):
            if hold is None:
                put(_ZERO_WRENCH)
                j += 7
                v += 6
                continue
            w, x, y, z = qpos[j : j + 4]
            p, q, r = qvel[v : v + 3]
            j += 7
            v += 6
            if type(hold) is tuple:
                thrust_n, tx, ty, tz = hold
            else:  # AttitudeCommand: the on-board controller, every physics step
                tau = onboard((w, x, y, z), (p, q, r), hold.roll_d_rad, hold.pitch_d_rad, hold.yaw_d_rad, inertia)
                tau = yaw_gives_way(hold.thrust_n, tau, arm, yaw_per_thrust)
                f = motor_thrusts(hold.thrust_n, tau, params)
                self.motor_thrusts_n[k] = f
                thrust_n, (tx, ty, tz) = wrench(f, params)
            # body-frame wrench at mid-step: v + (h/2) omega x v
            p, q, r = c * p, c * q, c * r
            fx, fy, fz = q * thrust_n, -p * thrust_n, thrust_n
            tx, ty, tz = tx + q * tz - r * ty, ty + r * tx - p * tz, tz + p * ty - q * tx
            # to the world frame: R(q) v = v + w u + q_v x u with u = 2 q_v x v
            ux, uy, uz = 2.0 * (y * fz - z * fy), 2.0 * (z * fx - x * fz), 2.0 * (x * fy - y * fx)
            sx, sy, sz = 2.0 * (y * tz - z * ty), 2.0 * (z * tx - x * tz), 2.0 * (x * ty - y * tx)
            put(
                (
                    fx + w * ux + y * uz - z * uy,
                    fy + w * uy + z * ux - x * uz,
                    fz + w * uz + x * uy - y * ux,
                    tx + w * sx + y * sz - z * sy,
                    ty + w * sy + z * sx - x * sz,
                    tz + w * sz + x * sy - y * sx,
                )
            )
        self._xfrc_flat[:] = out

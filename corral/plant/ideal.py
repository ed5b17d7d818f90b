"""The paper's model (1), integrated with classical RK4, for theory checks.

    p-ddot     = R-bar(gamma) T / m - g e3
    gamma-ddot = f(gamma-dot) + J^-1 tau,  f = [(Iy-Iz)/Ix th' ps', (Iz-Ix)/Iy ph' ps', (Ix-Iy)/Iz th' ph']

gamma = (roll, pitch, yaw) are Z-Y-X Euler angles and, as in the paper, the moment drives
their second derivatives directly. Commands are applied exactly as sent (no mixer, no
motor limits: the law already bounds T), held over each control period; in attitude mode
the vehicle's onboard controller (:mod:`corral.plant.onboard`) turns set-points into moments at
every physics step. There is no ground: this is the model, not the world. States go out
as :class:`State` with the quaternion and body rates that correspond to gamma, gamma-dot.
"""

from __future__ import annotations

import math

from corral.messages import AttitudeCommand, Command, State, TorqueCommand
from corral.plant import onboard
from corral.rotation import body_rates_from_euler, quat_from_euler
from corral.scenario import Scenario
from corral.vehicle import GRAVITY_M_S2, vehicle_params

Vec = tuple[float, ...]


def derivative(s: Vec, thrust_n: float, tau: Vec, mass_kg: float, inertia: Vec) -> Vec:
    """d/dt of the state (x, y, z, vx, vy, vz, roll, pitch, yaw, droll, dpitch, dyaw)."""
    _, _, _, vx, vy, vz, ph, th, ps, dph, dth, dps = s
    ix, iy, iz = inertia
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    a = thrust_n / mass_kg
    return (
        vx,
        vy,
        vz,
        a * (cph * sth * cps + sph * sps),
        a * (cph * sth * sps - sph * cps),
        a * cph * cth - GRAVITY_M_S2,
        dph,
        dth,
        dps,
        (iy - iz) / ix * dth * dps + tau[0] / ix,
        (iz - ix) / iy * dph * dps + tau[1] / iy,
        (ix - iy) / iz * dth * dph + tau[2] / iz,
    )


def rk4_step(s: Vec, dt: float, thrust_n: float, tau: Vec, mass_kg: float, inertia: Vec) -> Vec:
    k1 = derivative(s, thrust_n, tau, mass_kg, inertia)
    k2 = derivative(tuple(x + 0.5 * dt * d for x, d in zip(s, k1)), thrust_n, tau, mass_kg, inertia)
    k3 = derivative(tuple(x + 0.5 * dt * d for x, d in zip(s, k2)), thrust_n, tau, mass_kg, inertia)
    k4 = derivative(tuple(x + dt * d for x, d in zip(s, k3)), thrust_n, tau, mass_kg, inertia)
    h6 = dt / 6.0
    return tuple(x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(s, k1, k2, k3, k4))


class IdealPlant:
    """All UAVs of a scenario under model (1). The same interface as :class:`corral.plant.mujoco_plant.MujocoPlant`."""

    def __init__(self, scenario: Scenario) -> None:
        self.params = vehicle_params(scenario.vehicle)
        self.n_uav = len(scenario.uav)
        self.dt_s = scenario.clock.physics_dt_s
        self.substeps = scenario.ticks_per_control
        self.control_period_s = scenario.control_period_s
        self.tick = 0
        self.t_s = 0.0
        self.x: list[Vec] = [
            tuple(u.position) + (0.0, 0.0, 0.0) + tuple(u.attitude) + (0.0, 0.0, 0.0) for u in scenario.uav
        ]
        self.commands: list[Command | None] = [None] * self.n_uav
        self.attitude_controller = scenario.vehicle.attitude_controller

    def states(self) -> list[State]:
        out = []
        for s in self.x:
            euler = (s[6], s[7], s[8])
            out.append(
                State(
                    self.tick, self.t_s, s[0:3], s[3:6], quat_from_euler(*euler), body_rates_from_euler(euler, s[9:12])
                )
            )
        return out

    def apply(self, index: int, command: Command) -> None:
        self.commands[index] = command

    def step(self) -> None:
        attitude = onboard.CONTROLLERS[self.attitude_controller]
        m, inertia = self.params.mass_kg, self.params.inertia_kg_m2
        for k in range(self.n_uav):
            s, cmd = self.x[k], self.commands[k]
            for _ in range(self.substeps):
                if isinstance(cmd, TorqueCommand):
                    thrust, tau = cmd.thrust_n, cmd.torque_body_n_m
                elif isinstance(cmd, AttitudeCommand):
                    euler = (s[6], s[7], s[8])
                    quat = quat_from_euler(*euler)
                    rate = body_rates_from_euler(euler, s[9:12])
                    thrust = cmd.thrust_n
                    tau = attitude(quat, rate, cmd.roll_d_rad, cmd.pitch_d_rad, cmd.yaw_d_rad, inertia)
                else:
                    thrust, tau = 0.0, (0.0, 0.0, 0.0)
                s = rk4_step(s, self.dt_s, thrust, tau, m, inertia)
            self.x[k] = s
        self.tick += 1
        self.t_s = self.tick * self.control_period_s

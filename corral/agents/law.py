"""The paper's control law, equations (3), (6)-(8) and (10), as pure scalar functions.

Per UAV i, axis nu, with neighbours j (weights a_ij):
  (3a) p-bar-dot_d = k1 sum_j a_ij (p-bar_j - p-bar_i), p-bar-ddot_d = k1 sum_j a_ij (p-bar-dot_j - p-bar-dot_i)
  (3b) the same for psi with k2
  (6)  e = p-bar - p-bar_d, s = lambda_p e + e-dot,
       alpha = g e3 + C^-1 (p-bar-ddot_d - eta - q_p s - lambda_p e-dot)
  (7)  T = m |alpha|
  (8)  phi_d = asin((a_x s.psi_d - a_y c.psi_d) / |alpha|), theta_d = atan((a_x c.psi_d + a_y s.psi_d) / a_z)
  (10) tau = J (gamma-ddot_d - K s_gamma - lambda_gamma e-dot_gamma - f),
       K = 9 T^2 c-bar^2 / (2 lambda_gamma^2 q_p m^2) + q_gamma

Deviations from the paper, each needed on a real vehicle sampled at a finite rate:
- alpha_z is bounded below by ``alpha_z_min_g * g``: (8) needs alpha_z > 0, and a
  quadrotor cannot accelerate downwards faster than g without flipping over.
- alpha tilts at most ``max_tilt_deg`` from vertical: with the thrust bounded, a steeper
  tilt cannot hold altitude, and (8) takes phi_d, theta_d to +-90 deg where the Euler
  angles of the attitude loop are singular. The horizontal demand is scaled, not clipped
  per axis, so its direction is kept.
- T is bounded by the motors' total thrust (the direction of alpha is kept).
- K is bounded so that (K + lambda_gamma) * h <= ``attitude_gain_period_max`` at control
  period h: K grows with T^2 c-bar^2 and explodes near a wall, and a sampled loop with
  K h > ~2 diverges (docs/theory.md#attitude-gain-bound). The paper's K is used whenever it is below the bound.
- gamma-dot_d and gamma-ddot_d of phi_d, theta_d come from :class:`CommandFilter`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from corral.rotation import thrust_and_tilt, wrap_angle  # noqa: F401  ((7), (8): the plant's failsafe flies them too)
from corral.vehicle import GRAVITY_M_S2

Vec3 = tuple[float, float, float]


class Neighbour(NamedTuple):
    """What the law needs of one in-neighbour j (a :class:`~corral.messages.Share` has it)."""

    pbar: Vec3
    pbar_dot: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float


def reference_rates(
    k1: float, pbar: Vec3, pbar_dot: Vec3, neighbours: Sequence[tuple[float, Neighbour]]
) -> tuple[list[float], list[float], list[float]]:
    """(3a) per axis, for neighbours given as (a_ij, share_j):
    (p-bar-dot_d, p-bar-ddot_d, sum_j a_ij |p-bar_j - p-bar_i|)."""
    px, py, pz = pbar
    vx, vy, vz = pbar_dot
    rx = ry = rz = ax = ay = az = sx = sy = sz = 0.0
    for a, n in neighbours:
        jx, jy, jz = n.pbar
        dx, dy, dz = a * (jx - px), a * (jy - py), a * (jz - pz)
        rx += dx
        ry += dy
        rz += dz
        sx += abs(dx)
        sy += abs(dy)
        sz += abs(dz)
        jx, jy, jz = n.pbar_dot
        ax += a * (jx - vx)
        ay += a * (jy - vy)
        az += a * (jz - vz)
    return [k1 * rx, k1 * ry, k1 * rz], [k1 * ax, k1 * ay, k1 * az], [sx, sy, sz]


def yaw_reference_rates(
    k2: float, yaw_rad: float, yaw_rate_rad_s: float, neighbours: Sequence[tuple[float, Neighbour]]
) -> tuple[float, float]:
    """(3b): (psi-dot_d, psi-ddot_d); yaw differences wrapped to [-pi, pi)."""
    rate = accel = 0.0
    for a, n in neighbours:
        rate += a * wrap_angle(n.yaw_rad - yaw_rad)
        accel += a * (n.yaw_rate_rad_s - yaw_rate_rad_s)
    return k2 * rate, k2 * accel


def virtual_control(
    pbar: Vec3,
    pbar_dot: Vec3,
    c: Vec3,
    eta: Vec3,
    pbar_d: Sequence[float],
    pbar_d_dot: Sequence[float],
    pbar_d_ddot: Sequence[float],
    lambda_p: float,
    q_p: float,
    *,
    alpha_z_min_m_s2: float,
    tan_max_tilt: float = math.inf,
) -> Vec3:
    """(6): alpha, m/s^2, with alpha_z bounded below by ``alpha_z_min_m_s2`` and the
    horizontal part scaled down so that alpha tilts at most atan(``tan_max_tilt``) from
    vertical (the direction of the horizontal demand is kept).

    Per axis: e-dot = p-bar-dot - p-bar-dot_d, s = lambda_p e + e-dot and
    alpha = g e3 + (p-bar-ddot_d - eta - q_p s - lambda_p e-dot) / c.
    """
    lq = lambda_p + q_p
    lpq = lambda_p * q_p
    de = pbar_dot[0] - pbar_d_dot[0]
    ax = (pbar_d_ddot[0] - eta[0] - lpq * (pbar[0] - pbar_d[0]) - lq * de) / c[0]
    de = pbar_dot[1] - pbar_d_dot[1]
    ay = (pbar_d_ddot[1] - eta[1] - lpq * (pbar[1] - pbar_d[1]) - lq * de) / c[1]
    de = pbar_dot[2] - pbar_d_dot[2]
    az = GRAVITY_M_S2 + (pbar_d_ddot[2] - eta[2] - lpq * (pbar[2] - pbar_d[2]) - lq * de) / c[2]
    if az < alpha_z_min_m_s2:
        az = alpha_z_min_m_s2
    horizontal = math.sqrt(ax * ax + ay * ay)
    limit = az * tan_max_tilt
    if horizontal > limit:
        ax *= limit / horizontal
        ay *= limit / horizontal
    return ax, ay, az


def attitude_gain(
    thrust_n: float, c_bar: float, mass_kg: float, lambda_gamma: float, q_p: float, q_gamma: float
) -> float:
    """The paper's K = 9 T^2 c-bar^2 / (2 lambda_gamma^2 q_p m^2) + q_gamma, 1/s."""
    r = thrust_n * c_bar / (lambda_gamma * mass_kg)
    return 4.5 * r * r / q_p + q_gamma


def torque(
    euler: Vec3,
    euler_rate: Vec3,
    euler_d: Vec3,
    euler_d_rate: Vec3,
    euler_d_accel: Vec3,
    gain: float,
    lambda_gamma: float,
    inertia_kg_m2: Vec3,
) -> Vec3:
    """(10): tau = J (gamma-ddot_d - K s - lambda_gamma e-dot - f), N*m, with
    s = lambda_gamma e + e-dot and e = gamma - gamma_d (angles wrapped)."""
    ix, iy, iz = inertia_kg_m2
    droll, dpitch, dyaw = euler_rate
    lam = lambda_gamma
    kl = gain + lam
    de = droll - euler_d_rate[0]
    tx = ix * (euler_d_accel[0] - gain * lam * wrap_angle(euler[0] - euler_d[0]) - kl * de) - (iy - iz) * dpitch * dyaw
    de = dpitch - euler_d_rate[1]
    ty = iy * (euler_d_accel[1] - gain * lam * wrap_angle(euler[1] - euler_d[1]) - kl * de) - (iz - ix) * droll * dyaw
    de = dyaw - euler_d_rate[2]
    tz = iz * (euler_d_accel[2] - gain * lam * wrap_angle(euler[2] - euler_d[2]) - kl * de) - (ix - iy) * dpitch * droll
    return tx, ty, tz


def rigid_body_torque(euler: Vec3, euler_rate: Vec3, euler_accel: Vec3, rate_body: Vec3, inertia_kg_m2: Vec3) -> Vec3:
    """The body torque that gives a rigid body the Euler-angle accelerations ``euler_accel``
    (the law's gamma-ddot_d - K s - lambda_gamma e-dot of (10)), N*m.

    (1) lets the torque drive gamma-ddot directly, which a rigid body does only near level
    flight; a rigid body has omega = W(gamma) gamma-dot (body rates from Euler rates,
    :func:`corral.rotation.body_rates_from_euler`), so omega-dot = W gamma-ddot + W-dot
    gamma-dot and tau = J omega-dot + omega x (J omega), with the measured omega. Not the
    paper's (10) (that is :func:`torque`): the controller uses this with
    ``torque_map = "rigid"``, and with the default "auto" on a rigid-body plant."""
    roll, pitch, _ = euler
    droll, dpitch, dyaw = euler_rate
    a1, a2, a3 = euler_accel
    sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    # p = droll - dyaw sp;  q = dpitch cr + dyaw cp sr;  r = -dpitch sr + dyaw cp cr
    wx = a1 - a3 * sp - dyaw * dpitch * cp
    u = a3 * cp - dyaw * dpitch * sp  # d/dt (dyaw cp)
    wy = a2 * cr - dpitch * droll * sr + u * sr + dyaw * cp * droll * cr
    wz = -a2 * sr - dpitch * droll * cr + u * cr - dyaw * cp * droll * sr
    ix, iy, iz = inertia_kg_m2
    p, q, r = rate_body
    return ix * wx + (iz - iy) * q * r, iy * wy + (ix - iz) * r * p, iz * wz + (iy - ix) * p * q


def filter_step(omega_rad_s: float, dt_s: float) -> tuple[float, float, float, float]:
    """The constants of a :class:`CommandFilter` step: (exp(-w dt), 1 + w dt, 1 - w dt, w^2 dt)."""
    w = omega_rad_s
    return math.exp(-w * dt_s), 1.0 + w * dt_s, 1.0 - w * dt_s, w * w * dt_s


class CommandFilter:
    """Critically damped second-order filter x-ddot = w^2 (u - x) - 2 w x-dot, discretised
    exactly for an input held over each step, giving estimates of d/dt u and d2/dt2 u.

    Used for phi_d and theta_d, which (8) gives only as values. Its lag is about 2/w.
    """

    __slots__ = ("omega", "x", "v", "a", "_steps")

    def __init__(self, omega_rad_s: float) -> None:
        self.omega = omega_rad_s
        self.x: float | None = None
        self.v = 0.0
        self.a = 0.0
        # dt -> (exp(-w dt), 1 + w dt, 1 - w dt, w^2 dt). Plant time stamps tick * period
        # give a handful of distinct dt (differing in the last bits), so this stays small.
        self._steps: dict[float, tuple[float, float, float, float]] = {}

    def update(self, u: float, dt_s: float) -> tuple[float, float]:
        """Advance by ``dt_s`` towards input ``u``; return (u-dot, u-ddot) estimates.

        u-ddot is the mean of x-ddot over the step, (v_new - v_old) / dt: the instantaneous
        w^2 (u - x) - 2 w v would carry an O(w^2 u-dot dt) bias from holding u over the step.
        """
        w = self.omega
        if self.x is None:
            self.x, self.v = u, 0.0
            return 0.0, 0.0
        if dt_s > 0.0:
            step = self._steps.get(dt_s)
            if step is None:
                if len(self._steps) >= 64:  # dt from a wall clock: do not grow without bound
                    self._steps.clear()
                step = self._steps[dt_s] = filter_step(w, dt_s)
            e, grow, decay, w2dt = step
            d = self.x - u
            v_old = self.v
            self.x = u + e * (d * grow + v_old * dt_s)
            self.v = v = e * (v_old * decay - w2dt * d)
            self.a = a = (v - v_old) / dt_s
            return v, a
        return self.v, self.a

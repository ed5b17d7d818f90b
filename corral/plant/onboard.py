"""The vehicle's own attitude controller (attitude mode): set-point angles -> body torque.

Used by the plant when an agent sends an :class:`~corral.messages.AttitudeCommand`, as a
Crazyflie agent would send thrust and roll/pitch/yaw set-points to the firmware. A cascade
in the spirit of the firmware's PID attitude controller, with proportional terms only:

1. angle loop: e = (roll_d - roll, pitch_d - pitch, wrap(yaw_d - yaw)) from the Z-Y-X
   Euler angles of the measured quaternion (:func:`corral.rotation.euler_from_quat`);
   the desired Euler-angle rates are ``ANGLE_GAIN_1_S * e``, turned into desired body rates
   with the exact kinematics (:func:`corral.rotation.body_rates_from_euler`), so each angle
   error decays on its own (d/dt e = -ANGLE_GAIN e once the rate loop has caught up). The
   firmware feeds the angle-loop output straight in as body rates, which is the same to
   first order near level flight.
2. rate loop: desired angular acceleration ``RATE_GAIN_1_S * (omega_d - omega)``, scaled by
   the inertia J, plus gyroscopic compensation omega x (J omega)::

       tau = J * RATE_GAIN * (omega_d - omega) + omega x (J omega)

With J diagonal, the closed loop of one axis near hover is
s^2 + RATE_GAIN s + RATE_GAIN * ANGLE_GAIN = 0: with 100 and 20 1/s both poles are real
(-27.6 and -72.4 1/s), an angle step settles to 1 % in about 0.19 s. Sampled at the
physics step h, the rate loop needs RATE_GAIN * h well below 2 (0.1 at 1 ms).

The torque is what the controller asks for; the mixer then clips motor thrusts, so large
errors saturate. Euler angles are singular at pitch = +-pi/2, which attitude set-points for
a flying quadrotor never approach. Pure scalar Python, no MuJoCo.
"""

from __future__ import annotations

import math

from corral.vehicle import yaw_torque_bound_n_m

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

ANGLE_GAIN_1_S = 20.0  # desired Euler-angle rate per angle error, (rad/s)/rad = 1/s
RATE_GAIN_1_S = 100.0  # desired angular acceleration per body-rate error, (rad/s^2)/(rad/s)

_TWO_PI = 2.0 * math.pi


def torque_body_n_m(
    quat_wxyz: Quat,
    rate_body_rad_s: Vec3,
    roll_d_rad: float,
    pitch_d_rad: float,
    yaw_d_rad: float,
    inertia_kg_m2: Vec3,
    *,
    angle_gain_1_s: float = ANGLE_GAIN_1_S,
    rate_gain_1_s: float = RATE_GAIN_1_S,
) -> Vec3:
    """Body torque (N*m, body x, y, z) driving the attitude ``quat_wxyz`` (wxyz, body to
    world) with body rates ``rate_body_rad_s`` (rad/s) towards Z-Y-X Euler set-points (rad);
    ``inertia_kg_m2`` is the diagonal inertia (kg*m^2). The yaw error is wrapped to
    [-pi, pi). Written out in scalars (the plant calls this every physics step for every
    UAV); it equals the composition of the :mod:`corral.rotation` helpers named above."""
    w, x, y, z = quat_wxyz
    p, q, r = rate_body_rad_s
    jx, jy, jz = inertia_kg_m2
    # Euler angles, Z-Y-X (corral.rotation.euler_from_quat)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    # angle loop: desired Euler rates, then body rates (corral.rotation.body_rates_from_euler)
    e_yaw = (yaw_d_rad - yaw + math.pi) % _TWO_PI - math.pi
    d_roll = angle_gain_1_s * (roll_d_rad - roll)
    d_pitch = angle_gain_1_s * (pitch_d_rad - pitch)
    d_yaw = angle_gain_1_s * e_yaw
    sr, cr = math.sin(roll), math.cos(roll)
    s_p, c_p = math.sin(pitch), math.cos(pitch)
    p_d = d_roll - d_yaw * s_p
    q_d = d_pitch * cr + d_yaw * c_p * sr
    r_d = -d_pitch * sr + d_yaw * c_p * cr
    return _rate_loop(p_d, q_d, r_d, p, q, r, jx, jy, jz, rate_gain_1_s)


def _rate_loop(
    p_d: float,
    q_d: float,
    r_d: float,
    p: float,
    q: float,
    r: float,
    jx: float,
    jy: float,
    jz: float,
    rate_gain_1_s: float,
) -> Vec3:
    """The rate loop plus gyroscopic compensation omega x (J omega), N*m."""
    hx, hy, hz = jx * p, jy * q, jz * r
    return (
        jx * rate_gain_1_s * (p_d - p) + (q * hz - r * hy),
        jy * rate_gain_1_s * (q_d - q) + (r * hx - p * hz),
        jz * rate_gain_1_s * (r_d - r) + (p * hy - q * hx),
    )


def yaw_gives_way(thrust_n: float, torque_body_n_m: Vec3, arm_m: float, yaw_torque_per_thrust_m: float) -> Vec3:
    """The torque with tau_z bounded to what the X mixer gives beside ``thrust_n`` and the
    roll and pitch torques: k (T - (|tau_x| + |tau_y|) / a), 0 if nothing is left (each motor
    is T/4 -+ tau_x/4a -+ tau_y/4a -+ tau_z/4k and must stay >= 0). Yaw is what a flight
    controller lets go first; without this a large yaw error (the rate loop asks 2000 1/s^2
    per rad) clips the low pair of motors at 0 and takes roll, pitch and thrust with it."""
    tx, ty, tz = torque_body_n_m
    bound = yaw_torque_bound_n_m(thrust_n, tx, ty, arm_m, yaw_torque_per_thrust_m)
    if -bound <= tz <= bound:
        return torque_body_n_m
    return tx, ty, (bound if tz > 0.0 else -bound)


def tilt_first_torque_body_n_m(
    quat_wxyz: Quat,
    rate_body_rad_s: Vec3,
    roll_d_rad: float,
    pitch_d_rad: float,
    yaw_d_rad: float,
    inertia_kg_m2: Vec3,
    *,
    angle_gain_1_s: float = ANGLE_GAIN_1_S,
    rate_gain_1_s: float = RATE_GAIN_1_S,
) -> Vec3:
    """The same cascade on the attitude itself rather than on Euler angles, tilt first.

    The error from the attitude to the set-point is the body-frame quaternion
    q_e = q^-1 (x) q_d (the short way), split as q_e = q_tilt (x) q_yaw, q_yaw about body z
    (Brescianini, Hehn, D'Andrea 2013): the body z axis is turned onto the desired one by
    the shortest rotation whatever the yaw error, and yaw follows on its own. Desired body
    rates: 2 ``angle_gain`` times the vector part of each; then the same rate loop. Near
    hover it equals :func:`torque_body_n_m` to first order; it has no Euler singularity
    and a large yaw error does not tilt the thrust (the Euler loop couples them)."""
    w, x, y, z = quat_wxyz
    cr, sr = math.cos(0.5 * roll_d_rad), math.sin(0.5 * roll_d_rad)
    cp, sp = math.cos(0.5 * pitch_d_rad), math.sin(0.5 * pitch_d_rad)
    cy, sy = math.cos(0.5 * yaw_d_rad), math.sin(0.5 * yaw_d_rad)
    dw = cr * cp * cy + sr * sp * sy  # corral.rotation.quat_from_euler, written out
    dx = sr * cp * cy - cr * sp * sy
    dy = cr * sp * cy + sr * cp * sy
    dz = cr * cp * sy - sr * sp * cy
    # q_e = conj(q) (x) q_d
    ew = w * dw + x * dx + y * dy + z * dz
    ex = w * dx - x * dw - y * dz + z * dy
    ey = w * dy + x * dz - y * dw - z * dx
    ez = w * dz - x * dy + y * dx - z * dw
    if ew < 0.0:  # the same rotation, the short way
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    n = math.sqrt(ew * ew + ez * ez)
    if n > 1e-9:
        tilt_x, tilt_y = (ew * ex - ey * ez) / n, (ew * ey + ex * ez) / n
        yaw_z = ez / n  # q_yaw = (ew, 0, 0, ez) / n, ew >= 0
    else:  # upside down relative to the set-point: tilt about any horizontal axis, yaw later
        tilt_x, tilt_y, yaw_z = ex, ey, 0.0
    k = 2.0 * angle_gain_1_s
    p, q, r = rate_body_rad_s
    jx, jy, jz = inertia_kg_m2
    return _rate_loop(k * tilt_x, k * tilt_y, k * yaw_z, p, q, r, jx, jy, jz, rate_gain_1_s)


CONTROLLERS = {"tilt-first": tilt_first_torque_body_n_m, "euler": torque_body_n_m}

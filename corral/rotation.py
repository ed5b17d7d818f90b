"""Rotation math shared by the law and the plants, in plain scalar Python.

Conventions: quaternions are (w, x, y, z), body to world. Euler angles are the paper's
Z-Y-X set gamma = (roll phi, pitch theta, yaw psi): R = Rz(psi) Ry(theta) Rx(phi), so the
body z axis in the world is R-bar = [c.phi s.theta c.psi + s.phi s.psi,
c.phi s.theta s.psi - s.phi c.psi, c.phi c.theta]. Body rates (p, q, r) are the angular
velocity in the body frame. Scalar math is several times faster than numpy on 3-vectors.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def wrap_angle(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def euler_from_quat(q: Quat) -> Vec3:
    """(roll, pitch, yaw) of a unit quaternion wxyz, Z-Y-X convention."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """Unit quaternion wxyz of Z-Y-X Euler angles."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_rates_from_body(euler: Vec3, rate_body: Vec3) -> Vec3:
    """d/dt (roll, pitch, yaw) from body rates (p, q, r); singular at pitch = +-pi/2."""
    roll, pitch, _ = euler
    p, q, r = rate_body
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    u = q * sr + r * cr
    return p + u * math.tan(pitch), q * cr - r * sr, u / cp


def euler_and_rates(q: Quat, rate_body: Vec3) -> tuple[Vec3, Vec3]:
    """(euler_from_quat(q), euler_rates_from_body(that, rate_body)) in one call, the same
    arithmetic operation for operation (the controller's hot path)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    p, q_, r = rate_body
    sr, cr = math.sin(roll), math.cos(roll)
    u = q_ * sr + r * cr
    return (roll, pitch, yaw), (p + u * math.tan(pitch), q_ * cr - r * sr, u / math.cos(pitch))


def euler_rates_trig(q: Quat, rate_body: Vec3) -> tuple[Vec3, Vec3, tuple[float, float, float, float]]:
    """:func:`euler_and_rates` and (sin roll, cos roll, sin pitch, cos pitch) it computes on
    the way (the controller's rigid-body torque needs them; sin pitch is asin's argument)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    sp = 1.0 if sp > 1.0 else -1.0 if sp < -1.0 else sp
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    p, q_, r = rate_body
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    u = q_ * sr + r * cr
    return (roll, pitch, yaw), (p + u * math.tan(pitch), q_ * cr - r * sr, u / cp), (sr, cr, sp, cp)


def body_rates_from_euler(euler: Vec3, euler_rate: Vec3) -> Vec3:
    """Body rates (p, q, r) from d/dt (roll, pitch, yaw)."""
    roll, pitch, _ = euler
    droll, dpitch, dyaw = euler_rate
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return droll - dyaw * sp, dpitch * cr + dyaw * cp * sr, -dpitch * sr + dyaw * cp * cr


def rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q) v: a body-frame vector expressed in the world frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 * (q_vec x v); v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def body_z(q: Quat) -> Vec3:
    """The body z axis in the world frame (R-bar of the paper), i.e. R(q) e3."""
    w, x, y, z = q
    return 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)


def thrust_and_tilt(alpha: Vec3, yaw_d_rad: float, mass_kg: float, max_thrust_n: float) -> tuple[float, float, float]:
    """(7), (8): (T in N bounded by ``max_thrust_n``, phi_d, theta_d in rad); needs alpha_z > 0."""
    ax, ay, az = alpha
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    sy, cy = math.sin(yaw_d_rad), math.cos(yaw_d_rad)
    sin_roll = (ax * sy - ay * cy) / norm
    roll_d = math.asin(1.0 if sin_roll > 1.0 else -1.0 if sin_roll < -1.0 else sin_roll)
    pitch_d = math.atan((ax * cy + ay * sy) / az)
    thrust = mass_kg * norm
    return (thrust if thrust < max_thrust_n else max_thrust_n), roll_d, pitch_d

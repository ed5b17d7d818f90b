"""The position transformation (2) of one axis, its derivatives, and its inverse.

For a bounded axis L < beta < U:
    p-bar = ln(beta - L) - ln(U - beta)
    c     = d p-bar / d beta = (U - L) / ((beta - L)(U - beta))
    c'    = d c / d beta     = (L - U)(L + U - 2 beta) / ((beta - L)^2 (U - beta)^2)
so with beta = nu - Delta:
    p-bar-dot  = c (nu-dot - Delta-dot)
    p-bar-ddot = c nu-ddot + eta,  eta = c' (nu-dot - Delta-dot)^2 - c Delta-ddot   (4)
(the paper prints Delta-dot in the last term of eta; the derivation gives Delta-ddot).
An unbounded axis (``bounds is None``) uses p-bar = beta, c = 1, c' = 0, as the paper's
experiment does. Pure scalar math.

:func:`axis_kinematics` is the readable spec of one axis. :func:`kinematics_xyz` computes
the same for the three axes at once (the controller's hot path: no per-axis calls or
tuples), on spans prepared once by :func:`span_of`, with two rewrites that agree to
rounding (~1e-16 relative): p-bar = ln(a / b) and c' = c (a - b) / (a b), where
a = beta - L, b = U - beta (one logarithm and four operations fewer per axis).
"""

from __future__ import annotations

import math
from typing import Optional

Bounds = Optional[tuple[float, float]]
Span = Optional[tuple[float, float, float]]  # one axis as (L, U, U - L) in m, or None: see span_of
Vec3 = tuple[float, float, float]
CLAMP_FRACTION = 1e-6  # of the box width: how far inside an escaped beta is taken to be


def pbar_of(beta_m: float, bounds: Bounds) -> float:
    """Transformed coordinate p-bar of beta; raises ValueError outside the box."""
    if bounds is None:
        return beta_m
    lower, upper = bounds
    return math.log(beta_m - lower) - math.log(upper - beta_m)


def c_of(beta_m: float, bounds: Bounds) -> float:
    """c = d p-bar / d beta (1 on an unbounded axis)."""
    if bounds is None:
        return 1.0
    lower, upper = bounds
    return (upper - lower) / ((beta_m - lower) * (upper - beta_m))


def dc_of(beta_m: float, bounds: Bounds) -> float:
    """c' = d c / d beta (0 on an unbounded axis)."""
    if bounds is None:
        return 0.0
    lower, upper = bounds
    a, b = beta_m - lower, upper - beta_m
    return (lower - upper) * (lower + upper - 2.0 * beta_m) / (a * a * b * b)


def beta_of(pbar: float, bounds: Bounds) -> float:
    """Inverse of (2): beta = L + (U - L) / (1 + exp(-p-bar)), computed without overflow."""
    if bounds is None:
        return pbar
    lower, upper = bounds
    if pbar >= 0.0:
        return lower + (upper - lower) / (1.0 + math.exp(-pbar))
    e = math.exp(pbar)
    return lower + (upper - lower) * e / (1.0 + e)


def axis_kinematics(
    pos_m: float, vel_m_s: float, delta_m: float, delta_rate_m_s: float, delta_accel_m_s2: float, bounds: Bounds
) -> tuple[float, float, float, float, float]:
    """(beta, p-bar, p-bar-dot, c, eta) of one axis from the measured position and velocity."""
    beta = pos_m - delta_m
    dbeta = vel_m_s - delta_rate_m_s
    if bounds is None:
        return beta, beta, dbeta, 1.0, -delta_accel_m_s2
    lower, upper = bounds
    a, b = beta - lower, upper - beta
    width = upper - lower
    if a <= 0.0 or b <= 0.0:
        # Outside the box (only a plant the law does not model can do this): act as if just
        # inside, so the law keeps pushing back instead of failing. Runners count violations.
        a, b = _inside(a, width)
    c = width / (a * b)
    dc = -width * (b - a) / (a * a * b * b)
    return beta, math.log(a) - math.log(b), c * dbeta, c, dc * dbeta * dbeta - c * delta_accel_m_s2


def _inside(a_m: float, width_m: float) -> tuple[float, float]:
    """(beta - L, U - beta) of an escaped beta taken as just inside (see axis_kinematics)."""
    if a_m <= 0.0:
        a_m = CLAMP_FRACTION * width_m
        return a_m, width_m - a_m
    b_m = CLAMP_FRACTION * width_m
    return width_m - b_m, b_m


def span_of(bounds: Bounds) -> Span:
    """``bounds`` with the width precomputed, for :func:`kinematics_xyz`."""
    return None if bounds is None else (bounds[0], bounds[1], bounds[1] - bounds[0])


def kinematics_xyz(
    pos_m: Vec3, vel_m_s: Vec3, delta: tuple[Vec3, Vec3, Vec3], spans: tuple[Span, Span, Span]
) -> tuple[Vec3, Vec3, Vec3, Vec3, Vec3]:
    """:func:`axis_kinematics` of x, y, z, unrolled: (beta, p-bar, p-bar-dot, c, eta) as
    3-tuples (equal to the per-axis function's to rounding, see the module docstring).

    ``delta`` is (Delta, Delta-dot, Delta-ddot), ``spans`` the axes' :func:`span_of`."""
    log = math.log
    (dx, dy, dz), (ddx, ddy, ddz), (dddx, dddy, dddz) = delta
    box_x, box_y, box_z = spans
    # x: beta = nu - Delta; (2): p-bar = ln(a / b), c = (U - L) / (a b);
    # (4): p-bar-dot = c beta-dot, eta = c' beta-dot^2 - c Delta-ddot, c' = c (a - b) / (a b)
    bx, dbx = pos_m[0] - dx, vel_m_s[0] - ddx
    if box_x is None:
        px, vx, cx, ex = bx, dbx, 1.0, -dddx
    else:
        lower, upper, width = box_x
        a, b = bx - lower, upper - bx
        if a <= 0.0 or b <= 0.0:
            a, b = _inside(a, width)
        ab = a * b
        cx = width / ab
        px, vx = log(a / b), cx * dbx
        ex = cx * (a - b) / ab * dbx * dbx - cx * dddx
    # y
    by, dby = pos_m[1] - dy, vel_m_s[1] - ddy
    if box_y is None:
        py, vy, cy, ey = by, dby, 1.0, -dddy
    else:
        lower, upper, width = box_y
        a, b = by - lower, upper - by
        if a <= 0.0 or b <= 0.0:
            a, b = _inside(a, width)
        ab = a * b
        cy = width / ab
        py, vy = log(a / b), cy * dby
        ey = cy * (a - b) / ab * dby * dby - cy * dddy
    # z
    bz, dbz = pos_m[2] - dz, vel_m_s[2] - ddz
    if box_z is None:
        pz, vz, cz, ez = bz, dbz, 1.0, -dddz
    else:
        lower, upper, width = box_z
        a, b = bz - lower, upper - bz
        if a <= 0.0 or b <= 0.0:
            a, b = _inside(a, width)
        ab = a * b
        cz = width / ab
        pz, vz = log(a / b), cz * dbz
        ez = cz * (a - b) / ab * dbz * dbz - cz * dddz
    return (bx, by, bz), (px, py, pz), (vx, vy, vz), (cx, cy, cz), (ex, ey, ez)

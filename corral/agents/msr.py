"""W-MSR, the trimming of resilient consensus, beside the law's (3): pure functions.

W-MSR (LeBlanc, Zhang, Koutsoukos, Sundaram, IEEE JSAC 2013): each normal agent, per
axis, leaves out of its update up to F of its in-neighbours whose value is larger than its
own and up to F whose value is smaller (fewer than F larger: all the larger ones; a value
equal to its own is kept), then runs the usual update on the rest. Here the value of axis
nu is p-bar_j (the law's coordinate, (2)) and "own" is the UAV's own p-bar_i, so the sign
that decides is the one of the law's own difference p-bar_j - p-bar_i; the neighbours left
out of the position sum of (3a) are left out of its velocity sum too (p-bar-dot_j, the
same axis). Yaw (3b) is trimmed the same way on the wrapped difference wrap(psi_j - psi_i)
(a liar can steer yaw as well), with psi-dot_j following psi_j. With F = 0 nothing is left
out: the paper's law (the controller keeps its own inlined loop for that case).

Ties at the cut are broken by id, so every runner leaves out the same neighbours: of the
larger values the largest go first and, among equal ones, the larger id; of the smaller
values the smallest go first and, among equal ones, the smaller id (sorting (d, id)).

:func:`left_out` is the rule on one axis; :func:`kept` is its form on values (the brief
form of the rule); :func:`resilient_sums` is what the controller's F >= 1 path computes
per tick: the raw sums of (3a) and (3b) over the kept neighbours, in the inlined loop's
own arithmetic and order (so with F = 0 it gives that loop's floats bit for bit);
:func:`slew_limited` bounds how fast the resulting reference rate may change.
Theory: docs/theory.md#resilient-consensus. Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Optional

from corral.messages import Share
from corral.rotation import wrap_angle

Vec3 = tuple[float, float, float]
PI, NEG_PI = 3.141592653589793, -3.141592653589793
AXES = ("x", "y", "z", "yaw")  # the four values trimmed per neighbour and tick


def left_out(differences: Sequence[tuple[int, float]], f: int) -> list[int]:
    """The ids W-MSR leaves out of one axis, given each neighbour's (id, value_j - value_i):
    up to ``f`` of the positive differences (the largest) and up to ``f`` of the negative
    ones (the smallest); zero differences are kept. Ties: see the module docstring."""
    if f <= 0:
        return []
    above = sorted((d, j) for j, d in differences if d > 0.0)
    below = sorted((d, j) for j, d in differences if d < 0.0)
    return [j for _, j in above[max(0, len(above) - f) :]] + [j for _, j in below[:f]]


def left_out_one(differences: Sequence[tuple[int, float]]) -> tuple[Optional[int], Optional[int]]:
    """:func:`left_out` for f = 1 in one pass: (the id of the largest positive difference,
    the id of the smallest negative one), None where there is none; ties as there."""
    hi = lo = None
    d_hi = d_lo = 0.0
    for j, d in differences:
        if d > 0.0:
            if hi is None or d > d_hi or (d == d_hi and j > hi):
                hi, d_hi = j, d
        elif d < 0.0 and (lo is None or d < d_lo or (d == d_lo and j < lo)):
            lo, d_lo = j, d
    return hi, lo


def kept(own: float, neighbours: Sequence[tuple[int, float, float]], f: int) -> list[tuple[int, float, float]]:
    """Of ``neighbours`` as (id, a_ij, value_j), those W-MSR keeps around ``own``, in order."""
    out = set(left_out([(j, v - own) for j, _, v in neighbours], f))
    return [n for n in neighbours if n[0] not in out]


def _wrapped(d: float) -> float:
    """wrap_angle, skipped when already in [-pi, pi) (as Controller.command does)."""
    return d if NEG_PI <= d < PI else wrap_angle(d)


def resilient_sums(
    neighbours: Mapping[int, float],
    shares: Mapping[int, Share],
    pbar: Vec3,
    pbar_dot: Vec3,
    yaw_rad: float,
    yaw_rate_rad_s: float,
    f: int,
) -> tuple[tuple[float, ...], int, dict[int, int], tuple[float, float, float, float]]:
    """The sums of (3a), (3b) over the neighbours W-MSR keeps, per axis, before k1 and k2:

    ((sum a (p-bar_j - p-bar_i) per axis, sum a (p-bar-dot_j - p-bar-dot_i) per axis,
      sum a |p-bar_j - p-bar_i| per axis, sum a wrap(psi_j - psi_i), sum a (psi-dot_j - psi-dot_i)),
     shares missing, {j: values of j left out this tick},
     (sum a per axis over the neighbours kept in its sums, and for the yaw's)).

    ``neighbours``: j -> a_ij; a neighbour without a share in ``shares`` is missing and is
    not among the values trimmed (as in the law, it is left out of every sum)."""
    px, py, pz = pbar
    vx, vy, vz = pbar_dot
    present = []
    missing = 0
    for j, a in neighbours.items():
        n = shares.get(j)
        if n is None:
            missing += 1
        else:
            present.append((j, a, n))
    trimmed: dict[int, int] = {}
    if f > 0 and present:
        diffs = (
            [(j, n.pbar[0] - px) for j, _, n in present],
            [(j, n.pbar[1] - py) for j, _, n in present],
            [(j, n.pbar[2] - pz) for j, _, n in present],
            [(j, _wrapped(n.yaw_rad - yaw_rad)) for j, _, n in present],
        )
        if f == 1:  # (the usual case: one pass per axis, no sorting)
            cut = tuple([j for j in left_out_one(d) if j is not None] for d in diffs)
        else:
            cut = tuple(left_out(d, f) for d in diffs)
        for axis in cut:
            for j in axis:
                trimmed[j] = trimmed.get(j, 0) + 1
        out_x, out_y, out_z, out_yaw = cut
    else:
        out_x = out_y = out_z = out_yaw = ()
    rx = ry = rz = ax = ay = az = sx = sy = sz = yr = ya = wx = wy = wz = wyaw = 0.0
    for j, a, n in present:  # the inlined loop's arithmetic, axis by axis
        jx, jy, jz = n.pbar
        kx, ky, kz = n.pbar_dot
        if j not in out_x:
            wx += a
            dx = a * (jx - px)
            rx += dx
            sx += abs(dx)
            ax += a * (kx - vx)
        if j not in out_y:
            wy += a
            dy = a * (jy - py)
            ry += dy
            sy += abs(dy)
            ay += a * (ky - vy)
        if j not in out_z:
            wz += a
            dz = a * (jz - pz)
            rz += dz
            sz += abs(dz)
            az += a * (kz - vz)
        if j not in out_yaw:
            wyaw += a
            yr += a * _wrapped(n.yaw_rad - yaw_rad)
            ya += a * (n.yaw_rate_rad_s - yaw_rate_rad_s)
    return (rx, ry, rz, ax, ay, az, sx, sy, sz, yr, ya), missing, trimmed, (wx, wy, wz, wyaw)


def slew_limited(rate: Vec3, last: Sequence[float], c: Vec3, step_m_s: float) -> Vec3:
    """W-MSR's reference rate (3a), moved from the ``last`` tick's by at most ``step_m_s``
    (the governor's reference acceleration times the step; the governor off, no limit) in beta space (a p-bar-dot over
    c, per axis). The neighbours W-MSR keeps change from tick to tick, and a liar's value it
    keeps, inside the normals' range, may jump every tick (noise): the rate (3a) then jumps,
    and the tracking loop turns each jump into a tilt (docs/theory.md#what-is-only-measured).
    Bounded so, the reference accelerates no faster than the governor lets it; the rate
    still goes where (3a) points, a few ticks later. Only with ``[resilience] f`` >= 1."""
    lx, ly, lz = last
    dx, dy, dz = (rate[0] - lx) / c[0], (rate[1] - ly) / c[1], (rate[2] - lz) / c[2]
    d2 = dx * dx + dy * dy + dz * dz
    if d2 <= step_m_s * step_m_s:
        return rate
    k = step_m_s / math.sqrt(d2)
    return lx + k * (rate[0] - lx), ly + k * (rate[1] - ly), lz + k * (rate[2] - lz)

"""Formation offsets Delta_i(t) with their first and second time derivatives.

The law needs Delta, Delta-dot and Delta-ddot (eta in (4) uses Delta-ddot). Offsets are
the Structs ``CircleOffset`` / ``ConstantOffset`` (defined here: the ``offset`` of a
scenario's ``[[uav]]``, and of offset edits), or a :class:`Transition`
between two of them (a live offset edit), which blends with a quintic smoothstep so that
Delta-dot and Delta-ddot stay continuous. :func:`offset_at` gives one sample;
:func:`sampler` prepares an offset once and gives the same numbers as a function of t
(for the controller's hot path). Pure scalar math.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Optional, Union

import msgspec

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


class CircleOffset(
    msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True, tag="circle", tag_field="kind"
):
    """Delta = radius * [cos th, sin th, 0] + center, th = phase + rate * t."""

    radius: float  # m
    rate: float = 0.0  # rad/s (negative turns clockwise seen from above)
    phase: float = 0.0  # rad
    center: Vec3 = (0.0, 0.0, 0.0)  # m


class ConstantOffset(
    msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True, tag="constant", tag_field="kind"
):
    """Delta = value, constant."""

    value: Vec3  # m


Offset = Union[CircleOffset, ConstantOffset]


class OffsetSample(NamedTuple):
    value: Vec3  # Delta, m
    rate: Vec3  # d/dt Delta, m/s
    accel: Vec3  # d2/dt2 Delta, m/s^2


class Transition(NamedTuple):
    """From ``old`` to ``new`` over [start_s, start_s + duration_s] (quintic smoothstep)."""

    old: AnyOffset
    new: AnyOffset
    start_s: float
    duration_s: float


AnyOffset = Union[Offset, Transition, None]
Parts = tuple[Vec3, Vec3, Vec3]  # (Delta m, Delta-dot m/s, Delta-ddot m/s^2), as offset_at


def _smoothstep(u: float) -> tuple[float, float, float]:
    """s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1], with s' and s''; s', s'' vanish at the ends."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def offset_at(offset: AnyOffset, t_s: float) -> OffsetSample:
    """Delta(t), Delta-dot(t), Delta-ddot(t) for any offset; None means no offset."""
    if offset is None:
        return OffsetSample(ZERO, ZERO, ZERO)
    if isinstance(offset, CircleOffset):
        r, w = offset.radius, offset.rate
        th = offset.phase + w * t_s
        c, s = math.cos(th), math.sin(th)
        cx, cy, cz = offset.center
        return OffsetSample(
            (cx + r * c, cy + r * s, cz), (-r * w * s, r * w * c, 0.0), (-r * w * w * c, -r * w * w * s, 0.0)
        )
    if isinstance(offset, ConstantOffset):
        return OffsetSample(tuple(offset.value), ZERO, ZERO)  # type: ignore[arg-type]
    if isinstance(offset, Transition):
        u = (t_s - offset.start_s) / offset.duration_s
        if u >= 1.0:
            return offset_at(offset.new, t_s)
        a = offset_at(offset.old, t_s)
        if u <= 0.0:
            return a
        b = offset_at(offset.new, t_s)
        s, ds, dds = _smoothstep(u)
        ds /= offset.duration_s
        dds /= offset.duration_s * offset.duration_s
        value = tuple(a.value[k] + s * (b.value[k] - a.value[k]) for k in range(3))
        rate = tuple(a.rate[k] + s * (b.rate[k] - a.rate[k]) + ds * (b.value[k] - a.value[k]) for k in range(3))
        accel = tuple(
            a.accel[k]
            + s * (b.accel[k] - a.accel[k])
            + 2.0 * ds * (b.rate[k] - a.rate[k])
            + dds * (b.value[k] - a.value[k])
            for k in range(3)
        )
        return OffsetSample(value, rate, accel)  # type: ignore[arg-type]
    raise TypeError(f"not an offset: {offset!r}")


def sampler(offset: AnyOffset) -> Callable[[float], Parts]:
    """t -> offset_at(offset, t) as a plain tuple, the same floats, with all that does not
    depend on t computed once: a constant offset is a constant, a circle keeps only its
    cos and sin per call (the controller calls it every tick; a NamedTuple costs more to
    build than that math). A transition, short-lived, uses offset_at itself."""
    if isinstance(offset, CircleOffset):
        r, w, phase = offset.radius, offset.rate, offset.phase
        cx, cy, cz = offset.center
        rw, neg_rw, neg_rww = r * w, -r * w, -r * w * w  # m/s, m/s, m/s^2, as in offset_at
        cos, sin = math.cos, math.sin

        def circle(t_s: float) -> Parts:
            th = phase + w * t_s
            c, s = cos(th), sin(th)
            return (cx + r * c, cy + r * s, cz), (neg_rw * s, rw * c, 0.0), (neg_rww * c, neg_rww * s, 0.0)

        return circle
    if offset is None or isinstance(offset, ConstantOffset):
        fixed = tuple(offset_at(offset, 0.0))
        return lambda t_s: fixed  # type: ignore[return-value]
    if isinstance(offset, Transition):
        return lambda t_s: offset_at(offset, t_s)  # type: ignore[return-value]
    raise TypeError(f"not an offset: {offset!r}")


def settled(offset: AnyOffset, t_s: float) -> Optional[Offset]:
    """The plain offset a transition has become by ``t_s`` (or the offset itself)."""
    while isinstance(offset, Transition) and t_s >= offset.start_s + offset.duration_s:
        offset = offset.new
    return offset  # type: ignore[return-value]


__all__ = [
    "OffsetSample",
    "Transition",
    "AnyOffset",
    "offset_at",
    "sampler",
    "settled",
    "CircleOffset",
    "ConstantOffset",
]


class SampledOffset:
    """A holder of one UAV's offset Delta_i and its :func:`sampler`, made again whenever the
    offset is set (a law's: the framework sets it at every configuration change)."""

    _offset: AnyOffset
    _delta_at: Callable[[float], Parts]

    @property
    def offset(self) -> AnyOffset:
        """Delta_i: a scenario offset, a transition, or None."""
        return self._offset

    @offset.setter
    def offset(self, offset: AnyOffset) -> None:
        self._offset = offset
        self._delta_at = sampler(offset)

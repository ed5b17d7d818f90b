"""How long a live offset transition must take for the vehicle to follow it.

beta = p - Delta: while a UAV's offset Delta moves, the vehicle must move with it to keep
its beta where the consensus holds it, and what it cannot follow shows up in beta. An offset
edit asks for a quintic blend (:mod:`corral.offsets`) of a length the user picks; 1.5 m in
0.7 s peaks at 17.7 m/s^2, several times what a Crazyflie has, and near a wall the lag pushes
beta through it. So the supervisor governs the edit as the governor
(:mod:`corral.agents.governor`) governs the reference: the offset may take at most
``OFFSET_SHARE`` of the envelope's planned acceleration and of its cruise speed
(:mod:`corral.theory.envelope`), leaving the rest for the consensus and for braking at a wall, and
a transition asked shorter than that is lengthened to the shortest that keeps within both
(:func:`paced_duration_s`). The blend's peaks are measured on the transition itself
(sampled), so a blend between two moving offsets (a turning circle to a constant) is paced
by what it really asks. An offset whose own motion asks too much (a circle turning too fast)
cannot be paced by any transition: it is refused with the figures (:class:`TooFast`).
Pure scalar math.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from corral.offsets import AnyOffset, CircleOffset, Offset, Transition, offset_at
from corral.theory.envelope import Envelope

OFFSET_SHARE = 0.5  # of the envelope's planned acceleration and cruise speed, what a formation move may take
SAMPLES = 96  # points on a transition where its speed and acceleration are measured
MAX_TRANSITION_S = 120.0  # no transition is lengthened past this (an offset that needs more is refused)


class Budget(NamedTuple):
    """What an offset's motion may ask of the vehicle."""

    accel_m_s2: float
    speed_m_s: float


class TooFast(ValueError):
    """An offset whose own motion asks more than the budget; the message says by how much."""


def budget_of(env: Envelope) -> Budget:
    """``OFFSET_SHARE`` of the governor's planned acceleration (the envelope's fraction of its
    slowest axis) and of its cruise speed."""
    planned = env.fraction * min(env.up_m_s2, env.down_m_s2, env.horizontal_m_s2)
    return Budget(OFFSET_SHARE * planned, OFFSET_SHARE * env.cruise_speed_m_s)


def _norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def own_demand(offset: Optional[Offset]) -> tuple[float, float]:
    """(acceleration m/s^2, speed m/s) an offset asks for by itself, for good (a circle turning)."""
    if isinstance(offset, CircleOffset):
        r, w = abs(offset.radius), abs(offset.rate)
        return r * w * w, r * w
    return 0.0, 0.0


def peaks(offset: AnyOffset, start_s: float, duration_s: float) -> tuple[float, float]:
    """The largest |Delta-ddot| and |Delta-dot| of ``offset`` over [start_s, start_s + duration_s]."""
    accel = speed = 0.0
    for k in range(SAMPLES + 1):
        sample = offset_at(offset, start_s + duration_s * k / SAMPLES)
        accel, speed = max(accel, _norm(sample.accel)), max(speed, _norm(sample.rate))
    return accel, speed


def paced_duration_s(old: AnyOffset, new: Optional[Offset], start_s: float, asked_s: float, budget: Budget) -> float:
    """The length the transition from ``old`` (as it moves from ``start_s``) to ``new`` takes:
    ``asked_s``, or longer, the shortest found whose acceleration and speed stay within
    ``budget``. Raises :class:`TooFast` where ``new`` itself asks more than the budget."""
    accel, speed = own_demand(new)
    if accel > budget.accel_m_s2 or speed > budget.speed_m_s:
        assert isinstance(new, CircleOffset)
        raise TooFast(
            f"the circle of radius {abs(new.radius):g} m at {abs(new.rate):g} rad/s asks {accel:.2f} m/s^2 and"
            f" {speed:.2f} m/s of the vehicle, more than the {budget.accel_m_s2:.2f} m/s^2 and"
            f" {budget.speed_m_s:.2f} m/s its envelope leaves for a formation's motion"
        )
    duration = asked_s
    # what the offset in force asks already (a scenario's fast circle): never a reason to refuse a move away
    was_accel, was_speed = peaks(old, start_s, MAX_TRANSITION_S)
    limit_accel, limit_speed = max(budget.accel_m_s2, was_accel), max(budget.speed_m_s, was_speed)
    for _ in range(40):  # the blend's own part scales as 1/T^2 and 1/T; the offsets' own motion does not
        accel, speed = peaks(Transition(old, new, start_s, duration), start_s, duration)
        over = max(accel / limit_accel, speed / limit_speed)
        if over <= 1.0:
            return duration
        if duration >= MAX_TRANSITION_S:
            break
        duration = min(MAX_TRANSITION_S, duration * max(1.05, math.sqrt(over) * 1.02))
    raise TooFast(
        f"no transition up to {MAX_TRANSITION_S:g} s keeps the move within the {budget.accel_m_s2:.2f} m/s^2 and"
        f" {budget.speed_m_s:.2f} m/s the vehicle's envelope leaves for a formation's motion"
    )

"""Prediction of the own state over the control round trip, in realtime (a Smith predictor).

A command computed from the state of tick k acts on the vehicle only once it has crossed
the wire and the plant has flown it: ``State.command_delay_s`` later (the plant measures it
on its own clock, as the age of the state its commands answer when first flown, and stamps
it on every state, so no clocks need comparing). An uncompensated position loop over a
round trip of 200 ms or more oscillates into the walls (docs/theory.md#delay). So the agent
computes its command for the state it predicts for then: from the measured position and
velocity, the commands it sent during the last round trip (those the plant flies between
the measurement and the new command), each held one control period, in order:

    a_m = (T_m / m) R(phi_m, theta_m, psi_m) e_z - g e_z        (what command m asks for)
    p <- p + v h + a_m h^2 / 2,   v <- v + a_m h                (m over the last n = d / h)

which assumes the onboard attitude follows its set-point (the attitude loop is several times
faster than the position loop). Where fewer commands are known than the delay spans, the
rest is at constant velocity. Attitude and body rates are left as measured. The time of the
predicted state is the measured one plus the delay, so the reference (3) and the offset are
taken at the time the command acts.

Lockstep has no delay to predict over (``command_delay_s`` is 0): nothing here runs, so
lockstep stays bit for bit ``corral sim``. Pure: no I/O, no clocks.
"""

from __future__ import annotations

import math
from collections import deque

import msgspec

from corral.messages import Command, State
from corral.vehicle import GRAVITY_M_S2

Vec3 = tuple[float, float, float]

MAX_HORIZON_S = 1.0  # never predicts further (the watchdog flies no command answering an older state)


def acceleration_of(command: Command, mass_kg: float) -> Vec3 | None:
    """The world-frame acceleration a command asks for, m/s^2: thrust along the body z axis
    of its attitude set-point (Z-Y-X Euler angles, as (8) gives them), less gravity; None
    for a torque command without its set-point."""
    roll, pitch, yaw = command.roll_d_rad, command.pitch_d_rad, command.yaw_d_rad  # (both kinds carry them)
    if roll is None or pitch is None or yaw is None:
        return None
    f = command.thrust_n / mass_kg
    sr, cr, sp, cp, sy, cy = (
        math.sin(roll),
        math.cos(roll),
        math.sin(pitch),
        math.cos(pitch),
        math.sin(yaw),
        math.cos(yaw),
    )
    return (f * (cy * sp * cr + sy * sr), f * (sy * sp * cr - cy * sr), f * cp * cr - GRAVITY_M_S2)


class Predictor:
    """One UAV's commands of the last :data:`MAX_HORIZON_S` and the state they lead to."""

    def __init__(self, *, mass_kg: float, period_s: float) -> None:
        self.mass_kg, self.period_s = mass_kg, period_s
        self.sent: deque[Vec3] = deque(maxlen=max(1, math.ceil(MAX_HORIZON_S / period_s)))  # oldest first

    def command_sent(self, command: Command) -> None:
        a = acceleration_of(command, self.mass_kg)
        if a is not None:
            self.sent.append(a)

    def ahead(self, state: State) -> State:
        """``state`` predicted ``state.command_delay_s`` ahead (at most :data:`MAX_HORIZON_S`);
        ``state`` itself where there is no delay."""
        delay_s = min(state.command_delay_s, MAX_HORIZON_S)
        if not delay_s > 0.0:
            return state
        h = self.period_s
        n = min(len(self.sent), int(delay_s / h + 0.5))
        (x, y, z), (vx, vy, vz) = state.pos_world_m, state.vel_world_m_s
        sent = self.sent
        for k in range(len(sent) - n, len(sent)):  # the last n, oldest first
            ax, ay, az = sent[k]
            x, y, z = x + h * (vx + 0.5 * h * ax), y + h * (vy + 0.5 * h * ay), z + h * (vz + 0.5 * h * az)
            vx, vy, vz = vx + h * ax, vy + h * ay, vz + h * az
        rest = delay_s - n * h
        if rest > 0.0:
            x, y, z = x + rest * vx, y + rest * vy, z + rest * vz
        return msgspec.structs.replace(
            state, t_s=state.t_s + delay_s, pos_world_m=(x, y, z), vel_world_m_s=(vx, vy, vz)
        )

"""What the vehicle can really do: its accelerations, and what the governor plans with.

From the vehicle's parameters (mass, the motors' total thrust) and the law's own bounds
(the tilt limit of alpha, alpha_z >= ``alpha_z_min_g`` g), the accelerations in the world
frame that the law can get out of the vehicle, holding altitude where it matters:

- up:         T_max / m - g                       (level, full thrust)
- down:       g (1 - alpha_z_min_g)               (the law never asks alpha_z below that)
- horizontal: g tan(theta), theta = min(the law's tilt limit, acos(m g / T_max))
              (the tilt at which full thrust still holds altitude)

The governor (:mod:`corral.agents.governor`) plans with ``envelope_fraction`` of each (default
one half); the rest is the margin for tracking errors, the attitude's lag (the attitude
loop needs about 0.2 s to reach a new tilt) and the mixer's moment reserve. It bounds the
speed of the consensus reference at ``cruise_speed_m_s``, from which the planned braking
stops the vehicle within ``CRUISE_BRAKING_M``. Pure: no I/O.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from corral.scenario import Control
from corral.vehicle import GRAVITY_M_S2, VehicleParams

CRUISE_BRAKING_M = 1.0  # the planned braking distance from the cruise speed, m


class Envelope(NamedTuple):
    thrust_to_weight: float
    tilt_limit_deg: float  # the tilt the law allows and full thrust can hold at, deg
    up_m_s2: float  # the vehicle's accelerations (world frame)
    down_m_s2: float
    horizontal_m_s2: float
    fraction: float  # of these, what the governor plans with
    cruise_speed_m_s: float  # the bound on the reference's speed in beta-space

    @property
    def brake_up_m_s2(self) -> float:
        """Planned deceleration of a UAV moving down (the thrust pushes up)."""
        return self.fraction * self.up_m_s2

    @property
    def brake_down_m_s2(self) -> float:
        """Planned deceleration of a UAV moving up (gravity, less thrust)."""
        return self.fraction * self.down_m_s2

    @property
    def brake_horizontal_m_s2(self) -> float:
        return self.fraction * self.horizontal_m_s2

    def braking_distance_m(self, speed_m_s: float, axis: int, towards_upper: bool) -> float:
        """Distance the planned deceleration needs to stop from ``speed_m_s`` on ``axis``."""
        return speed_m_s * speed_m_s / (2.0 * self.brake_m_s2(axis, towards_upper))

    def brake_m_s2(self, axis: int, towards_upper: bool) -> float:
        """Planned deceleration of a UAV moving along ``axis`` towards its upper (or lower)
        wall. x and y share the horizontal acceleration (braking on both at once), so each
        gets 1/sqrt(2) of it."""
        if axis < 2:
            return self.brake_horizontal_m_s2 / math.sqrt(2.0)
        return self.brake_down_m_s2 if towards_upper else self.brake_up_m_s2

    @property
    def alpha_z_range_m_s2(self) -> tuple[float, float]:
        """The vertical component of alpha the governor lets the loop ask for: g less the
        planned downward acceleration, to g plus the planned upward one. The lower end keeps
        horizontal authority (alpha_z tan(tilt)) for braking while the UAV descends."""
        return GRAVITY_M_S2 - self.brake_down_m_s2, GRAVITY_M_S2 + self.brake_up_m_s2


def envelope(vehicle: VehicleParams, control: Control) -> Envelope:
    """The envelope of ``vehicle`` flown with ``control``'s bounds (see the module docstring)."""
    g = GRAVITY_M_S2
    thrust_accel = vehicle.max_thrust_n / vehicle.mass_kg  # m/s^2 at full thrust
    holding = math.degrees(math.acos(min(1.0, g / thrust_accel)))
    tilt = min(control.max_tilt_deg, holding)
    up = max(0.0, thrust_accel - g)
    down = g * (1.0 - control.alpha_z_min_g)
    horizontal = g * math.tan(math.radians(tilt))
    fraction = control.envelope_fraction
    slowest = fraction * min(up, down, horizontal)
    cruise = math.sqrt(2.0 * slowest * CRUISE_BRAKING_M)
    return Envelope(thrust_accel / g, tilt, up, down, horizontal, fraction, cruise)

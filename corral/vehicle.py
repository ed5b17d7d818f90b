"""Quadrotor parameters: the Crazyflie 2.x preset and a scenario's overrides.

Sources of each value are in ``corral/plant/README.md``. Pure: no MuJoCo here, so the agents
(which need mass, inertia and the thrust limit for the law) can import it too.
"""

from __future__ import annotations

from typing import NamedTuple

from corral.scenario import Vehicle

GRAVITY_M_S2 = 9.81


def yaw_torque_bound_n_m(
    thrust_n: float, torque_x_n_m: float, torque_y_n_m: float, arm_m: float, yaw_torque_per_thrust_m: float
) -> float:
    """The largest |tau_z| an X mixer gives beside ``thrust_n`` and the roll and pitch
    torques intact: each motor is T/4 -+ tau_x/4a -+ tau_y/4a -+ tau_z/4k and must stay
    >= 0, so |tau_z| <= k (T - (|tau_x| + |tau_y|) / a), 0 if nothing is left. (The plant's
    mixer lets yaw give way by it; the governor bounds the law's yaw torque by it.)"""
    room = thrust_n - (abs(torque_x_n_m) + abs(torque_y_n_m)) / arm_m
    return yaw_torque_per_thrust_m * room if room > 0.0 else 0.0


class VehicleParams(NamedTuple):
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]  # diagonal, body x, y, z
    arm_m: float  # motor position per axis: motors at (+-arm_m, +-arm_m) in the body x-y plane
    max_thrust_per_motor_n: float
    yaw_torque_per_thrust_m: float  # rotor drag torque / thrust

    @property
    def max_thrust_n(self) -> float:
        return 4.0 * self.max_thrust_per_motor_n

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * GRAVITY_M_S2


CRAZYFLIE2 = VehicleParams(
    mass_kg=0.027,  # MuJoCo Menagerie bitcraze_crazyflie_2
    inertia_kg_m2=(2.3951e-5, 2.3951e-5, 3.2347e-5),  # Menagerie (Landry, MIT 2015)
    arm_m=0.0325,  # 0.046 m centre to motor, 0.0325 m per axis (Crazyswarm2 sim)
    max_thrust_per_motor_n=0.15,  # ~58 g total lift (Bitcraze pwm-to-thrust; Foerster 2015)
    yaw_torque_per_thrust_m=0.005964552,  # Foerster, ETH 2015
)

PRESETS = {"crazyflie2": CRAZYFLIE2}


def vehicle_params(vehicle: Vehicle) -> VehicleParams:
    """The preset with the scenario's overrides applied."""
    base = PRESETS[vehicle.preset]
    changes = {
        name: getattr(vehicle, name) for name in VehicleParams._fields if getattr(vehicle, name, None) is not None
    }
    if "inertia_kg_m2" in changes:
        changes["inertia_kg_m2"] = tuple(changes["inertia_kg_m2"])
    return base._replace(**changes)

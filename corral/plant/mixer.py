r"""X-configuration rotor mixer: collective thrust and body moment <-> four motor thrusts.

Pure scalar Python (no numpy, no MuJoCo), so the plant and any test can use it.

Layout, body frame x forward, y left, z up, seen from above (the Crazyflie 2.x numbering,
Bitcraze's "M1..M4"; index k in the tuples is motor M(k+1)), with a = ``params.arm_m``::

             x (front)
        M4 cw     M1 ccw         M1 (+a, -a)  front right, spins counter-clockwise
            \   /                M2 (-a, -a)  rear right,  spins clockwise
     y <---   o                  M3 (-a, +a)  rear left,   spins counter-clockwise
            /   \                M4 (+a, +a)  front left,  spins clockwise
        M3 ccw    M2 cw

Each motor pushes f_k >= 0 along body +z at (x_k, y_k, 0). The moment of a force f e3 at
(x, y, 0) is (y f, -x f, 0); a rotor's drag reaction on the body is opposite to its spin,
so a counter-clockwise rotor (spin along +z) twists the body about -z by k f and a
clockwise one about +z, with k = ``params.yaw_torque_per_thrust_m``. Hence::

    T     =      f1 + f2 + f3 + f4
    tau_x =  a (-f1 - f2 + f3 + f4)
    tau_y =  a (-f1 + f2 + f3 - f4)
    tau_z =  k (-f1 + f2 - f3 + f4)

These are the signs of the Crazyflie firmware's force/torque power distribution
(``powerDistributionForceTorque`` in ``power_distribution_quadrotor.c``). The 4x4 matrix
has orthogonal rows, so :func:`motor_thrusts` inverts it exactly. Then, like the
firmware's ``powerDistributionCap``, when a motor would exceed ``max_thrust_per_motor_n``
all four are lowered by the excess (the moment is kept, the collective gives way: at full
thrust a plain clip would leave no moment at all and the attitude loop would go blind),
and finally each motor is clipped to [0, max]. When a motor clips at 0 the moment differs
from the one asked for; :func:`wrench` of the thrusts gives what the vehicle really gets.
A NaN demand on a motor gives 0 (motor off), +inf gives the maximum.
"""

from __future__ import annotations

import math

from corral.vehicle import VehicleParams

Vec3 = tuple[float, float, float]
MotorThrusts = tuple[float, float, float, float]

# Motor positions (x, y) in units of arm_m, and spin sign (+1 counter-clockwise seen from
# above, whose drag reaction on the body is about -z), for M1..M4. For documentation and
# tests; the functions below write the same signs out by hand for speed.
MOTOR_POSITIONS_ARM = ((1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0))
MOTOR_SPIN_SIGN = (1.0, -1.0, 1.0, -1.0)  # tau_z = -k * sum(sign_k * f_k)


def _clip(f_n: float, f_max_n: float) -> float:
    """f clipped to [0, f_max]; NaN (and anything not > 0) gives 0."""
    if not f_n > 0.0:
        return 0.0
    return f_max_n if f_n > f_max_n else f_n


def motor_thrusts(thrust_n: float, torque_body_n_m: Vec3, params: VehicleParams) -> MotorThrusts:
    """Motor thrusts (M1..M4, N) producing collective thrust ``thrust_n`` (N, body +z) and
    ``torque_body_n_m`` (N*m, body x, y, z); capped (all lowered by the excess of the
    highest over the maximum), then each clipped to [0, max_thrust_per_motor_n]."""
    tau_x, tau_y, tau_z = torque_body_n_m
    t = 0.25 * thrust_n
    x = 0.25 * tau_x / params.arm_m
    y = 0.25 * tau_y / params.arm_m
    z = 0.25 * tau_z / params.yaw_torque_per_thrust_m
    f_max = params.max_thrust_per_motor_n
    f1, f2, f3, f4 = t - x - y - z, t - x + y + z, t + x + y - z, t + x - y + z
    # Thrust capping (the firmware's powerDistributionCap): if a motor would exceed the
    # maximum, lower all four by the excess, so the moment survives at full collective.
    excess = max(f1, f2, f3, f4) - f_max
    if 0.0 < excess < math.inf:  # (an infinite demand just clips to the maximum)
        f1, f2, f3, f4 = f1 - excess, f2 - excess, f3 - excess, f4 - excess
    return _clip(f1, f_max), _clip(f2, f_max), _clip(f3, f_max), _clip(f4, f_max)


def wrench(motor_thrusts_n: MotorThrusts, params: VehicleParams) -> tuple[float, Vec3]:
    """(collective thrust N, (tau_x, tau_y, tau_z) N*m in the body frame) of motor thrusts
    M1..M4 (N); the exact inverse of :func:`motor_thrusts` when nothing clips."""
    f1, f2, f3, f4 = motor_thrusts_n
    a = params.arm_m
    k = params.yaw_torque_per_thrust_m
    return (f1 + f2 + f3 + f4, (a * (-f1 - f2 + f3 + f4), a * (-f1 + f2 + f3 - f4), k * (-f1 + f2 - f3 + f4)))


def clipped_wrench(thrust_n: float, torque_body_n_m: Vec3, params: VehicleParams) -> tuple[MotorThrusts, float, Vec3]:
    """(motor thrusts, thrust N, body torque N*m) the vehicle really produces for a demand."""
    f = motor_thrusts(thrust_n, torque_body_n_m, params)
    thrust, torque = wrench(f, params)
    return f, thrust, torque

"""The governor: what the position loop is asked for stays inside the vehicle's envelope.

Theorem 1 assumes unbounded inputs. The paper's law asks, in beta-space, for the speed
p-bar-dot_d / c that the consensus reference (3a) has, and the position loop (6) for the
speed (p-bar-dot_d - lambda_p e) / c that closing the error e = p-bar - p-bar_d at rate
lambda_p needs. Both grow without bound: far references, large k1 a_ij and the transform's
c, small in the middle of the box, make them tens of m/s. A vehicle with 2.3 g of thrust
and a tilt limit cannot fly that, nor brake from it before a wall. Five shapings, per UAV:

1. **Reference** (:meth:`Governor.reference`): the beta-space speed of (3a),
   |p-bar-dot_d / c|, is bounded by the envelope's cruise speed, and the feedforward
   |p-bar-ddot_d / c| by its slowest planned acceleration, each by one positive factor
   on all three axes (direction kept). The reference is integrated with the scaled rate.
2. **Tracking** (:meth:`Governor.error`): per axis, the speed the loop asks for,
   v = (p-bar-dot_d - lambda_p e) / c, is bounded by the cruise speed and, towards a
   wall at distance d, by sqrt(2 a_brake d), the speed from which the planned
   deceleration a_brake stops the vehicle at the wall; where v is over the bound, the
   loop is given the error e' that asks for exactly the bound. The sliding variable
   s = lambda_p e' + e-dot then makes the vehicle approach at that speed.
3. **Acceleration**: alpha_z is kept within g less the planned downward acceleration and
   g plus the planned upward one, so that a descending UAV keeps horizontal authority
   (alpha_z tan(tilt)) to brake with, and alpha_x, alpha_y each within the planned
   horizontal acceleration of an axis (1/sqrt(2) of it), so that a demand on one axis
   never takes the tilt that braking on the other needs.
4. **Heading** (:meth:`Governor.heading`): (8) turns alpha into roll and pitch for the yaw
   psi_d; while the measured yaw is far from psi_d (a UAV that starts at 1 rad, say) that
   tilts the thrust the wrong way, up to 1 rad off. (8) is given the yaw within
   ``HEADING_BAND_RAD`` of the measured one instead; the attitude loop still turns the UAV
   to psi_d.
5. **Yaw torque** (:meth:`Governor.yaw_torque_n_m`, torque mode): the X mixer makes yaw
   from the difference of the motors' thrusts, 0.006 N*m per N: a 1 rad yaw error asks
   for more than all four motors have, the low pair clips at 0 and takes the roll and
   pitch torques and the thrust with it. |tau_z| is bounded by what the motors give with
   the thrust, roll and pitch intact; yaw is the least urgent.

Where none acts the controller computes exactly what the paper's law does (the same
floats: it takes the unshaped values unchanged). Per tick it first runs idle tests, cheap
sufficient conditions that a check would not act (:meth:`Governor.idle_bounds`,
:meth:`Governor.yaw_torque_idle`), and the exact checks only where one fails. With a positive factor on (3a) per UAV
consensus still holds on a digraph with a spanning tree, but omega^T p-bar_d is conserved
only while no reference is scaled, so the consensus point moves while (1.) acts; (2.)-(5.)
do not touch (3a), so omega^T p-bar_d stays conserved whatever the tracking does. The
argument for the box is in docs/theory.md ("The governor"). Pure scalar math.
"""

from __future__ import annotations

import math
from typing import Optional

from corral.rotation import wrap_angle
from corral.theory.envelope import Envelope
from corral.transform import CLAMP_FRACTION
from corral.vehicle import yaw_torque_bound_n_m

HEADING_BAND_RAD = 0.1  # (4.): how far the yaw (8) uses may be from the measured yaw
# How much tighter the idle tests' bounds are than the inequalities they come from: room for
# the rounding of both sides (a few ulps, ~1e-15 relative), many times over.
IDLE_MARGIN = 1e-6

Span = Optional[tuple[float, float, float]]  # (L, U, U - L) of an axis, or None (see corral.transform)


class Governor:
    """The shaping of one UAV's demands, prepared once from the envelope and the box."""

    __slots__ = (
        "cruise_m_s",
        "cruise2",
        "accel_m_s2",
        "accel2",
        "brake_upper",
        "brake_lower",
        "spans",
        "lambda_p",
        "alpha_z_m_s2",
        "horizontal_m_s2",
        "arm_m",
        "yaw_per_thrust_m",
    )

    def __init__(
        self,
        envelope: Envelope,
        spans: tuple[Span, Span, Span],
        lambda_p: float,
        *,
        arm_m: float = 0.0325,
        yaw_per_thrust_m: float = 0.005964552,
    ) -> None:
        self.cruise_m_s = envelope.cruise_speed_m_s
        self.cruise2 = self.cruise_m_s**2
        self.accel_m_s2 = envelope.fraction * min(envelope.up_m_s2, envelope.down_m_s2, envelope.horizontal_m_s2)
        self.accel2 = self.accel_m_s2**2
        # 2 a_brake per axis, moving towards the upper wall / the lower wall
        self.brake_upper = tuple(2.0 * envelope.brake_m_s2(k, True) for k in range(3))
        self.brake_lower = tuple(2.0 * envelope.brake_m_s2(k, False) for k in range(3))
        self.spans = spans
        self.lambda_p = lambda_p
        self.alpha_z_m_s2 = envelope.alpha_z_range_m_s2  # (3.) the vertical demand's range
        self.horizontal_m_s2 = envelope.brake_m_s2(0, True)  # (3.) each horizontal axis' bound
        self.arm_m, self.yaw_per_thrust_m = arm_m, yaw_per_thrust_m  # (5.) the X mixer's

    def reference(
        self, rate: tuple[float, float, float], accel: tuple[float, float, float], c: tuple[float, float, float]
    ) -> tuple[float, float]:
        """(factor on p-bar-dot_d, factor on p-bar-ddot_d), each in (0, 1]: 1 where the
        reference's beta-space speed (accel) is within the bound."""
        vx, vy, vz = rate[0] / c[0], rate[1] / c[1], rate[2] / c[2]
        v2 = vx * vx + vy * vy + vz * vz
        speed = 1.0 if v2 <= self.cruise2 else self.cruise_m_s / math.sqrt(v2)
        ax, ay, az = speed * accel[0] / c[0], speed * accel[1] / c[1], speed * accel[2] / c[2]
        a2 = ax * ax + ay * ay + az * az
        return speed, (speed if a2 <= self.accel2 else speed * self.accel_m_s2 / math.sqrt(a2))

    def idle_bounds(self) -> tuple[float, float, float, float, float, float]:
        """(r2_max, a2_max, k_x, k_y, k_z, c_sum_max): a cheap test that (1.) and (2.) leave a
        tick alone, for the controller's fast path (where it fails the controller runs the
        exact checks, so it decides nothing, it only skips them):

        - |p-bar-dot_d|^2 <= r2_max and |p-bar-ddot_d|^2 <= a2_max: :meth:`reference` gives
          (1, 1);
        - sum_k n_k^2 k_k <= 1 and c_x + c_y + c_z < c_sum_max, with n_k = p-bar-dot_d,k -
          lambda_p e_k: :meth:`error` gives e itself on every axis.

        Why: the speed (2.) bounds is v = n / c. On a bounded axis of width w, a = beta - L
        and b = U - beta, a + b = w, so 1/c = a b / w <= w / 4 and |v| <= |n| w / 4; towards
        the upper wall (room b), v^2 = n^2 a^2 b^2 / w^2 <= n^2 (4 w / 27) b, as a^2 b <=
        4 w^3 / 27 (towards the lower wall a b^2, the same). So n^2 <= min(16 cruise^2 / w^2,
        6.75 B / w), B the smaller of the axis' 2 a_brake, keeps v within both of (2.)'s
        bounds; on an unbounded axis c = 1 and v = n. (1.) likewise, with c >= 4 / w on every
        bounded axis and 1 on an unbounded one. A beta outside the box is taken as
        ``CLAMP_FRACTION`` w inside (:func:`corral.transform.kinematics_xyz`), where c >
        1 / (CLAMP_FRACTION w) and (2.)'s room is not a or b: the bound on the sum of c
        (all positive) excludes it. Every bound is ``IDLE_MARGIN`` tighter than the
        inequality (rounding moves either side by a few ulps)."""
        tight = 1.0 - IDLE_MARGIN
        c_min, widest, k = math.inf, 0.0, []
        for axis, span in enumerate(self.spans):
            if span is None:
                c_min, bound = min(c_min, 1.0), self.cruise2
            else:
                w = span[2]
                c_min, widest = min(c_min, 4.0 / w), max(widest, w)
                brake = min(self.brake_upper[axis], self.brake_lower[axis])
                bound = min(16.0 * self.cruise2 / (w * w), 6.75 * brake / w)
            k.append(1.0 / (tight * bound) if bound > 0.0 else math.inf)  # inf: the test never passes
        c_sum_max = 0.5 / (CLAMP_FRACTION * widest) if widest > 0.0 else math.inf
        c2 = tight * c_min * c_min
        return self.cruise2 * c2, self.accel2 * c2, k[0], k[1], k[2], c_sum_max

    def yaw_torque_n_m(self, thrust_n: float, torque_x_n_m: float, torque_y_n_m: float) -> float:
        """(5.) The largest |tau_z| the X mixer gives with ``thrust_n`` and the roll and
        pitch torques intact (:func:`corral.vehicle.yaw_torque_bound_n_m`)."""
        return yaw_torque_bound_n_m(thrust_n, torque_x_n_m, torque_y_n_m, self.arm_m, self.yaw_per_thrust_m)

    def yaw_torque_idle(self) -> float:
        """k such that tau_x^2 + tau_y^2 + tau_z^2 <= k T^2 proves |tau_z| within
        :meth:`yaw_torque_n_m` (the controller's fast path; where it fails the controller
        runs the exact check). That bound is k_yaw (T - (|tau_x| + |tau_y|) / arm); with
        m = max(1 / arm, 1 / k_yaw), |tau_z| / k_yaw + (|tau_x| + |tau_y|) / arm <=
        m (|tau_x| + |tau_y| + |tau_z|) <= m sqrt(3 |tau|^2) (Cauchy-Schwarz), so
        |tau|^2 <= T^2 / (3 m^2) keeps |tau_z| within it; ``IDLE_MARGIN`` tighter. -inf
        (never passes) for a mixer without arm or yaw."""
        if not (self.arm_m > 0.0 and self.yaw_per_thrust_m > 0.0):
            return -math.inf
        m = max(1.0 / self.arm_m, 1.0 / self.yaw_per_thrust_m)
        return (1.0 - IDLE_MARGIN) / (3.0 * m * m)

    def heading(self, yaw_rad: float, yaw_d_rad: float) -> float:
        """The yaw that (8) resolves alpha with: psi_d, unless the measured yaw psi is more
        than ``HEADING_BAND_RAD`` away, then the angle that far from psi towards psi_d."""
        error = wrap_angle(yaw_rad - yaw_d_rad)
        if -HEADING_BAND_RAD <= error <= HEADING_BAND_RAD:
            return yaw_d_rad
        return yaw_d_rad + (error - HEADING_BAND_RAD if error > 0.0 else error + HEADING_BAND_RAD)

    def error(self, axis: int, error: float, rate: float, c: float, beta_m: float) -> float:
        """The error e' the loop of ``axis`` is given (``error`` itself when the speed it
        asks for, (rate - lambda_p error) / c, is within the bound)."""
        lam = self.lambda_p
        speed = (rate - lam * error) / c  # beta-space, m/s
        if speed == 0.0:
            return error
        span = self.spans[axis]
        upwards = speed > 0.0
        bound = self.cruise_m_s
        if span is not None:
            lower, upper, _ = span
            room = (upper - beta_m) if upwards else (beta_m - lower)
            brake = (self.brake_upper if upwards else self.brake_lower)[axis]
            wall = math.sqrt(brake * room) if room > 0.0 else 0.0
            if wall < bound:
                bound = wall
        if abs(speed) <= bound:
            return error
        return (rate - (bound if upwards else -bound) * c) / lam

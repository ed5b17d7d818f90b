"""The base class of a law of your own (what a law is: :mod:`corral.law_interface`).

Subclass :class:`Law` and write ``share`` and ``command``; the constructor reads what the
scenario says of the UAV, and the helpers do what every consensus law needs:

- :meth:`Law.beta`: beta = p - Delta and its rate, under the offset in force, and the
  offset's acceleration;
- :meth:`Law.consensus`: the in-neighbours' consensus terms, sum_j a_ij (x_j - x_i) per axis
  of the shared values and of their rates, and the yaw's, after W-MSR's trimming with the
  scenario's ``[resilience] f`` (the framework's: a law that takes its sums here is
  resilient under f as the paper's is); it counts the shares that were missing;
- :meth:`Law.attitude`: an acceleration the UAV should make, as thrust and attitude
  set-points for the vehicle's onboard controller (``[control] mode = "attitude"``), with
  the thrust and the tilt bounded as the paper's law bounds them.

The tutorial (docs/laws.md) writes a consensus law with a PD position loop on these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from corral.agents.msr import resilient_sums
from corral.messages import AttitudeCommand, Share, State
from corral.offsets import SampledOffset
from corral.rotation import thrust_and_tilt
from corral.scenario import Scenario
from corral.vehicle import GRAVITY_M_S2, vehicle_params

Vec3 = tuple[float, float, float]


class Beta(NamedTuple):
    """beta = p - Delta of one state: value (m), rate (m/s), and Delta-ddot (m/s^2), what an
    acceleration of beta adds up to in the world frame (p-ddot = beta-ddot + Delta-ddot)."""

    value: Vec3
    rate: Vec3
    offset_accel: Vec3


class Consensus(NamedTuple):
    """The in-neighbours' consensus terms for one tick (after W-MSR's trimming)."""

    value: Vec3  # sum_j a_ij (x_j - x_i) per axis of the shares' values (``pbar``)
    rate: Vec3  # sum_j a_ij (v_j - v_i) per axis of their rates (``pbar_dot``)
    yaw_rad: float  # sum_j a_ij wrap(psi_j - psi_i)
    yaw_rate_rad_s: float  # sum_j a_ij (psi-dot_j - psi-dot_i)
    weight: Vec3  # sum_j a_ij per axis over the neighbours kept


class Law(SampledOffset):
    """A law of UAV ``scenario.uav[index]``. The framework sets ``neighbours`` and ``offset``
    at every configuration change and reads the counters; ``share`` and ``command`` are
    yours (:class:`corral.law_interface.Law`). ``CONTROL``: what the law needs of
    ``[control]`` (say ``{"mode": "attitude", "tracking": "agent"}``), which ``corral
    compare`` sets on every scenario it flies the law on."""

    CONTROL: dict = {}

    def __init__(self, scenario: Scenario, index: int, *, rigid_body: bool = True) -> None:
        uav = scenario.uav[index]
        self.uav_id = uav.id
        self.scenario = scenario
        self.gains = scenario.gains_of(uav)
        self.control = scenario.control
        self.vehicle = vehicle_params(scenario.vehicle)
        self.control_period_s = scenario.control_period_s
        self.rigid_body = rigid_body
        self.resilience_f = scenario.resilience.f
        self.neighbours: dict[int, float] = {e.from_: e.weight for e in scenario.edge if e.to == uav.id}
        self.offset = uav.offset
        # what the framework reports of the UAV (its status, the summary)
        self.missing_shares = 0  # in-neighbour shares that were not there when needed
        self.trimmed: dict[int, int] = {}  # j -> values of j that W-MSR left out
        self.saturated_ticks = 0  # ticks a bound cut the command (thrust, tilt)
        self.governor_ticks = 0  # a law with a governor counts its ticks here
        self.peak_thrust_n = 0.0

    @property
    def max_thrust_fraction(self) -> float:
        """The largest thrust commanded so far / the motors' total."""
        return self.peak_thrust_n / self.vehicle.max_thrust_n

    # -- helpers ----------------------------------------------------------------------------
    def beta(self, state: State) -> Beta:
        """beta of ``state``: position and velocity less Delta_i and its rate at the state's
        time, with Delta_i's acceleration."""
        delta, rate, accel = self._delta_at(state.t_s)
        p, v = state.pos_world_m, state.vel_world_m_s
        return Beta(
            (p[0] - delta[0], p[1] - delta[1], p[2] - delta[2]), (v[0] - rate[0], v[1] - rate[1], v[2] - rate[2]), accel
        )

    def consensus(self, own: Share, shares: Mapping[int, Share]) -> Consensus:
        """The consensus terms of ``own`` against the in-neighbours' ``shares``, W-MSR's
        trimming applied with ``[resilience] f`` (none at f = 0); missing shares counted."""
        sums, missing, trimmed, weights = resilient_sums(
            self.neighbours, shares, own.pbar, own.pbar_dot, own.yaw_rad, own.yaw_rate_rad_s, self.resilience_f
        )
        self.missing_shares += missing
        for j, n in trimmed.items():
            self.trimmed[j] = self.trimmed.get(j, 0) + n
        return Consensus(sums[0:3], sums[3:6], sums[9], sums[10], weights[0:3])

    def attitude(self, state: State, accel_m_s2: Vec3, yaw_d_rad: float) -> AttitudeCommand:
        """Set-points that make the acceleration ``accel_m_s2`` (world frame, gravity not
        included) with heading ``yaw_d_rad``: thrust along alpha = accel + g e3, alpha_z at
        least ``[control] alpha_z_min_g`` g, tilted at most ``max_tilt_deg``, the thrust at
        most the motors' total (each cut counted in ``saturated_ticks``)."""
        c = self.control
        ax, ay, az = accel_m_s2[0], accel_m_s2[1], accel_m_s2[2] + GRAVITY_M_S2
        cut = False
        if az < c.alpha_z_min_g * GRAVITY_M_S2:
            az, cut = c.alpha_z_min_g * GRAVITY_M_S2, True
        horizontal = math.hypot(ax, ay)
        most = az * math.tan(math.radians(c.max_tilt_deg))
        if horizontal > most:
            ax, ay, cut = ax * most / horizontal, ay * most / horizontal, True
        thrust, roll, pitch = thrust_and_tilt((ax, ay, az), yaw_d_rad, self.vehicle.mass_kg, self.vehicle.max_thrust_n)
        cut = cut or thrust >= self.vehicle.max_thrust_n
        self.saturated_ticks += cut
        self.peak_thrust_n = max(self.peak_thrust_n, thrust)
        return AttitudeCommand(state.tick, thrust, roll, pitch, yaw_d_rad)

"""One UAV's controller: its reference state (3) and the loops (6)-(10), tick by tick.

Shared by the in-process runner and the agent process, so both compute the same floats.
Per tick k the caller does, in this order (the lockstep rule, docs/design.md#the-lockstep-rule):

    share_k = controller.share(state_k)               # depends on the own state only
    command_k = controller.command(state_k, shares)   # shares: in-neighbours' shares

The reference p-bar_d is integrated with explicit Euler on the plant's time stamps: at the
command of tick k it first advances by (t_k - t_{k-1}) at the rates computed at tick k-1.
With every agent using the same tick's shares, omega^T p-bar_d is conserved exactly.

This is the hot path of every run (bench/law_speed.py measures it), so it is written
for CPython: per-axis code unrolled, constants prepared at construction, the offset
prepared when it is set (corral.offsets.sampler). agents.law and axis_kinematics stay
the readable spec; :meth:`Controller.command` and :func:`corral.transform.kinematics_xyz`
say where their arithmetic differs from it (by rounding only).

Pure: no I/O, no clocks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Optional

from corral.agents import law
from corral.agents.governor import HEADING_BAND_RAD, IDLE_MARGIN, Governor
from corral.agents.msr import resilient_sums, slew_limited
from corral.messages import AttitudeCommand, Command, ReferenceCommand, Share, State, TorqueCommand
from corral.offsets import AnyOffset, Parts, SampledOffset
from corral.rotation import euler_rates_trig, wrap_angle
from corral.scenario import Control, Gains, Scenario
from corral.theory.envelope import envelope
from corral.theory.prediction import initial_reference
from corral.transform import CLAMP_FRACTION, Bounds, Span, kinematics_xyz, span_of
from corral.vehicle import GRAVITY_M_S2, VehicleParams, vehicle_params

Vec3 = tuple[float, float, float]
PI, NEG_PI = math.pi, -math.pi
PI2 = PI * PI
PBAR_EDGE = math.log((1.0 - CLAMP_FRACTION) / CLAMP_FRACTION)  # p-bar at the kinematics' clamp by a wall


class Observation:
    """What one state means in the law's coordinates (cached between share and command):
    per axis beta (m), p-bar, p-bar-dot, c and eta of (2), (4); Euler angles (rad) and
    their rates (rad/s)."""

    __slots__ = ("tick", "t_s", "beta", "pbar", "pbar_dot", "c", "eta", "euler", "euler_rate", "trig")

    def __init__(self, state: State, delta: Parts, spans: tuple[Span, Span, Span]) -> None:
        """``delta``: (Delta, Delta-dot, Delta-ddot) at the state's time; ``spans``: the
        bounds of each axis as :func:`corral.transform.span_of` gives them."""
        self.tick, self.t_s = state.tick, state.t_s
        # (2), (4) for x, y, z: axis_kinematics, unrolled
        self.beta, self.pbar, self.pbar_dot, self.c, self.eta = kinematics_xyz(
            state.pos_world_m, state.vel_world_m_s, delta, spans
        )
        # euler_from_quat, euler_rates_from_body (and sin, cos of roll and pitch)
        self.euler, self.euler_rate, self.trig = euler_rates_trig(state.quat_wxyz, state.rate_body_rad_s)


class Controller(SampledOffset):
    """UAV ``uav_id``'s law. Configuration (neighbours, offset) may be replaced between ticks;
    gains, control, vehicle and bounds are read once, at construction."""

    def __init__(
        self,
        uav_id: int,
        *,
        gains: Gains,
        control: Control,
        vehicle: VehicleParams,
        bounds: tuple[Bounds, Bounds, Bounds],
        control_period_s: float,
        pbar_d0: Vec3,
        yaw_d0_rad: float,
        offset: AnyOffset = None,
        neighbours: Optional[Mapping[int, float]] = None,
        rigid_body: bool = True,
        resilience_f: int = 0,
    ) -> None:
        self.uav_id = uav_id
        # W-MSR's F (agents.msr): per axis, up to F larger and F smaller neighbour values left
        # out of (3); 0 is the paper's law, flown by the inlined loop of command() unchanged
        self.resilience_f = resilience_f
        self.trimmed: dict[int, int] = {}  # j -> values of j that W-MSR left out (per axis and tick)
        self.gains, self.control, self.vehicle, self.bounds = gains, control, vehicle, bounds
        self.offset = offset
        self.neighbours: dict[int, float] = dict(neighbours or {})  # j -> a_ij
        self.control_period_s = control_period_s
        fixed = control.fixed_reference
        self.fixed: tuple[Optional[float], ...] = tuple(fixed.axis(k) for k in range(3))
        self.pbar_d = [f if f is not None else p for f, p in zip(self.fixed, pbar_d0)]
        self.pbar_d_rate = [0.0, 0.0, 0.0]
        self.yaw_d, self.yaw_d_rate = yaw_d0_rad, 0.0
        self.t_last_s: Optional[float] = None
        omega = 2.0 * math.pi * control.command_filter_hz
        self.filters = (law.CommandFilter(omega), law.CommandFilter(omega))
        self.tan_max_tilt = math.tan(math.radians(control.max_tilt_deg))
        self.gain_max = control.attitude_gain_period_max / control_period_s - gains.lambda_gamma
        self._obs: Optional[Observation] = None
        self.missing_shares = 0  # neighbour shares that were not there when needed
        # what the summary reports of this UAV: ticks the governor shaped, ticks a bound cut
        # the command (alpha_z, tilt, thrust), the largest thrust commanded (N)
        self.governor_ticks = 0
        self.reference_shaped_ticks = 0  # of those, ticks it scaled the reference's rates (moves omega^T p-bar_d)
        self.saturated_ticks = 0
        self.peak_thrust_n = 0.0
        # Constants of the hot path, as plain floats and flags (same values as the spec's).
        self._spans = tuple(span_of(b) for b in bounds)
        self.governor = (
            Governor(
                envelope(vehicle, control),
                self._spans,
                gains.lambda_p,
                arm_m=vehicle.arm_m,
                yaw_per_thrust_m=vehicle.yaw_torque_per_thrust_m,
            )
            if control.governor == "on"
            else None
        )
        if self.governor is not None:  # its bounds as plain floats in two tuples
            gov, inf = self.governor, math.inf
            walls = tuple(  # per axis L, U, 2 a_b towards U, 2 a_b towards L (an unbounded axis: -inf, inf)
                x
                for k, span in enumerate(self._spans)
                for x in ((-inf, inf) if span is None else span[:2]) + (gov.brake_upper[k], gov.brake_lower[k])
            )
            self._gov = (gov.cruise2, gov.accel2, *walls)  # (1.), (2.) exactly: loaded when the idle test fails
            a_h = gov.horizontal_m_s2
            self._idle = (  # loaded once a tick
                *gov.idle_bounds(),  # (1.), (2.): the idle test's r2_max, a2_max, k_x, k_y, k_z, c_sum_max
                gains.lambda_p,
                -HEADING_BAND_RAD,  # (4.)
                HEADING_BAND_RAD,
                *gov.alpha_z_m_s2,  # (3.)
                # (3.)'s idle test: alpha_x^2 + alpha_y^2 <= this (< a_h^2) proves |alpha_x|, |alpha_y| <= a_h
                a_h * a_h * (1.0 - IDLE_MARGIN) if a_h > 1e-100 else -1.0,  # (-1: never, a_h^2 not normal)
                gov.yaw_torque_idle(),  # (5.)'s idle test
            )
            self._gov_horizontal = (-a_h, a_h)  # (3.) exactly
            self._gov_yaw = (1.0 / vehicle.arm_m, vehicle.yaw_torque_per_thrust_m)  # (5.) exactly
        self._frozen = tuple(f is not None for f in self.fixed)  # axes with a fixed reference
        # (3a) freezes an axis while sum_j a_ij |..| <= dead band; -inf: never
        self._dead_band_m = control.dead_band_m if control.dead_band_m > 0.0 else -math.inf
        self._freezing = any(self._frozen) or self._dead_band_m > 0.0  # else (3a) never freezes an axis
        self._attitude_mode = control.mode == "attitude"
        # "auto": the rigid body unless the caller says it flies the paper's model (1)
        self._rigid = control.torque_map == "rigid" or (control.torque_map == "auto" and rigid_body)
        self._yaw_consensus = control.yaw_consensus
        self._max_thrust_n = vehicle.max_thrust_n
        self._filter_steps: dict[float, tuple[float, float, float, float]] = {}  # dt -> law.filter_step
        ix, iy, iz = vehicle.inertia_kg_m2
        self._inertia = (ix, iy, iz, iy - iz, iz - ix, ix - iy)  # J and the differences in f of (1)
        self._alpha_z_min_m_s2 = control.alpha_z_min_g * GRAVITY_M_S2
        self._lpq, self._lq = gains.lambda_p * gains.q_p, gains.lambda_p + gains.q_p  # (6)
        self._lam_m = gains.lambda_gamma * vehicle.mass_kg  # (10): K
        self._yaw_trig = (math.nan, 0.0, 0.0)  # (psi_d, sin psi_d, cos psi_d) last used in (8)
        self._t_track_s: Optional[float] = None  # the state time of the last track (the command filters' step)
        # |p-bar_d| per axis that track() keeps a reference within (None: any): a vehicle tracking
        # onboard (runner.trackers_of) sets it to REFERENCE_WALL_FRACTION of the width off each wall
        self.reference_bound: Optional[tuple[float, float, float]] = None

    @property
    def max_thrust_fraction(self) -> float:
        """The largest thrust commanded so far / the motors' total."""
        return self.peak_thrust_n / self._max_thrust_n

    def _filter_step(self, dt_s: float) -> tuple[float, float, float, float]:
        """law.filter_step of the command filters for ``dt_s``, remembered (a few distinct dt)."""
        if len(self._filter_steps) >= 64:  # dt from a wall clock: do not grow without bound
            self._filter_steps.clear()
        step = self._filter_steps[dt_s] = law.filter_step(self.filters[0].omega, dt_s)
        return step

    def observe(self, state: State) -> Observation:
        obs = self._obs
        if obs is None or obs.tick != state.tick or obs.t_s != state.t_s:
            obs = self._obs = Observation(state, self._delta_at(state.t_s), self._spans)
        return obs

    def share(self, state: State) -> Share:
        """This UAV's share for the state's tick: p-bar, p-bar-dot, psi, psi-dot."""
        obs = self._obs
        if obs is None or obs.tick != state.tick or obs.t_s != state.t_s:  # self.observe, inlined
            obs = self._obs = Observation(state, self._delta_at(state.t_s), self._spans)
        return Share(obs.tick, obs.t_s, obs.pbar, obs.pbar_dot, obs.euler[2], obs.euler_rate[2])

    def command(self, state: State, shares: Mapping[int, Share]) -> Command:
        """The command answering ``state``, from the in-neighbours' ``shares`` (by id): the
        sums of (3) (:meth:`_sums`), the reference of the tick (:meth:`_shape`), tracked at
        once (:meth:`_track`). A vehicle that tracks onboard (``[control] tracking =
        "onboard"``: :meth:`reference` on the agent, :meth:`track` on the vehicle) computes
        the same floats from the same state (lockstep).

        This is the composition of agents.law's functions (the readable spec, which the tests
        check against the paper), inlined per axis without their calls, loops and tuples,
        with the same arithmetic except in two places where the result can only differ by
        rounding: angle differences already in [-pi, pi) skip wrap_angle (which would move
        them by up to an ulp of pi), and the tilt bound compares squares.

        The governor's checks (agents.governor (1.)-(5.)) first go through idle tests: cheap
        sufficient conditions, with the proofs in :meth:`Governor.idle_bounds` and
        :meth:`Governor.yaw_torque_idle`, that the exact check would leave the tick alone.
        Where one holds its exact check is skipped; where it fails the exact check runs, as it
        would without the test. They decide nothing, so they change no float.

        With ``resilience_f`` >= 1 the sums of (3a), (3b) come from
        :func:`corral.agents.msr.resilient_sums` (W-MSR's trimming, in the same arithmetic)
        instead of the inlined loop, which F = 0 keeps; everything after the sums is shared.
        """
        obs = self._obs
        if obs is None or obs.tick != state.tick or obs.t_s != state.t_s:  # self.observe, inlined
            obs = self._obs = Observation(state, self._delta_at(state.t_s), self._spans)
        return self._track(state, *self._shape(obs, *self._sums(obs, shares)))  # (plain floats between: no Struct)

    def reference(self, state: State, shares: Mapping[int, Share]) -> ReferenceCommand:
        """What a vehicle that tracks onboard needs of the consensus (3) for ``state``: the
        in-neighbours' terms of (3a), (3b) from their ``shares`` (W-MSR's trimming with
        ``resilience_f``), with the own values they were taken against and their weights,
        stamped with the state's tick and time (:class:`corral.messages.ReferenceCommand`).
        The vehicle's own controller integrates and tracks it (:meth:`track`)."""
        obs = self.observe(state)
        rx, ry, rz, ax, ay, az, sx, sy, sz, yr, ya, wx, wy, wz, wyaw = self._sums(obs, shares)
        return ReferenceCommand(
            obs.tick, obs.t_s, obs.pbar, obs.pbar_dot, obs.euler[2], obs.euler_rate[2], (wx, wy, wz), wyaw,
            (rx, ry, rz), (ax, ay, az), (sx, sy, sz), yr, ya,
        )  # fmt: skip

    def _sums(self, obs: Observation, shares: Mapping[int, Share]) -> tuple:
        """The sums of (3a), (3b) over the in-neighbours' ``shares`` before k1 and k2, flat:
        sum a (p-bar_j - p-bar_i) (3), sum a (p-bar-dot_j - p-bar-dot_i) (3), sum |a (p-bar_j
        - p-bar_i)| (3), sum a wrap(psi_j - psi_i), sum a (psi-dot_j - psi-dot_i), and the
        weights summed per axis (3) and for the yaw; counts the missing shares (and W-MSR's
        trims)."""
        px, py, pz = obs.pbar
        vx, vy, vz = obs.pbar_dot
        yaw = obs.euler[2]
        dyaw = obs.euler_rate[2]
        band = self._dead_band_m
        if self.resilience_f:  # W-MSR (agents.msr): the same sums over the neighbours it keeps
            sums, missing, trimmed, weights = resilient_sums(
                self.neighbours, shares, obs.pbar, obs.pbar_dot, yaw, dyaw, self.resilience_f
            )
            self.missing_shares += missing
            counts = self.trimmed
            for j, n in trimmed.items():
                counts[j] = counts.get(j, 0) + n
            return (*sums, *weights)
        # the paper's law
        rx = ry = rz = ax = ay = az = sx = sy = sz = yr = ya = w = 0.0
        band_on = band > 0.0
        for j, a in self.neighbours.items():
            n = shares.get(j)
            if n is None:
                self.missing_shares += 1
                continue
            w += a
            jx, jy, jz = n.pbar
            dx, dy, dz = a * (jx - px), a * (jy - py), a * (jz - pz)
            rx += dx
            ry += dy
            rz += dz
            if band_on:  # the spread is only needed for the dead band
                sx += abs(dx)
                sy += abs(dy)
                sz += abs(dz)
            jx, jy, jz = n.pbar_dot
            ax += a * (jx - vx)
            ay += a * (jy - vy)
            az += a * (jz - vz)
            dyaw_j = n.yaw_rad - yaw  # wrap_angle, skipped when already in [-pi, pi)
            yr += a * (dyaw_j if NEG_PI <= dyaw_j < PI else wrap_angle(dyaw_j))
            ya += a * (n.yaw_rate_rad_s - dyaw)
        return rx, ry, rz, ax, ay, az, sx, sy, sz, yr, ya, w, w, w, w

    def _shape(
        self,
        obs: Observation,
        rx: float,
        ry: float,
        rz: float,
        ax: float,
        ay: float,
        az: float,
        sx: float,
        sy: float,
        sz: float,
        yr: float,
        ya: float,
        *_weights: float,
    ) -> tuple:
        """The reference of the tick from :meth:`_sums`' values (its weights ignored): p-bar_d
        advanced to the state's time (explicit Euler), its rates (3a), (3b) (W-MSR's slew
        limit with ``resilience_f``, the dead band), shaped by the governor's (1.); flat:
        t_s, p-bar_d (3), rate (3), accel (3), psi_d, its rate and acceleration, shaped."""
        t_s = obs.t_s
        dt = 0.0 if self.t_last_s is None else t_s - self.t_last_s
        self.t_last_s = t_s
        pdx, pdy, pdz = self.pbar_d
        if dt > 0.0:  # explicit Euler on (3) over the last step
            qx, qy, qz = self.pbar_d_rate
            pdx, pdy, pdz = pdx + dt * qx, pdy + dt * qy, pdz + dt * qz
            self.pbar_d = [pdx, pdy, pdz]
            self.yaw_d += dt * self.yaw_d_rate
        yaw_d = self.yaw_d
        g = self.gains
        frozen, band = self._frozen, self._dead_band_m
        k1 = g.k1
        rx, ry, rz = k1 * rx, k1 * ry, k1 * rz  # (two triples: CPython builds no tuple for these)
        ax, ay, az = k1 * ax, k1 * ay, k1 * az
        if self.resilience_f and dt > 0.0 and self.governor is not None:  # (before the dead band: it still stops)
            rx, ry, rz = slew_limited((rx, ry, rz), self.pbar_d_rate, obs.c, self.governor.accel_m_s2 * dt)
        if self._freezing:  # (no fixed axis and no dead band: sx <= -inf is never true)
            if frozen[0] or sx <= band:
                rx = ax = 0.0
            if frozen[1] or sy <= band:
                ry = ay = 0.0
            if frozen[2] or sz <= band:
                rz = az = 0.0
        governor = self.governor
        shaped = False
        if governor is not None:  # agents.governor (1.)
            # The idle test (Governor.idle_bounds): true proves that (1.) would scale by 1;
            # false says nothing, the exact check decides.
            idle = self._idle
            if not (rx * rx + ry * ry + rz * rz <= idle[0] and ax * ax + ay * ay + az * az <= idle[1]):
                cruise2, accel2 = self._gov[0], self._gov[1]
                cx, cy, cz = obs.c
                icx, icy, icz = 1.0 / cx, 1.0 / cy, 1.0 / cz  # (for the bounds' checks only)
                qx, qy, qz, bx, by, bz = rx * icx, ry * icy, rz * icz, ax * icx, ay * icy, az * icz
                if qx * qx + qy * qy + qz * qz > cruise2 or bx * bx + by * by + bz * bz > accel2:
                    speed, accel = governor.reference((rx, ry, rz), (ax, ay, az), obs.c)
                    shaped = True
                    self.reference_shaped_ticks += 1
                    rx, ry, rz = speed * rx, speed * ry, speed * rz
                    ax, ay, az = accel * ax, accel * ay, accel * az
        self.pbar_d_rate = [rx, ry, rz]
        if self._yaw_consensus:
            yaw_rate, yaw_accel = g.k2 * yr, g.k2 * ya
        else:
            yaw_rate = yaw_accel = 0.0
        self.yaw_d_rate = yaw_rate
        return t_s, pdx, pdy, pdz, rx, ry, rz, ax, ay, az, yaw_d, yaw_rate, yaw_accel, shaped

    def track(self, state: State, ref: ReferenceCommand) -> Command:
        """The vehicle's part of the law for ``state``, tracking onboard: the agent's sums
        ``ref`` (the newest it has, of this tick or older), their own terms exchanged for this
        state's (each sum a_ij (x_j - x_i) gains the axis's weight times (x_i then - x_i now));
        the reference advanced and shaped as on the agent (:meth:`_shape`), then the loops
        (6)-(10) shaped by the governor's (2.)-(5.): the thrust and torque (or attitude
        set-point) to fly now. Of the same state the exchange is exactly nothing, so
        lockstep flies the floats of tracking on the agent."""
        obs = self._obs
        if obs is None or obs.tick != state.tick or obs.t_s != state.t_s:  # self.observe, inlined
            obs = self._obs = Observation(state, self._delta_at(state.t_s), self._spans)
        (rx, ry, rz), (ax, ay, az), (sx, sy, sz) = ref.diff, ref.diff_rate, ref.spread
        yr, ya = ref.yaw_diff_rad, ref.yaw_diff_rate_rad_s
        if ref.tick != obs.tick or ref.t_s != obs.t_s:  # (the same state: nothing to exchange)
            (wx, wy, wz), (ox, oy, oz), (ux, uy, uz) = ref.weight, ref.pbar, ref.pbar_dot
            px, py, pz = obs.pbar
            vx, vy, vz = obs.pbar_dot
            rx, ry, rz = rx + wx * (ox - px), ry + wy * (oy - py), rz + wz * (oz - pz)
            ax, ay, az = ax + wx * (ux - vx), ay + wy * (uy - vy), az + wz * (uz - vz)
            wyaw = ref.yaw_weight
            yr += wyaw * wrap_angle(ref.yaw_rad - obs.euler[2])
            ya += wyaw * (ref.yaw_rate_rad_s - obs.euler_rate[2])
        return self._track(state, *self._shape(obs, rx, ry, rz, ax, ay, az, sx, sy, sz, yr, ya))

    def hold(self) -> None:
        """The vehicle's failsafe holds it (tracking onboard: its sums stopped coming, or the
        first have not come): its reference stands still until it flies again, so the first
        :meth:`track` after the hold takes no Euler step across it (one step at the last rate
        over the whole hold would move p-bar_d by the hold's length times that rate)."""
        self.t_last_s = None

    def _track(
        self,
        state: State,
        ref_t_s: float,
        pdx: float,
        pdy: float,
        pdz: float,
        rx: float,
        ry: float,
        rz: float,
        ax: float,
        ay: float,
        az: float,
        yaw_d: float,
        yaw_rate: float,
        yaw_accel: float,
        shaped: bool,
    ) -> Command:
        """The loops (6)-(10) on the reference's values, flat (as :meth:`_shape` gives them)."""
        obs = self._obs
        if obs is None or obs.tick != state.tick or obs.t_s != state.t_s:  # self.observe, inlined
            obs = self._obs = Observation(state, self._delta_at(state.t_s), self._spans)
        g, veh = self.gains, self.vehicle
        t_s = obs.t_s
        dt = 0.0 if self._t_track_s is None else t_s - self._t_track_s
        self._t_track_s = t_s
        ahead = t_s - ref_t_s
        if ahead != 0.0:  # a reference from an older state: where it is by now (explicit Euler, as (3))
            pdx, pdy, pdz = pdx + ahead * rx, pdy + ahead * ry, pdz + ahead * rz
            yaw_d += ahead * yaw_rate
        keep = self.reference_bound
        if keep is not None:  # onboard: no reference closer to a wall than its margin, nor moving on towards it
            kx, ky, kz = keep
            if not -kx <= pdx <= kx:
                pdx, rx, ax = (kx if pdx > 0.0 else -kx), (0.0 if rx * pdx > 0.0 else rx), 0.0
            if not -ky <= pdy <= ky:
                pdy, ry, ay = (ky if pdy > 0.0 else -ky), (0.0 if ry * pdy > 0.0 else ry), 0.0
            if not -kz <= pdz <= kz:
                pdz, rz, az = (kz if pdz > 0.0 else -kz), (0.0 if rz * pdz > 0.0 else rz), 0.0
        px, py, pz = obs.pbar
        vx, vy, vz = obs.pbar_dot
        roll, pitch, yaw = obs.euler
        droll, dpitch, dyaw = obs.euler_rate
        cx, cy, cz = obs.c
        erx, ery, erz = px - pdx, py - pdy, pz - pdz  # e of (6), per axis
        governor = self.governor
        heading = yaw_d  # the yaw (8) resolves alpha with
        if governor is not None:  # agents.governor (2.), (4.)
            (
                _r2_max,
                _a2_max,
                kx,
                ky,
                kz,
                c_sum_max,
                lam,
                neg_heading_band,
                heading_band,
                z_low,
                z_high,
                h2_idle,
                tau2_idle,
            ) = self._idle
            # The idle test (Governor.idle_bounds): true proves that every axis of (2.) is
            # within its bound (so the exact checks below would find nothing to do); false
            # says nothing, the exact checks decide.
            nx, ny, nz = rx - lam * erx, ry - lam * ery, rz - lam * erz  # v = n / c of (2.)
            if not (nx * nx * kx + ny * ny * ky + nz * nz * kz <= 1.0 and cx + cy + cz < c_sum_max):
                cruise2, _accel2, lx, ux, upx, dnx, ly, uy, upy, dny, lz, uz, upz, dnz = self._gov
                icx, icy, icz = 1.0 / cx, 1.0 / cy, 1.0 / cz  # (for the bounds' checks only)
                # (2.): the speed the loop asks for, per axis
                bx, by, bz = obs.beta
                v = (rx - lam * erx) * icx  # x: within the bound, governor.error would give e itself
                v2 = v * v
                if v2 > cruise2 or v2 > (dnx * (bx - lx) if v < 0.0 else upx * (ux - bx)):
                    e = governor.error(0, erx, rx, cx, bx)
                    shaped, erx = shaped or e != erx, e
                v = (ry - lam * ery) * icy  # y
                v2 = v * v
                if v2 > cruise2 or v2 > (dny * (by - ly) if v < 0.0 else upy * (uy - by)):
                    e = governor.error(1, ery, ry, cy, by)
                    shaped, ery = shaped or e != ery, e
                v = (rz - lam * erz) * icz  # z
                v2 = v * v
                if v2 > cruise2 or v2 > (dnz * (bz - lz) if v < 0.0 else upz * (uz - bz)):
                    e = governor.error(2, erz, rz, cz, bz)
                    shaped, erz = shaped or e != erz, e
            if not neg_heading_band <= yaw - yaw_d <= heading_band:  # (4.): governor.heading, inlined within the band
                turned = governor.heading(yaw, yaw_d)  # (wraps the difference; psi_d if within the band)
                if turned != yaw_d:
                    heading, shaped = turned, True

        # (6): law.virtual_control
        lpq, lq = self._lpq, self._lq
        ex, ey, ez = obs.eta
        alx = (ax - ex - lpq * erx - lq * (vx - rx)) / cx
        aly = (ay - ey - lpq * ery - lq * (vy - ry)) / cy
        alz = GRAVITY_M_S2 + (az - ez - lpq * erz - lq * (vz - rz)) / cz
        saturated = False
        h2 = alx * alx + aly * aly
        # agents.governor (3.): alpha within the planned accelerations. The idle test: alpha_z within
        # the range and alpha_x^2 + alpha_y^2 <= h2_idle < a_h^2 (so |alpha_x|, |alpha_y| <= a_h)
        if governor is not None and not (z_low <= alz <= z_high and h2 <= h2_idle):
            neg_a_h, a_h = self._gov_horizontal
            if alz < z_low:
                alz, shaped = z_low, True
            elif alz > z_high:
                alz, shaped = z_high, True
            if not neg_a_h <= alx <= a_h:
                alx, shaped = (a_h if alx > 0.0 else neg_a_h), True
            if not neg_a_h <= aly <= a_h:
                aly, shaped = (a_h if aly > 0.0 else neg_a_h), True
            h2 = alx * alx + aly * aly
        if alz < self._alpha_z_min_m_s2:
            alz = self._alpha_z_min_m_s2
            saturated = True
        limit = alz * self.tan_max_tilt
        if h2 > limit * limit:  # |horizontal| > limit, without a square root when not
            horizontal = math.sqrt(h2)
            alx *= limit / horizontal
            aly *= limit / horizontal
            h2 = alx * alx + aly * aly
            saturated = True

        # (7), (8): law.thrust_and_tilt
        norm = math.sqrt(h2 + alz * alz)
        if shaped:
            self.governor_ticks += 1
        trig = self._yaw_trig
        if trig[0] != heading:
            trig = self._yaw_trig = (heading, math.sin(heading), math.cos(heading))
        _, syd, cyd = trig
        sin_roll = (alx * syd - aly * cyd) / norm
        roll_d = math.asin(1.0 if sin_roll > 1.0 else -1.0 if sin_roll < -1.0 else sin_roll)
        pitch_d = math.atan((alx * cyd + aly * syd) / alz)
        thrust = veh.mass_kg * norm
        if not thrust < self._max_thrust_n:
            thrust = self._max_thrust_n
            saturated = True
        if saturated:
            self.saturated_ticks += 1
        if thrust > self.peak_thrust_n:
            self.peak_thrust_n = thrust
        if self._attitude_mode:
            # the yaw (8) used: the set-point tilts the thrust along alpha (heading is psi_d unless
            # the governor turned it), and the yaw still goes to psi_d through the band
            return AttitudeCommand(obs.tick, thrust, roll_d, pitch_d, heading)

        # gamma-dot_d, gamma-ddot_d of phi_d, theta_d: law.CommandFilter.update of both filters,
        # inlined for the usual step (both running, dt > 0); the rest goes through update().
        f_roll, f_pitch = self.filters
        if dt > 0.0 and f_roll.x is not None and f_pitch.x is not None:
            step = self._filter_steps.get(dt)
            if step is None:
                step = self._filter_step(dt)
            exp_wdt, grow, decay, w2dt = step
            d, v_old = f_roll.x - roll_d, f_roll.v
            f_roll.x = roll_d + exp_wdt * (d * grow + v_old * dt)
            f_roll.v = droll_d = exp_wdt * (v_old * decay - w2dt * d)  # rad/s
            f_roll.a = ddroll_d = (droll_d - v_old) / dt  # rad/s^2
            d, v_old = f_pitch.x - pitch_d, f_pitch.v
            f_pitch.x = pitch_d + exp_wdt * (d * grow + v_old * dt)
            f_pitch.v = dpitch_d = exp_wdt * (v_old * decay - w2dt * d)
            f_pitch.a = ddpitch_d = (dpitch_d - v_old) / dt
        else:
            droll_d, ddroll_d = f_roll.update(roll_d, dt)
            dpitch_d, ddpitch_d = f_pitch.update(pitch_d, dt)

        # K of (10): law.attitude_gain, bounded
        c_bar = cx  # max(obs.c)
        if cy > c_bar:
            c_bar = cy
        if cz > c_bar:
            c_bar = cz
        r = thrust * c_bar / self._lam_m
        q_gamma, gain_max = g.q_gamma, self.gain_max
        gain = 4.5 * r * r / g.q_p + q_gamma  # 1/s
        if not gain_max > q_gamma:
            gain = q_gamma
        elif gain_max < gain:
            gain = gain_max

        # (10): law.torque (angle errors wrapped only when outside [-pi, pi), see above)
        ix, iy, iz, iyz, izx, ixy = self._inertia  # kg m^2
        lam = g.lambda_gamma
        kl, kla = gain + lam, gain * lam
        e_roll, e_pitch, e_yaw = roll - roll_d, pitch - pitch_d, yaw - yaw_d
        # (the sum of squares below PI^2 proves all three in [-pi, pi): an angle outside has a
        # square >= PI^2, and rounding keeps that order; else the exact test decides)
        if not e_roll * e_roll + e_pitch * e_pitch + e_yaw * e_yaw < PI2 and not (
            NEG_PI <= e_roll < PI and NEG_PI <= e_pitch < PI and NEG_PI <= e_yaw < PI
        ):
            e_roll, e_pitch, e_yaw = wrap_angle(e_roll), wrap_angle(e_pitch), wrap_angle(e_yaw)
        if self._rigid:  # law.rigid_body_torque: (10)'s Euler accelerations on a rigid body
            a1 = ddroll_d - kla * e_roll - kl * (droll - droll_d)
            a2 = ddpitch_d - kla * e_pitch - kl * (dpitch - dpitch_d)
            a3 = yaw_accel - kla * e_yaw - kl * (dyaw - yaw_rate)
            sr, cr, sp, cp = obs.trig
            ycp = dyaw * cp
            m = a2 + ycp * droll
            n = a3 * cp - dyaw * dpitch * sp - dpitch * droll  # d/dt (yaw-dot cos pitch) - pitch-dot roll-dot
            p, q, r = state.rate_body_rad_s
            tx = ix * (a1 - a3 * sp - ycp * dpitch) - iyz * q * r
            ty = iy * (cr * m + sr * n) - izx * r * p
            tz = iz * (cr * n - sr * m) - ixy * p * q
        else:
            tx = ix * (ddroll_d - kla * e_roll - kl * (droll - droll_d)) - iyz * dpitch * dyaw
            ty = iy * (ddpitch_d - kla * e_pitch - kl * (dpitch - dpitch_d)) - izx * droll * dyaw
            tz = iz * (yaw_accel - kla * e_yaw - kl * (dyaw - yaw_rate)) - ixy * dpitch * droll
        # agents.governor (5.), governor.yaw_torque_n_m: yaw gives way. The idle test
        # (Governor.yaw_torque_idle): |tau|^2 <= tau2_idle T^2 proves |tau_z| within the bound.
        if governor is not None and not tx * tx + ty * ty + tz * tz <= tau2_idle * thrust * thrust:
            inv_arm, yaw_k = self._gov_yaw
            room = thrust - ((tx if tx > 0.0 else -tx) + (ty if ty > 0.0 else -ty)) * inv_arm
            bound = yaw_k * room if room > 0.0 else 0.0
            if tz > bound or tz < -bound:
                tz = bound if tz > 0.0 else -bound
                if not shaped:
                    self.governor_ticks += 1
        return TorqueCommand(obs.tick, thrust, (tx, ty, tz), roll_d, pitch_d, heading)  # (and its set-point (8))


def from_scenario(
    scenario: Scenario, index: int, *, rigid_body: bool = True, pbar_d0: Optional[Vec3] = None
) -> Controller:
    """The controller of ``scenario.uav[index]`` as the scenario file sets it up
    (configuration version 0: the file's in-neighbours and offset). ``rigid_body``: the
    plant is a rigid body (MuJoCo, a real vehicle), not the paper's model (1) (the ideal
    plant); it picks the torque map where the scenario says "auto". ``pbar_d0``: the reference to
    start from (default: the scenario's, :func:`corral.theory.prediction.initial_reference`)."""
    uav = scenario.uav[index]
    return Controller(
        uav.id,
        gains=scenario.gains_of(uav),
        control=scenario.control,
        vehicle=vehicle_params(scenario.vehicle),
        bounds=scenario.box.bounds,
        control_period_s=scenario.control_period_s,
        pbar_d0=initial_reference(scenario, uav) if pbar_d0 is None else pbar_d0,
        yaw_d0_rad=uav.yaw_reference,
        offset=uav.offset,
        neighbours={e.from_: e.weight for e in scenario.edge if e.to == uav.id},
        rigid_body=rigid_body,
        resilience_f=scenario.resilience.f,
    )

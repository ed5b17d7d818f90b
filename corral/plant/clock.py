"""The plant's side of the per-tick protocol, as a state machine without I/O.

The plant is the clock. Per tick k it adopts the newest configuration version
(:meth:`PlantClock.adopt_newest`; every state of the tick carries it), publishes every
UAV's state of tick k, collects the commands (:meth:`PlantClock.on_command`), and then
holds one command per UAV over the control period:

- lockstep: the commands answering tick k exactly (:meth:`PlantClock.take`); the caller
  waits until :meth:`PlantClock.complete` (re-sending the states while some are missing)
  and, after giving up, flies a UAV without one on :func:`failsafe` (:meth:`PlantClock.fly`:
  it holds the point where the UAV's commands stopped);
- realtime: each UAV's newest command (zero-order hold), as the vehicle's watchdog allows
  (:meth:`PlantClock.held`, the ladder of :mod:`corral.watchdog`): fresh, it flies (a torque
  answering a state older than ``torque_age_s`` is flown as the attitude set-point it carries,
  by the onboard attitude controller); silent, the newest set-point is held, then the
  position (:func:`failsafe`), then, if the scenario asks, the UAV lands. Each UAV's ticks
  per step are counted (``step_ticks``), and the median age of the state its last commands
  answer when first flown is stamped on its states (``delay_s``): the agent predicts over it.

It also measures the control latency: from publishing a tick's states to the first
command answering that tick, on the caller's clock (nanoseconds passed in). The same
object runs inside ``corral sim`` (:mod:`corral.sim.runner`) and inside the plant process
(:mod:`corral.plant.process`, which only wires Zenoh to it). Nothing here locks: the caller
serialises the calls.

Validation (:mod:`corral.validate`): a command is taken only if its values are valid and
plausible (:func:`corral.validate.check_command`), it answers a tick the plant has
published and not older than the hold window (``stale_ticks``), its UAV's ticks never go
back, and a second command for the same tick equals the first; anything else is counted
in ``rejected`` (key -> reason -> count) and changes nothing. Configurations: newer
versions only, well formed.
"""

from __future__ import annotations

import math
import statistics
from array import array
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Optional, Protocol

import msgspec

from corral import keys
from corral.messages import AttitudeCommand, Command, Config, LawFault, ReferenceCommand, State, TorqueCommand
from corral.offsets import AnyOffset
from corral.rotation import euler_from_quat, thrust_and_tilt
from corral.scenario import Failsafe
from corral.swarm import SwarmView
from corral.transform import Bounds
from corral.validate import CONFLICT, Limits, Rejections, TickGate, check_command, check_config
from corral.vehicle import GRAVITY_M_S2
from corral.watchdog import FLOWN, HOLD_SETPOINT, LAND, ONBOARD, STEPS, WAITING, step_of

TRACKED = (TorqueCommand, AttitudeCommand)  # what a vehicle's own loops may make of a reference


def _finite(command: Command) -> bool:
    """Every number of ``command`` is finite (an absent set-point is None)."""
    for value in msgspec.structs.astuple(command):
        for x in value if isinstance(value, tuple) else (value,):
            if x is not None and not math.isfinite(x):
                return False
    return True


Vec3 = tuple[float, float, float]

KEEP_PUBLISHED = 1000  # ticks whose publication time is kept for the latency
DELAY_WINDOW = 15  # a UAV's command delay is the median age of its last this many new commands flown
DEFAULT_FAILSAFE = Failsafe()
LAND_GROUND_M = 0.05  # where a landing ends in a box without a floor: the ground (z = 0) plus the body


HOLD_KP_PER_S2 = 4.0  # the failsafe's position hold: (2 rad/s)^2 ...
HOLD_KD_PER_S = 4.0  # ... critically damped
HOLD_TILT_MAX_RAD = math.radians(20.0)
HOLD_ACCEL_MIN_G = 0.2  # alpha_z never below this (as the law's alpha_z_min_g)
HOLD_WALL_FRACTION = 0.05  # a hold point is kept this fraction of the width inside the walls


class Tracker(Protocol):
    """A vehicle's own part of the law, which flies the references its agent sends (``[control]
    tracking = "onboard"``; the paper's is :meth:`corral.agents.controller.Controller.track`,
    given by the caller: the plant does not assume a law)."""

    offset: AnyOffset  # Delta_i in force (the clock sets it when it adopts a version)

    def track(self, state: State, ref: ReferenceCommand) -> Command: ...

    def hold(self) -> None:
        """The failsafe holds the vehicle this tick (its reference is not flown)."""


def failsafe(state: State, hover_thrust_n: float, hold_m: Optional[Vec3] = None) -> AttitudeCommand:
    """The plant's own command for a UAV whose agent is silent: hold the position ``hold_m``
    (default: where the state is) at the current yaw, as a Crazyflie's onboard position hold
    would. A PD on position gives the acceleration alpha = g e_z + kp (hold - p) - kd v, its
    horizontal part bounded by a 20 degree tilt; (7), (8) turn it into thrust, roll and pitch
    for the vehicle's attitude controller. (Level at hover thrust, the first version's
    failsafe, drifts: a killed agent's UAV left the box by 1.7 m.)"""
    (x, y, z), (vx, vy, vz) = state.pos_world_m, state.vel_world_m_s
    hx, hy, hz = state.pos_world_m if hold_m is None else hold_m
    ax = HOLD_KP_PER_S2 * (hx - x) - HOLD_KD_PER_S * vx
    ay = HOLD_KP_PER_S2 * (hy - y) - HOLD_KD_PER_S * vy
    az = max(GRAVITY_M_S2 + HOLD_KP_PER_S2 * (hz - z) - HOLD_KD_PER_S * vz, HOLD_ACCEL_MIN_G * GRAVITY_M_S2)
    horizontal, limit = math.hypot(ax, ay), az * math.tan(HOLD_TILT_MAX_RAD)
    if horizontal > limit:
        ax, ay = ax * limit / horizontal, ay * limit / horizontal
    yaw = euler_from_quat(state.quat_wxyz)[2]
    thrust, roll, pitch = thrust_and_tilt((ax, ay, az), yaw, hover_thrust_n / GRAVITY_M_S2, math.inf)
    return AttitudeCommand(state.tick, thrust, roll, pitch, yaw)


def hold_point(position_m: Vec3, bounds: Sequence[Bounds]) -> Vec3:
    """Where the failsafe holds a UAV that was at ``position_m``: there, or, near or beyond a
    wall, ``HOLD_WALL_FRACTION`` of the width inside it."""
    out = []
    for p, b in zip(position_m, bounds):
        if b is not None:
            margin = HOLD_WALL_FRACTION * (b[1] - b[0])
            p = min(max(p, b[0] + margin), b[1] - margin)
        out.append(p)
    return tuple(out)  # type: ignore[return-value]


class PlantClock:
    """Commands of UAVs ``ids`` by tick, the configuration in force, the latency."""

    def __init__(
        self,
        ids: Sequence[int],
        view: SwarmView,
        *,
        limits: Limits,
        lockstep: bool,
        stale_ticks: int,
        bounds: Sequence[Bounds] = (None, None, None),
        failsafe: Failsafe = DEFAULT_FAILSAFE,
        period_s: float = 0.01,
        trackers: Optional[Mapping[int, Tracker]] = None,
    ) -> None:
        self.ids = list(ids)
        # tracking "onboard": each UAV's own loops, which fly its references (ReferenceCommand)
        self.trackers: dict[int, Tracker] = dict(trackers or {})
        self.failsafe, self.period_s = failsafe, period_s
        self.arrived_ns: dict[int, int] = {}  # id -> when its newest command arrived
        self.step = dict.fromkeys(self.ids, WAITING)  # id -> its step on the watchdog's ladder now
        self.step_ticks = {uid: dict.fromkeys(STEPS, 0) for uid in self.ids}  # realtime ticks per step
        self.delay_s = dict.fromkeys(self.ids, 0.0)  # id -> median age of its recent commands when first flown
        self.ages_s: dict[int, deque[float]] = {uid: deque(maxlen=DELAY_WINDOW) for uid in self.ids}
        self.flown_tick = dict.fromkeys(self.ids, -1)  # id -> the tick of the newest command flown
        self.bounds = tuple(bounds)  # the box per axis: the failsafe holds inside it
        self.holds: dict[int, Vec3] = {}  # UAVs on the failsafe -> the point it holds
        self.limits = limits
        self.rejected = Rejections()
        self.newest_published = -1  # the newest tick whose states went out
        self.gates = {uid: TickGate() for uid in self.ids}  # each UAV's command ticks
        self.cmd_keys = {uid: keys.uav(uid, "cmd") for uid in self.ids}
        self.n_uav = len(self.ids)
        self.view = view
        self.lockstep = lockstep
        self.stale_ticks = stale_ticks
        self.version = min(view.configs)
        self.commands: dict[int, dict[int, Command]] = {uid: {} for uid in self.ids}  # id -> tick -> command
        self.answered: dict[int, int] = {}  # tick -> how many UAVs' commands for it have come
        self.latest: dict[int, Command] = {}  # id -> newest command
        self.published_ns: dict[int, int] = {}  # tick -> when its states went out
        self.latency_us = array("d")  # every tick's first answer, 8 bytes each
        self.latency_us_by_uav = {uid: array("d") for uid in self.ids}  # the same per UAV
        self.late_ticks = 0  # lockstep ticks flown without every command
        self.failsafe_ticks = 0  # realtime ticks with some UAV on the failsafe
        self.failsafe_ticks_by_uav = dict.fromkeys(self.ids, 0)  # realtime ticks each UAV was on it
        # each UAV's law's failures (LawFault answers, flown on the failsafe) and the first (tick, reason)
        self.law_faults = dict.fromkeys(self.ids, 0)
        self.first_law_fault: dict[int, tuple[int, str]] = {}
        self.law_fault_tick: dict[int, int] = {}  # id -> the newest tick answered by a LawFault

    # -- events -------------------------------------------------------------------------
    def on_config(self, config: Config) -> None:
        """Keep a newer, well-formed configuration version (the newest again: ignored)."""
        if self.view.configs.get(config.version) == config:
            return
        reason = check_config(config, tuple(self.view.ids), max(self.view.configs))  # (the swarm's: a shard flies some)
        if reason is not None:
            self.rejected.add(keys.CONFIG, reason)
            return
        self.view.add_config(config)

    def adopt_newest(self, t_s: float) -> int:
        """The newest configuration version comes into force at ``t_s``; returns it."""
        newest = max(self.view.configs)
        if newest != self.version:
            self.version = newest
            self.view.adopt(newest, t_s)
            for uid, tracker in self.trackers.items():  # (the offset its beta is taken against)
                tracker.offset = self.view.offset(uid, newest)
        return self.version

    def adopt(self, version: int, t_s: float) -> None:
        """Version ``version`` (here already) comes into force at ``t_s``: a plant shard takes
        the version its lead adopted for the tick (:meth:`adopt_newest` is the lead's)."""
        if version != self.version:
            self.version = version
            self.view.adopt(version, t_s)
            for uid, tracker in self.trackers.items():
                tracker.offset = self.view.offset(uid, version)

    def published(self, tick: int, now_ns: int) -> None:
        """Tick ``tick``'s states went out at ``now_ns`` (a re-send counts anew)."""
        if tick > self.newest_published:
            self.newest_published = tick
        self.published_ns[tick] = now_ns
        self.published_ns.pop(tick - KEEP_PUBLISHED, None)

    def on_command(self, uid: int, command: Command, now_ns: int) -> bool:
        """Take UAV ``uid``'s command; True if it was the last one missing for its tick
        (lockstep: the moment to wake whoever waits in :meth:`complete`). A command that
        is not valid is counted and dropped."""
        tick = command.tick
        if type(command) is LawFault:
            return self._on_law_fault(uid, command)
        latest = self.latest.get(uid)
        reason = check_command(command, self.limits)
        if reason is None and self.law_fault_tick.get(uid) == tick:
            reason = CONFLICT  # (its law failed for this tick already)
        if reason is None:
            if latest is not None and tick == latest.tick:
                reason = None if command == latest else CONFLICT
            else:
                newest = self.newest_published
                reason = self.gates[uid].admit(tick, newest - self.stale_ticks, newest)
        if reason is not None:
            self.rejected.add(self.cmd_keys[uid], reason)
            return False
        if latest is None or tick > latest.tick:  # the first answer to its tick
            self.latest[uid] = command
            self.arrived_ns[uid] = now_ns
            sent = self.published_ns.get(tick)
            if sent is not None:
                self.latency_us.append((now_ns - sent) / 1e3)
                self.latency_us_by_uav[uid].append((now_ns - sent) / 1e3)
        elif tick == latest.tick:
            self.latest[uid] = command
        if not self.lockstep:
            return False
        by_tick = self.commands[uid]
        if tick in by_tick:  # a second answer (to a re-sent state): already counted
            by_tick[tick] = command
            return False
        by_tick[tick] = command
        answered = self.answered[tick] = self.answered.get(tick, 0) + 1
        return answered == self.n_uav

    def _on_law_fault(self, uid: int, fault: LawFault) -> bool:
        """The agent's law failed for ``fault.tick``: counted; the tick is answered with no
        command (lockstep: the failsafe flies it; realtime: the watchdog's silence runs on)."""
        tick = fault.tick
        reason = check_command(fault, self.limits)
        if reason is None:
            newest = self.newest_published
            reason = self.gates[uid].admit(tick, newest - self.stale_ticks, newest)
        if reason is None and tick <= self.law_fault_tick.get(uid, -1):
            return False  # (the same tick's again: an answer to a re-sent state)
        if reason is None and self.lockstep and self.commands[uid].get(tick) is not None:
            reason = CONFLICT  # (a command of the tick came already)
        if reason is not None:
            self.rejected.add(self.cmd_keys[uid], reason)
            return False
        self.law_fault_tick[uid] = tick
        self.law_faults[uid] += 1
        self.first_law_fault.setdefault(uid, (tick, fault.reason))
        if not self.lockstep:
            return False
        by_tick = self.commands[uid]
        by_tick[tick] = None  # type: ignore[assignment]  (answered: with nothing to fly)
        answered = self.answered[tick] = self.answered.get(tick, 0) + 1
        return answered == self.n_uav

    def _tracked(self, uid: int, state: State, ref: ReferenceCommand) -> Optional[Command]:
        """The vehicle's own half of its law (``track``) on ``ref``: its command, or None (the
        failsafe flies) where it raised or made no command or one that is not finite, counted
        as a failure of the law as the agent's are. (The bounds are the vehicle's: its own
        loops may command what the wire would not carry.)"""
        try:
            command = self.trackers[uid].track(state, ref)
            refused = (None if _finite(command) else "non-finite") if isinstance(command, TRACKED) else "no command"
        except Exception as exc:  # (a law of the user's, onboard)
            refused = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
            command = None
        if refused is None:
            return command
        self.law_faults[uid] += 1
        self.first_law_fault.setdefault(uid, (state.tick, f"in track(): {refused}"[:200]))
        return None

    def law_fault_figures(self, uid: int, period_s: float) -> dict:
        """UAV ``uid``'s law failures for its summary: ``law_faults`` (ticks) and
        ``law_fault`` (the first: when and what), none where its law never failed."""
        if not self.law_faults[uid]:
            return {}
        tick, reason = self.first_law_fault[uid]
        return {"law_faults": self.law_faults[uid], "law_fault": f"from {tick * period_s:.2f} s: {reason}"}

    def resumed(self, paused_from_ns: int, resumed_ns: int) -> None:
        """Realtime: the plant was paused from ``paused_from_ns`` to ``resumed_ns`` (its clock
        held, nothing published): every wall-clock time kept moves on by the pause, so no
        watchdog counts it as silence and no latency includes it. A command that came during
        the pause (answering the last tick published before it) is as fresh as the resume."""
        paused_ns = resumed_ns - paused_from_ns
        for uid, at_ns in self.arrived_ns.items():
            self.arrived_ns[uid] = min(at_ns + paused_ns, resumed_ns)
        for tick, at_ns in self.published_ns.items():
            self.published_ns[tick] = min(at_ns + paused_ns, resumed_ns)

    # -- what to fly --------------------------------------------------------------------
    def complete(self, tick: int) -> bool:
        """Lockstep: every UAV's command answering ``tick`` is here."""
        commands = self.commands
        return all(tick in commands[uid] for uid in self.ids)

    def take(self, tick: int) -> list[Optional[Command]]:
        """Lockstep: the commands answering ``tick`` in ``ids`` order (None: none came, fly
        the failsafe); forgets everything up to ``tick``."""
        answers = [self.commands[uid].pop(tick, None) for uid in self.ids]
        if None in answers:
            self.late_ticks += 1
        for by_tick in self.commands.values():
            if by_tick:  # (usually empty: only early or late commands stay)
                for old in [t for t in by_tick if t < tick]:
                    del by_tick[old]
        answered = self.answered
        answered.pop(tick, None)
        if answered:
            for old in [t for t in answered if t < tick]:
                del answered[old]
        return answers

    def fly(
        self, states: Sequence[State], commands: Sequence[Optional[Command]], hover_thrust_n: float
    ) -> list[Command]:
        """What each UAV flies this tick: its command, or, where there is none, the
        :func:`failsafe` holding the point where its commands stopped (:func:`hold_point`),
        until they come again; a UAV on the watchdog's ``land`` step has that point lowered at
        ``land_speed_m_s``, to the box's floor."""
        out: list[Command] = []
        for uid, state, command in zip(self.ids, states, commands):
            if command is not None:
                if self.holds:
                    self.holds.pop(uid, None)
                if type(command) is ReferenceCommand:  # tracked by the vehicle's own loops, from this state
                    command = self._tracked(uid, state, command)
                if command is not None:
                    out.append(command)
                    continue
            hold = self.holds.get(uid)
            if hold is None:
                hold = self.holds[uid] = hold_point(state.pos_world_m, self.bounds)
                tracker = self.trackers.get(uid)
                if tracker is not None:  # (its reference stands still while it is held)
                    tracker.hold()
            if self.step[uid] == LAND:
                floor = hold_point((hold[0], hold[1], -math.inf), self.bounds)[2]
                if not math.isfinite(floor):  # no floor in the box: the ground's
                    floor = LAND_GROUND_M
                hold = self.holds[uid] = (
                    hold[0],
                    hold[1],
                    max(floor, hold[2] - self.failsafe.land_speed_m_s * self.period_s),
                )
            out.append(failsafe(state, hover_thrust_n, hold))
        return out

    def held(self, states: Sequence[State], now_ns: int) -> list[Optional[Command]]:
        """Realtime: what the watchdog (:func:`corral.watchdog.step_of`) lets each UAV fly at
        ``now_ns``: its newest command, the attitude set-point it carries (``onboard``,
        ``hold-setpoint``), or None (a position hold or landing, :meth:`fly`)."""
        out: list[Optional[Command]] = []
        fs, period = self.failsafe, self.period_s
        for uid, state in zip(self.ids, states):
            command = self.latest.get(uid)
            if command is None:
                step, age_s = WAITING, 0.0
            else:
                age_s = (state.tick - command.tick) * period
                kind = type(command)
                torque = kind is TorqueCommand
                setpoint = not torque or command.roll_d_rad is not None
                silence_s = (now_ns - self.arrived_ns[uid]) / 1e9
                step = step_of(
                    fs,
                    silence_s=silence_s,
                    age_s=age_s,
                    torque=torque,
                    has_setpoint=setpoint,
                    reference=kind is ReferenceCommand,
                )
            self.step[uid] = step
            self.step_ticks[uid][step] += 1
            if step in FLOWN and command.tick != self.flown_tick[uid]:  # a new command: its age, in the window
                self.flown_tick[uid] = command.tick
                ages = self.ages_s[uid]
                ages.append(age_s)
                self.delay_s[uid] = statistics.median(ages)  # (a stall's backlog of old answers moves it little)
            if step not in FLOWN:
                self.failsafe_ticks_by_uav[uid] += 1
            if step in (ONBOARD, HOLD_SETPOINT):
                out.append(setpoint_of(command))
            elif step in FLOWN:
                out.append(command)
            else:
                out.append(None)
        if any(step not in FLOWN for step in self.step.values()):
            self.failsafe_ticks += 1
        return out


def setpoint_of(command: Command) -> AttitudeCommand:
    """The thrust and attitude set-point a command carries (an attitude command is one)."""
    if type(command) is AttitudeCommand:
        return command
    assert command.roll_d_rad is not None and command.pitch_d_rad is not None and command.yaw_d_rad is not None
    return AttitudeCommand(command.tick, command.thrust_n, command.roll_d_rad, command.pitch_d_rad, command.yaw_d_rad)

"""What every receiver checks before a message may steer anything: pure, and the same in
``corral sim`` and in the processes (the protocols in :mod:`corral.agents.lockstep` and
:mod:`corral.plant.clock` call it).

A message that decodes (:mod:`corral.codec`) is taken only if it is also *valid*:

- every number finite (:data:`NON_FINITE`);
- plausible for this box and vehicle (:data:`IMPLAUSIBLE`, :class:`Limits`): a share's
  p-bar no farther out than the transform (2) of a state can be (the kinematics clamp an
  escaped beta :data:`corral.transform.CLAMP_FRACTION` of the width inside), its
  p-bar-dot no larger than c(p-bar) times the fastest a vehicle can move in this box; a
  command's thrust between what the law always asks for (alpha_z >= ``alpha_z_min_g``)
  and the motors' total, its torque within a generous multiple of what the motors give;
- in time (:class:`TickGate`): a command only for a tick the plant has published and not
  older than its hold window; a share only within a window of the receiver's own tick;
  ticks never go back per sender (:data:`OUT_OF_ORDER`), and a second message for the same
  tick must equal the first (:data:`CONFLICT`); a state far ahead of the newest is taken only
  once the next tick confirms it (:data:`FUTURE` until then);
- a configuration only of a newer version (:data:`OLD_VERSION`) and well formed (UAVs of the
  scenario, finite positive weights, finite offsets, a spanning tree unless forced, edge
  faults on its edges with values in range);
- the plant's end of run (:func:`check_end`) only on time for its tick, of a known reason and
  not before the plant time already heard; and it is taken only if the plant's liveliness
  token goes with it (:data:`UNCONFIRMED` otherwise; :mod:`corral.plant_presence`).

Each check returns None (take it) or the reason, one of :data:`REASONS`;
:class:`Rejections` counts them per key and reason. What an open network cannot tell
apart is a well-formed message from an impostor: that is what ``--secure`` is for.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from corral import graph
from corral.faults.edge import first_problem
from corral.messages import (
    LAW_FAULT_REASON_MAX,
    MAX_TRANSITION_DEPTH,
    AttitudeCommand,
    Command,
    Config,
    LawFault,
    OffsetTransition,
    PlantEnd,
    PlantTick,
    ReferenceCommand,
    Share,
    State,
    Status,
    TorqueCommand,
)
from corral.offsets import CircleOffset, ConstantOffset
from corral.scenario import Scenario, adversary_problems
from corral.transform import CLAMP_FRACTION
from corral.vehicle import GRAVITY_M_S2, vehicle_params
from corral.watchdog import STEPS

MALFORMED = "malformed"  # does not decode (corral.codec)
NON_FINITE = "non-finite"
IMPLAUSIBLE = "implausible"
FUTURE = "future-tick"
STALE = "stale-tick"
OUT_OF_ORDER = "out-of-order"
CONFLICT = "conflicting-duplicate"
WRONG_MODE = "wrong-mode"
OLD_VERSION = "old-version"
BAD_CONFIG = "bad-config"
UNCONFIRMED = "unconfirmed"  # an end of run that the plant's liveliness token did not confirm
REASONS = (
    MALFORMED,
    NON_FINITE,
    IMPLAUSIBLE,
    FUTURE,
    STALE,
    OUT_OF_ORDER,
    CONFLICT,
    WRONG_MODE,
    OLD_VERSION,
    BAD_CONFIG,
    UNCONFIRMED,
)
END_REASONS = ("duration", "stopped")  # PlantEnd.reason
CONTACT_BOUNDS = ("floor", "ceiling")  # GroundContact.bound (corral.metrics)

SHARE_AHEAD_TICKS = 2  # lockstep: a neighbour's share may be this many ticks ahead of the own state
# realtime: ... this much (the plant does not wait: under load an agent may take its own state
# a few ticks after a neighbour has shared it; 2 ticks refused legitimate shares there)
SHARE_AHEAD_S = 0.5
COMMAND_BEHIND_S = 10.0  # realtime: a command may answer a state this old (the watchdog decides what flies)
COMMAND_DELAY_MAX_S = 60.0  # a state's command_delay_s
SHARE_BEHIND_S = 2.0  # ... and this much older (realtime uses the newest share it has)
UNBOUNDED_REACH_M = 1000.0  # on an axis without walls: farther from 0 is not plausible
TORQUE_MARGIN = 1000.0  # a command's torque may exceed what the motors give by this factor
PLAUSIBLE_RATE_RAD_S = 1000.0  # |yaw rate| of a share
YAW_MAX_RAD = 4.0 * math.pi  # |yaw| of a share (atan2's range, with room)
HALF_PI = 0.5 * math.pi * (1.0 + 1e-12)  # |roll|, |pitch| of an attitude set-point: asin's and atan's range, (8)
POSITION_MAX_M = 1e6  # a state's |x|, |y|, |z|
SPEED_MAX_M_S = 1e5  # a state's |velocity| per axis
BODY_RATE_MAX_RAD_S = 1e5  # a state's |body rate| per axis (a flipping vehicle reaches a few hundred)
SPEED_MARGIN = 2.0  # on the fastest a vehicle gets across the box from rest


class Limits(NamedTuple):
    """The plausible values of one scenario's messages (:func:`limits_of`)."""

    pbar_max: tuple[float, float, float]  # |p-bar| per axis (m on an axis without walls)
    speed_max_m_s: float  # |beta-dot| per axis
    pbar_dot_scale: tuple[Optional[float], Optional[float], Optional[float]]  # 2 speed_max / (U - L)
    thrust_min_n: float
    thrust_max_n: float
    torque_max_n_m: tuple[float, float, float]
    mode: str  # "torque" or "attitude": the commands the plant takes
    period_s: float  # the control period: a tick's time is tick * period_s (to rounding)
    tracking: str = "agent"  # "onboard": the plant takes references (ReferenceCommand) only


def limits_of(scenario: Scenario) -> Limits:
    """The limits of ``scenario``'s box and vehicle; a share's in its law's coordinates (the
    paper's p-bar, any other law's beta in metres, as on an axis without walls)."""
    veh = vehicle_params(scenario.vehicle)
    bounds = scenario.box.bounds
    widths = tuple(None if b is None else b[1] - b[0] for b in bounds)
    edge = math.log((1.0 - CLAMP_FRACTION) / CLAMP_FRACTION) * (1.0 + 1e-9)  # p-bar at the clamp
    shared = widths if scenario.control.law == "paper" else (None, None, None)  # (beta in m: corral.law_interface)
    pbar_max = tuple(UNBOUNDED_REACH_M if w is None else edge for w in shared)
    # from rest, at full thrust plus gravity, across the box's diagonal
    accel_max = GRAVITY_M_S2 + veh.max_thrust_n / veh.mass_kg
    diagonal = math.sqrt(sum((UNBOUNDED_REACH_M if w is None else w) ** 2 for w in widths))
    speed_max = SPEED_MARGIN * math.sqrt(2.0 * accel_max * diagonal)
    roll_pitch = TORQUE_MARGIN * veh.arm_m * veh.max_thrust_n
    return Limits(
        pbar_max=pbar_max,  # type: ignore[arg-type]
        speed_max_m_s=speed_max,
        pbar_dot_scale=tuple(None if w is None else 2.0 * speed_max / w for w in shared),  # type: ignore[arg-type]
        thrust_min_n=veh.mass_kg * scenario.control.alpha_z_min_g * GRAVITY_M_S2 * (1.0 - 1e-9),
        thrust_max_n=veh.max_thrust_n,
        torque_max_n_m=(roll_pitch, roll_pitch, TORQUE_MARGIN * veh.yaw_torque_per_thrust_m * veh.max_thrust_n),
        mode=scenario.control.mode,
        period_s=scenario.control_period_s,
        tracking=scenario.control.tracking,
    )


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))  # (NaN and +-inf are not; ints are)


def _why(*values: float) -> str:
    """The reason for values that failed a range check: NaN and infinities fail every one
    (each check is written ``lo <= x <= hi``, false for NaN), so the fast path of a valid
    message is comparisons only and the reason is worked out here, for refused ones."""
    return IMPLAUSIBLE if _finite(*values) else NON_FINITE


def check_share(share: Share, limits: Limits) -> Optional[str]:
    """The values of a neighbour's share (its tick is the caller's :class:`TickGate`'s)."""
    (px, py, pz), (vx, vy, vz) = pbar, pbar_dot = share.pbar, share.pbar_dot
    t_s, yaw, yaw_rate = share.t_s, share.yaw_rad, share.yaw_rate_rad_s
    (mx, my, mz), (sx, sy, sz), speed = limits.pbar_max, limits.pbar_dot_scale, limits.speed_max_m_s
    # p-bar-dot = c beta-dot, c = (U - L) / (a b) = 4 cosh^2(p-bar / 2) / (U - L) = 2 (1 + cosh p-bar) / (U - L)
    cosh = math.cosh
    if (
        -mx <= px <= mx
        and -my <= py <= my
        and -mz <= pz <= mz
        and abs(vx) <= (speed if sx is None else sx * (1.0 + cosh(px)))
        and abs(vy) <= (speed if sy is None else sy * (1.0 + cosh(py)))
        and abs(vz) <= (speed if sz is None else sz * (1.0 + cosh(pz)))
        and -YAW_MAX_RAD <= yaw <= YAW_MAX_RAD
        and -PLAUSIBLE_RATE_RAD_S <= yaw_rate <= PLAUSIBLE_RATE_RAD_S
        and share.tick >= 0
        and _on_time(share.tick, t_s, limits.period_s)
    ):
        return None
    return _why(t_s, *pbar, *pbar_dot, yaw, yaw_rate)


REFERENCE_WEIGHT_MAX = 1e6  # sum a_ij of a reference's sums (whatever they ask, the vehicle's governor (1.) bounds)
SUM_SLACK = 1.0 + 1e-9  # a sum's bound, over the rounding of the terms


def check_reference(ref: ReferenceCommand, limits: Limits) -> Optional[str]:
    """A reference's values (the sums of (3) for a vehicle that tracks onboard): finite; its
    own values those of a plausible share, on time for its tick; its weights in [0,
    ``REFERENCE_WEIGHT_MAX``], and each sum within what its weight allows (a difference of
    two plausible p-bar, p-bar-dot or psi per unit of weight)."""
    (px, py, pz), (vx, vy, vz) = ref.pbar, ref.pbar_dot
    (wx, wy, wz), wyaw = ref.weight, ref.yaw_weight
    (dx, dy, dz), (rx, ry, rz), (sx, sy, sz) = ref.diff, ref.diff_rate, ref.spread
    (mx, my, mz), (cx, cy, cz), speed = limits.pbar_max, limits.pbar_dot_scale, limits.speed_max_m_s
    cosh = math.cosh
    # the fastest p-bar-dot per axis (at the clamp: c = 2 (1 + cosh p-bar) / (U - L))
    fx = speed if cx is None else cx * (1.0 + cosh(mx))
    fy = speed if cy is None else cy * (1.0 + cosh(my))
    fz = speed if cz is None else cz * (1.0 + cosh(mz))
    big, k = REFERENCE_WEIGHT_MAX, 2.0 * SUM_SLACK
    if (
        -mx <= px <= mx
        and -my <= py <= my
        and -mz <= pz <= mz
        and abs(vx) <= (speed if cx is None else cx * (1.0 + cosh(px)))
        and abs(vy) <= (speed if cy is None else cy * (1.0 + cosh(py)))
        and abs(vz) <= (speed if cz is None else cz * (1.0 + cosh(pz)))
        and -YAW_MAX_RAD <= ref.yaw_rad <= YAW_MAX_RAD
        and -PLAUSIBLE_RATE_RAD_S <= ref.yaw_rate_rad_s <= PLAUSIBLE_RATE_RAD_S
        and 0.0 <= wx <= big
        and 0.0 <= wy <= big
        and 0.0 <= wz <= big
        and 0.0 <= wyaw <= big
        and abs(dx) <= k * mx * wx
        and abs(dy) <= k * my * wy
        and abs(dz) <= k * mz * wz
        and abs(rx) <= k * fx * wx
        and abs(ry) <= k * fy * wy
        and abs(rz) <= k * fz * wz
        and 0.0 <= sx <= k * mx * wx
        and 0.0 <= sy <= k * my * wy
        and 0.0 <= sz <= k * mz * wz
        and abs(ref.yaw_diff_rad) <= math.pi * SUM_SLACK * wyaw
        and abs(ref.yaw_diff_rate_rad_s) <= k * PLAUSIBLE_RATE_RAD_S * wyaw
        and ref.tick >= 0
        and _on_time(ref.tick, ref.t_s, limits.period_s)
    ):
        return None
    return _why(
        ref.t_s, *ref.pbar, *ref.pbar_dot, ref.yaw_rad, ref.yaw_rate_rad_s, *ref.weight, ref.yaw_weight,
        *ref.diff, *ref.diff_rate, *ref.spread, ref.yaw_diff_rad, ref.yaw_diff_rate_rad_s,
    )  # fmt: skip


def check_command(command: Command, limits: Limits) -> Optional[str]:
    """The values of an agent's command (its tick is checked against what was published):
    with ``tracking = "onboard"`` a reference and nothing else, otherwise a command of the
    scenario's mode."""
    if type(command) is LawFault:  # (what failed is said in the reason: any mode's law may fail)
        return None if command.tick >= 0 and len(command.reason) <= LAW_FAULT_REASON_MAX else IMPLAUSIBLE
    if type(command) is ReferenceCommand:
        return check_reference(command, limits) if limits.tracking == "onboard" else WRONG_MODE
    if limits.tracking == "onboard":
        return WRONG_MODE
    thrust = command.thrust_n
    thrust_ok = limits.thrust_min_n <= thrust <= limits.thrust_max_n and command.tick >= 0
    if type(command) is TorqueCommand:
        if limits.mode != "torque":
            return WRONG_MODE
        tx, ty, tz = torque = command.torque_body_n_m
        mx, my, mz = limits.torque_max_n_m
        if thrust_ok and -mx <= tx <= mx and -my <= ty <= my and -mz <= tz <= mz:
            roll, pitch, yaw = command.roll_d_rad, command.pitch_d_rad, command.yaw_d_rad
            if roll is None and pitch is None and yaw is None:
                return None  # (a sender that gives no set-point: the watchdog holds position instead)
            if (
                roll is not None
                and pitch is not None
                and yaw is not None
                and -HALF_PI <= roll <= HALF_PI
                and -HALF_PI <= pitch <= HALF_PI
                and -1e6 <= yaw <= 1e6
            ):
                return None
            return _why(*(x if x is not None else math.nan for x in (roll, pitch, yaw)))
        return _why(thrust, *torque)
    if type(command) is AttitudeCommand:
        if limits.mode != "attitude":
            return WRONG_MODE
        roll, pitch, yaw = command.roll_d_rad, command.pitch_d_rad, command.yaw_d_rad
        if thrust_ok and -HALF_PI <= roll <= HALF_PI and -HALF_PI <= pitch <= HALF_PI and -1e6 <= yaw <= 1e6:
            return None
        return _why(thrust, roll, pitch, yaw)
    return MALFORMED


def _on_time(tick: int, t_s: float, period_s: float) -> bool:
    """``t_s`` is tick ``tick``'s time (within half a period: the plant's clock sums steps)."""
    return abs(t_s - tick * period_s) <= 0.5 * period_s


def check_plant_tick(message: PlantTick, limits: Limits) -> Optional[str]:
    """The lead plant shard's tick: a sane tick and version, its time on time."""
    if message.tick >= 0 and message.config_version >= 0 and _on_time(message.tick, message.t_s, limits.period_s):
        return None
    return _why(message.t_s)


def check_state(state: State, limits: Limits) -> Optional[str]:
    """The plant's state of one UAV: finite, a unit quaternion, sane tick, time and version."""
    (x, y, z), (vx, vy, vz), (qw, qx, qy, qz), (p, q, r) = pos, vel, quat, rate = (
        state.pos_world_m,
        state.vel_world_m_s,
        state.quat_wxyz,
        state.rate_body_rad_s,
    )
    big, fast, spin = POSITION_MAX_M, SPEED_MAX_M_S, BODY_RATE_MAX_RAD_S
    if (
        -big <= x <= big
        and -big <= y <= big
        and -big <= z <= big
        and -fast <= vx <= fast
        and -fast <= vy <= fast
        and -fast <= vz <= fast
        and -spin <= p <= spin
        and -spin <= q <= spin
        and -spin <= r <= spin
        and abs(qw * qw + qx * qx + qy * qy + qz * qz - 1.0) <= 1e-6
        and state.tick >= 0
        and state.config_version >= 0
        and 0.0 <= state.command_delay_s <= COMMAND_DELAY_MAX_S
        and _on_time(state.tick, state.t_s, limits.period_s)
    ):
        return None
    return _why(state.t_s, state.command_delay_s, *pos, *vel, *quat, *rate)


def check_config(config: Config, ids: tuple[int, ...], newest_version: int) -> Optional[str]:
    """A configuration version: newer than ``newest_version`` and well formed."""
    if config.version <= newest_version:
        return OLD_VERSION
    known = set(ids)
    edges = []
    for e in config.edges:
        if e.from_id not in known or e.to_id not in known or e.from_id == e.to_id:
            return BAD_CONFIG
        if not (math.isfinite(e.weight) and e.weight > 0.0):
            return BAD_CONFIG
        edges.append((e.from_id, e.to_id, e.weight))
    if set(config.offsets) != known:
        return BAD_CONFIG
    for offset in config.offsets.values():
        if not _offset_finite(offset):
            return BAD_CONFIG
    if not config.forced and not graph.has_spanning_tree(graph.Graph.of(ids, edges)):
        return BAD_CONFIG
    if first_problem(config.faults, {(j, i) for j, i, _ in edges}) is not None:  # (an agent builds its lines of them)
        return BAD_CONFIG
    liars = [a.id for a in config.adversaries]
    if len(set(liars)) != len(liars) or any(adversary_problems(a, known) for a in config.adversaries):
        return BAD_CONFIG
    return None


def _offset_finite(offset, depth: int = 0) -> bool:
    if offset is None:
        return True
    if isinstance(offset, ConstantOffset):
        return _finite(*offset.value)
    if isinstance(offset, CircleOffset):
        return _finite(*offset.center, offset.radius, offset.rate, offset.phase) and offset.radius >= 0.0
    if isinstance(offset, OffsetTransition):
        duration, start = offset.duration_s, offset.start_s
        return (
            depth < MAX_TRANSITION_DEPTH
            and _finite(duration)
            and duration >= 0.0
            and (start is None or (_finite(start) and start >= 0.0))
            and _offset_finite(offset.old, depth + 1)
            and _offset_finite(offset.new, depth + 1)
        )
    return False


def check_status(status: Status) -> Optional[str]:
    """A process's status (the dashboard shows it): finite, counts not negative."""
    contacts = status.ground_contact.values()
    times = (*status.flipped_at_s.values(), *(c.since_s for c in contacts))
    if not _finite(status.t_s, status.governor_active_s, *status.share_age_s.values(), *times):
        return NON_FINITE
    if any(age < 0.0 for age in status.share_age_s.values()) or any(t < 0.0 for t in times):
        return IMPLAUSIBLE
    if any(c.bound not in CONTACT_BOUNDS for c in contacts):
        return IMPLAUSIBLE
    if min(status.sent, status.received, status.malformed, status.saturated_ticks, status.config_version) < 0:
        return IMPLAUSIBLE
    if status.role not in ("plant", "agent", "supervisor", "recorder", "dashboard"):
        return IMPLAUSIBLE
    if any(step not in STEPS for step in status.watchdog.values()):
        return IMPLAUSIBLE
    return None


def check_end(end: PlantEnd, period_s: float, newest_t_s: float) -> Optional[str]:
    """The plant's end of run: finite, its time that of its tick, a known reason, and not
    before ``newest_t_s``, the newest plant time the receiver has heard (its status)."""
    if not _finite(end.t_s):
        return NON_FINITE
    if end.tick < 0 or not _on_time(end.tick, end.t_s, period_s) or end.reason not in END_REASONS:
        return IMPLAUSIBLE
    if end.t_s < newest_t_s - 0.5 * period_s:
        return STALE
    return None


class TickGate:
    """Ticks of one sender, in order: :meth:`admit` says whether tick ``tick`` may be
    taken given the receiver's window. ``resync``: a tick beyond the window is taken once
    the next one follows it (a plant's clock seen by an agent that stalled); without it,
    never (a command beyond what the plant published)."""

    __slots__ = ("newest", "candidate", "resync")

    def __init__(self, *, resync: bool = False) -> None:
        self.newest = -1  # the newest tick taken
        self.candidate = -2  # a tick beyond the window, taken if the next one follows it
        self.resync = resync

    def admit(self, tick: int, low: int, high: Optional[int]) -> Optional[str]:
        """None (take ``tick``, which may equal the newest: a re-send) or the reason.
        Ticks in [``low``, ``high``] are taken; below ``low`` are stale; above ``high``
        (if given) are future, unless ``resync`` and ``tick`` follows the previous future
        tick, i.e. the sender's clock really jumped."""
        if tick < self.newest:
            return OUT_OF_ORDER
        if tick < low:
            return STALE
        if high is not None and tick > high:
            confirmed = self.resync and tick == self.candidate + 1
            self.candidate = tick
            if not confirmed:
                return FUTURE
        self.newest = tick
        return None


class Rejections:
    """Rejected messages per key (relative to the swarm, e.g. ``uav/2/cmd``) and reason."""

    __slots__ = ("by_key", "total")

    def __init__(self) -> None:
        self.by_key: dict[str, dict[str, int]] = {}
        self.total = 0

    def add(self, key: str, reason: str) -> None:
        reasons = self.by_key.get(key)
        if reasons is None:
            reasons = self.by_key[key] = {}
        reasons[reason] = reasons.get(reason, 0) + 1
        self.total += 1

    def merge(self, other: dict[str, dict[str, int]]) -> None:
        """Add ``other`` (the same shape, e.g. another process's report)."""
        for key, reasons in other.items():
            for reason, n in reasons.items():
                mine = self.by_key.setdefault(key, {})
                mine[reason] = mine.get(reason, 0) + n
                self.total += n


def combined(*by_keys: dict[str, dict[str, int]]) -> dict[str, dict[str, int]]:
    """The sum of several rejection counts (key -> reason -> count), as a new dict."""
    out = Rejections()
    for by_key in by_keys:
        out.merge(by_key)
    return out.by_key

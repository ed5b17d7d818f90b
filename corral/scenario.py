"""Scenario files (``topologies/*.toml``): the Structs they decode into, and validation.

A scenario is decoded straight into these Structs with unknown fields forbidden, so a
typo fails at load with the field's path; :func:`check` then checks what types cannot
(duplicate ids, edges to unknown UAVs, positive gains, a box with lower < upper, an
initial beta inside the box, finite numbers), section by section. Every problem of a file
is found at once: where the whole file does not decode, each section, each ``[[uav]]``,
``[[edge]]`` and ``[[fault]]`` is decoded on its own, and the parts that decode are checked
(the others count as absent, so one mistake does not bring others that are not there). A
:class:`ScenarioError` names the file and, for each problem, the field, a UAV by its id
(``$.uav[id=3].position``; by its place where it has none). The format is documented in
``topologies/README.md``.

Pure: no I/O beyond reading the file in :func:`load` (and a trace fault's CSV file).
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, NamedTuple, Optional, get_args

import msgspec
import msgspec.inspect as mi

from corral.faults.edge import EdgeFault, TraceFault, first_problem, parse_trace_csv, problem
from corral.offsets import CircleOffset, Offset, offset_at

Vec3 = tuple[float, float, float]
Interval = tuple[float, float]
AXES = ("x", "y", "z")


class ScenarioError(ValueError):
    """A scenario that cannot be flown: every problem found, each a (field, reason); the
    message names the file and each field, one problem a line, the first line saying how
    many where there are several. ``field`` and ``reason`` are the first problem's."""

    def __init__(self, source: str, field: str, reason: str, *, more: Sequence[tuple[str, str]] = ()) -> None:
        self.source, self.field, self.reason = source, field, reason
        self.problems: list[tuple[str, str]] = [(field, reason), *more]
        lines = self.messages
        super().__init__(lines[0] if len(lines) == 1 else "\n  ".join([f"{source}: {len(lines)} errors", *lines]))

    @classmethod
    def of(cls, source: str, problems: Sequence[tuple[str, str]]) -> ScenarioError:
        """The error of one or more ``problems`` (field, reason)."""
        (field, reason), *more = problems
        return cls(source, field, reason, more=more)

    @property
    def messages(self) -> list[str]:
        """One line per problem: ``source: field: reason``."""
        return [f"{self.source}: {field}: {reason}" for field, reason in self.problems]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


MAX_SHARE_DELAY_TICKS = 10  # [clock] share_delay_ticks: at most this (the shares an agent keeps are 64 ticks)


class Clock(_Strict):
    """Rates. The control period must be a whole number of physics steps.

    100 Hz is the rate of an offboard Crazyflie position loop; with the attitude gain
    bounded by (K + lambda_gamma) h <= 0.5 the law is stable there (the paper's unbounded K
    diverges even at 250 Hz: docs/theory.md#attitude-gain-bound). 2 ms is MuJoCo's default step."""

    physics_dt_s: float = 0.002  # MuJoCo / ideal-model integration step, s
    control_rate_hz: float = 100.0  # rate of states, shares and commands, Hz
    # Lockstep: the command of tick k uses each in-neighbour's share of tick k - share_delay_ticks.
    # 0 (the default): the same tick's shares, the paper's law sampled without delay; each agent
    # waits a second time a tick, for its neighbours. 1: a share is heard the tick after it is
    # sent, as over a real wire, and each agent wakes once a tick (its neighbours' shares are in
    # when its state comes): cheaper for a big swarm (docs/performance.md), but a delay the
    # law's margins must carry. Realtime flies the wire's own delay and ignores it.
    share_delay_ticks: int = 0


class Box(_Strict):
    """Constraint on beta = p - offset, per axis [lower, upper] in m; None = unbounded."""

    x: Optional[Interval] = None
    y: Optional[Interval] = None
    z: Optional[Interval] = None

    def axis(self, index: int) -> Optional[Interval]:
        return (self.x, self.y, self.z)[index]

    @property
    def bounds(self) -> tuple[Optional[Interval], Optional[Interval], Optional[Interval]]:
        """(x, y, z): each axis' (lower, upper) in m, or None where unbounded."""
        return self.x, self.y, self.z


class Gains(_Strict):
    """The paper's design parameters (simulation study values as defaults)."""

    k1: float = 1.0  # consensus gain of the position reference (3a), 1/s
    k2: float = 1.0  # consensus gain of the yaw reference (3b), 1/s
    lambda_p: float = 3.0  # position sliding surface slope, 1/s
    lambda_gamma: float = 10.0  # attitude sliding surface slope, 1/s
    q_p: float = 2.0  # position loop gain, 1/s
    q_gamma: float = 0.5  # attitude loop gain, 1/s


class GainsOverride(_Strict):
    """Per-UAV override of some of the defaults in ``[gains]``."""

    k1: Optional[float] = None
    k2: Optional[float] = None
    lambda_p: Optional[float] = None
    lambda_gamma: Optional[float] = None
    q_p: Optional[float] = None
    q_gamma: Optional[float] = None


class FixedReference(_Strict):
    """Axes whose reference p-bar_d is held at a constant (the experiment's z-bar_d = 0.4)."""

    x: Optional[float] = None
    y: Optional[float] = None
    z: Optional[float] = None

    def axis(self, index: int) -> Optional[float]:
        return (self.x, self.y, self.z)[index]


class Control(_Strict):
    """How the law is applied."""

    mode: Literal["torque", "attitude"] = "torque"
    # Freeze an axis' reference while sum_j a_ij |nu_j - nu_i| <= dead_band_m (experiment).
    dead_band_m: float = 0.0
    fixed_reference: FixedReference = FixedReference()
    yaw_consensus: bool = True  # False: psi_d stays at psi_d(0) (experiment: yaw not controlled)
    # Natural frequency of the critically damped filter giving d/dt and d2/dt2 of phi_d, theta_d.
    command_filter_hz: float = 8.0
    # Bound on (attitude gain + lambda_gamma) * control period, for a stable sampled loop.
    attitude_gain_period_max: float = 0.5
    # alpha_z is bounded below by this fraction of g, so (8) keeps alpha_z > 0.
    alpha_z_min_g: float = 0.2
    # The thrust direction alpha tilts at most this much from vertical, deg.
    max_tilt_deg: float = 45.0
    # "on": shape what the position loop is asked for so that it stays inside the vehicle's
    # envelope (docs/theory.md#the-governor); "off": the paper's law literally.
    governor: Literal["on", "off"] = "on"
    # How (10)'s Euler-angle accelerations become a body torque: "rigid" through the
    # rigid-body kinematics (what a real vehicle and MuJoCo need at large tilts), "euler" as
    # printed in the paper (exact on its model (1), the ideal plant), "auto": the one exact
    # for the plant flown. To reproduce the paper: governor "off", torque_map "euler".
    torque_map: Literal["auto", "rigid", "euler"] = "auto"
    # Fraction of the vehicle's accelerations the governor plans with (the rest is margin
    # for tracking errors and the attitude's lag).
    envelope_fraction: float = 0.5
    # realtime: "on": each agent commands for its state predicted over the plant's measured
    # command delay (corral/agents/predictor.py); "off": for the state as measured (to measure what the
    # prediction buys). Tracking "agent" only; lockstep has no delay to predict over.
    delay_prediction: Literal["on", "off"] = "on"
    # Where the loops (6)-(10) run. "onboard" (the default, docs/design.md#tracking-onboard): the
    # agent sends the in-neighbours' sums of (3) (messages.ReferenceCommand); the vehicle takes
    # the own terms from its own newest state, integrates its reference and tracks it at its
    # own rate, so a late or lost packet is flown on the last sums and only the neighbours'
    # terms are ever late. "agent": the agent sends the thrust and torque (or attitude
    # set-point) itself, over the link. Lockstep flies the same floats either way.
    tracking: Literal["agent", "onboard"] = "onboard"
    # The control law every agent flies (corral/law_interface.py says what a law is; docs/laws.md):
    # "paper" (the paper's, the default), "linear" (the same loops on beta itself: no barrier
    # transform), "MODULE:CLASS" (a law of your own: MODULE.py beside the scenario file, else an
    # installed module; also "PATH.py:CLASS"), or the name a package offers in the entry point
    # group corral.laws. A law without an onboard half flies tracking "agent".
    law: str = "paper"


BUILTIN_LAWS = ("paper", "linear")


class Failsafe(_Strict):
    """The vehicle's watchdog in realtime (corral/plant/clock.py, docs/design.md#the-watchdog): what
    the plant flies a UAV on as its commands fall silent or arrive late, one step down a
    ladder at a time, back up as soon as fresh commands come. Silence is the time since the
    newest valid command *arrived*, on the plant's clock; a command's age is how old the state
    it answers is. Lockstep waits for every command and uses none of this."""

    # fly the newest command while one arrived within this, s (10 control periods at 100 Hz:
    # a Crazyflie's radio link delivers set-points every 10 ms)
    fresh_s: float = 0.1
    # silent longer: hold the newest command's thrust and attitude set-point on the onboard
    # attitude controller; longer than this: hold position, s. A Crazyflie's commander levels
    # after 0.5 s without set-points, but a tilted set-point held that long drifted: 50 +- 20 ms
    # with 2 % loss (stalls of 0.3 s, in order) gave 384 violating ticks in 30 s with 0.5 s,
    # none with 0.2 s (docs/design.md#the-watchdog)
    hold_position_s: float = 0.2
    # silent longer: descend at land_speed_m_s to the box's floor and stay there; 0: never
    # (a position hold until commands come again, what the process faults' rejoin needs), s
    land_s: float = 0.0
    land_speed_m_s: float = 0.3
    # torque mode: a torque answering a state older than this is not flown (the attitude loop
    # (10) cannot close over a link); the onboard attitude controller holds the thrust and
    # attitude set-point the same command carries instead, s (2 control periods at 100 Hz)
    torque_age_s: float = 0.02
    # a command answering a state older than this is never flown, however fresh its arrival:
    # hold position (the agents predict over the round trip, docs/theory.md#delay), s
    max_age_s: float = 0.5
    # tracking "onboard": the vehicle tracks its newest reference while one arrived within
    # this; silent longer: hold position (and land after land_s), s. Jitter and loss of a
    # radio link never leave it silent this long; a dead agent or a stalled link does
    reference_horizon_s: float = 1.0


class Resilience(_Strict):
    """Resilient consensus (W-MSR, docs/theory.md#resilient-consensus): with ``f`` >= 1 every
    agent, per axis, leaves out of (3) up to ``f`` in-neighbours whose value is above its own
    and up to ``f`` below it (the same neighbours from the position and the velocity sums).
    0: the paper's law, bit for bit."""

    f: int = 0


AdversaryKind = Literal["constant", "ramp", "noise", "frozen"]


class Adversary(_Strict):
    """A UAV whose agent lies on its own keys from ``start_s`` on (simulation time), with
    valid credentials: its shares claim

    - ``constant``: beta = ``value_m``;
    - ``ramp``: its true beta plus ``rate_m_s`` * (t - start_s);
    - ``noise``: its true beta plus Gaussian noise of ``sigma_m`` per axis (seeded by
      ``seed``);
    - ``frozen``: its share of ``start_s``, again and again (the tick moving on).

    Its own UAV flies on the honest law (the plant keeps it inside the box either way)."""

    id: int
    kind: AdversaryKind
    start_s: float = 0.0
    value_m: Optional[Vec3] = None  # constant
    rate_m_s: Optional[Vec3] = None  # ramp
    sigma_m: Optional[float] = None  # noise
    seed: int = 0  # noise


ADVERSARY_NEEDS = {"constant": "value_m", "ramp": "rate_m_s", "noise": "sigma_m"}  # kind -> its field


class Vehicle(_Strict):
    """The quadrotor: a preset plus optional overrides (see corral/plant/README.md)."""

    preset: Literal["crazyflie2"] = "crazyflie2"
    mass_kg: Optional[float] = None
    inertia_kg_m2: Optional[Vec3] = None  # diagonal, body x, y, z
    arm_m: Optional[float] = None  # centre to motor, per axis of the X (motor at (+-a, +-a))
    max_thrust_per_motor_n: Optional[float] = None
    yaw_torque_per_thrust_m: Optional[float] = None
    # The vehicle's own attitude controller in attitude mode (corral/plant/onboard.py): "tilt-first"
    # on the attitude quaternion, tilt before yaw; "euler": the cascade on Euler angles.
    attitude_controller: Literal["tilt-first", "euler"] = "tilt-first"


class Uav(_Strict):
    """One UAV: initial state, reference, offset."""

    id: int
    position: Vec3  # initial position of the centre of mass, world, m
    attitude: Vec3 = (0.0, 0.0, 0.0)  # initial roll, pitch, yaw, rad
    reference: Optional[Vec3] = None  # p-bar_d(0); default: the transformed initial position
    # beta_d(0) in m, the same reference in the box's own coordinates (decode turns it into
    # ``reference``, with the transform (2), and leaves this None); not with ``reference``
    reference_m: Optional[Vec3] = None
    yaw_reference: float = 0.0  # psi_d(0), rad
    offset: Optional[Offset] = None  # default: no offset
    gains: Optional[GainsOverride] = None


class Edge(_Strict):
    """A directed edge j -> i: UAV ``to`` hears UAV ``from`` with weight a_ij."""

    from_: int = msgspec.field(name="from")
    to: int
    weight: float = 1.0


class Scenario(_Strict):
    """A whole scenario file."""

    name: str
    uav: list[Uav]
    duration_s: float = 20.0
    description: str = ""
    clock: Clock = Clock()
    box: Box = Box()
    gains: Gains = Gains()
    control: Control = Control()
    vehicle: Vehicle = Vehicle()
    failsafe: Failsafe = Failsafe()
    resilience: Resilience = Resilience()
    edge: list[Edge] = []
    fault: list[EdgeFault] = []  # edge faults (corral.faults.edge), as [[fault]] tables
    fault_seed: int = 0  # keys the faults' random draws: same seed, same run
    adversary: list[Adversary] = []  # lying agents, as [[adversary]] tables (tests of resilience)

    @property
    def ids(self) -> list[int]:
        return [u.id for u in self.uav]

    def gains_of(self, uav: Uav) -> Gains:
        """The defaults of ``[gains]`` with the UAV's own overrides applied."""
        if uav.gains is None:
            return self.gains
        changes = {f: v for f in uav.gains.__struct_fields__ if (v := getattr(uav.gains, f)) is not None}
        return msgspec.structs.replace(self.gains, **changes)

    @property
    def ticks_per_control(self) -> int:
        """Physics steps per control period."""
        return round(1.0 / (self.clock.control_rate_hz * self.clock.physics_dt_s))

    @property
    def control_period_s(self) -> float:
        return self.ticks_per_control * self.clock.physics_dt_s


def decode(data: bytes | str, *, source: str = "<scenario>", base_dir: Optional[Path] = None) -> Scenario:
    """Decode and validate TOML text; raise :class:`ScenarioError` naming ``source`` and
    every problem found. A ``[[fault]]`` trace's ``file`` is read relative to ``base_dir``
    (default: the current folder) into its ``points_ms``."""
    known = _Known()
    found = _Problems()
    try:
        scenario = msgspec.toml.decode(data, type=Scenario)
    except msgspec.ValidationError as exc:
        raw = msgspec.toml.decode(data)
        scenario, known = _decode_parts(raw, found)
        if not found.items:  # (the parts decode where the whole does not: say what msgspec said)
            reason, path = _split(exc)
            found.add(_by_id(path, raw), reason)
    except msgspec.DecodeError as exc:
        raise ScenarioError(source, "(TOML syntax)", str(exc)) from None
    scenario = _metre_references(scenario, found)
    scenario = _read_traces(scenario, Path.cwd() if base_dir is None else base_dir, found)
    scenario = _resolve_law_file(scenario, Path.cwd() if base_dir is None else base_dir, found)
    _check(scenario, found, known)
    if found.items:
        raise ScenarioError.of(source, found.items)
    return scenario


def load(path: str | Path) -> Scenario:
    """Read, decode and validate one scenario file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(path), "(file)", exc.strerror or str(exc)) from None
    return decode(data, source=str(path), base_dir=path.parent)


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def uav_field(index: int, uav_id: object) -> str:
    """The path of the ``index``-th ``[[uav]]`` (0-based), by its id where it has one:
    ``$.uav[id=3]``, else ``$.uav[0] (the 1st [[uav]])``."""
    if isinstance(uav_id, int) and not isinstance(uav_id, bool):
        return f"$.uav[id={uav_id}]"
    return f"$.uav[{index}] (the {_ordinal(index + 1)} [[uav]])"


_UAV_PATH = re.compile(r"^\$\.uav\[(\d+)\]")


def _by_id(path: str, raw: object) -> str:
    """A msgspec path with its ``$.uav[k]`` named by that UAV's id in the ``raw`` TOML."""
    m = _UAV_PATH.match(path)
    if m is None:
        return path
    k = int(m.group(1))
    uavs = raw.get("uav") if isinstance(raw, dict) else None
    uav = uavs[k] if isinstance(uavs, list) and k < len(uavs) else None
    return uav_field(k, uav.get("id") if isinstance(uav, dict) else None) + path[m.end() :]


def _split(exc: msgspec.ValidationError, within: str = "") -> tuple[str, str]:
    """(reason, path) of a msgspec error: ``Expected `float`... - at `$.x[1]``` -> (..., ``$.x[1]``),
    the reason with a hint where one helps (:func:`_hinted`; ``within``: the path of the
    table that was decoded on its own, ``.uav[2]``)."""
    reason, _, path = str(exc).rpartition(" - at `")
    reason, path = (reason, path.rstrip("`")) if reason else (str(exc), "$")
    return _hinted(reason, "$" + within + path[1:]), path


_UNKNOWN_FIELD = re.compile(r"^Object contains unknown field `(.+)`$")
_BAD_VALUE = re.compile(r"^Invalid (?:enum )?value (.+)$")


def _hinted(reason: str, path: str) -> str:
    """``reason`` and what may have been meant: the nearest known field to an unknown one
    (``did you mean `position`?``), every value an enumerated field takes (a kind, a mode)."""
    _, values = _vocabulary()
    parts = [p for p in re.split(r"\[[^]]*\]|\.", path) if p and p != "$"]
    if (m := _UNKNOWN_FIELD.match(reason)) is not None:
        near = difflib.get_close_matches(m.group(1), _fields_at(tuple(parts)), n=1, cutoff=0.6)
        return reason + (f" (did you mean `{near[0]}`?)" if near else "")
    if (m := _BAD_VALUE.match(reason)) is not None:
        allowed = values.get(".".join(parts[-2:])) or (values.get(parts[-1]) if parts else None)
        if allowed:
            got = m.group(1).strip("'\"")
            near = difflib.get_close_matches(got, [str(v) for v in allowed], n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            return f"{reason}: one of {', '.join(repr(v) for v in allowed)}{hint}"
    return reason


def _fields_at(parts: tuple[str, ...]) -> tuple[str, ...]:
    """The field names of the table at ``parts`` (``("uav",)``: a ``[[uav]]``'s; a union's
    tables: all of theirs); every field name of a scenario where the path is not one."""
    here = [mi.type_info(Scenario)]
    for part in parts:
        nxt = []
        for t in _tables(here):
            nxt += [f.type for f in t.fields if f.encode_name == part]
        if not nxt:
            return _vocabulary()[0]
        here = nxt
    return tuple(sorted({f.encode_name for t in _tables(here) for f in t.fields})) or _vocabulary()[0]


def _tables(types: list) -> list:
    """The Struct types in ``types``, through lists, options and unions."""
    out = []
    for t in types:
        if isinstance(t, mi.StructType):
            out.append(t)
        elif isinstance(t, mi.UnionType):
            out += _tables(list(t.types))
        elif isinstance(t, (mi.ListType, mi.SetType, mi.FrozenSetType, mi.VarTupleType)):
            out += _tables([t.item_type])
        elif isinstance(t, mi.DictType):
            out += _tables([t.value_type])
    return out


@functools.cache
def _vocabulary() -> tuple[tuple[str, ...], dict[str, tuple]]:
    """Every field name of a scenario file, and the values each enumerated field takes:
    ``"offset.kind"`` -> a tagged union's tags, ``"tracking"`` -> a Literal's values."""
    names: set[str] = set()
    values: dict[str, list] = {}
    seen: set[tuple] = set()

    def walk(t: Any, name: str) -> None:
        if isinstance(t, mi.StructType):
            if t.tag_field is not None and name:
                values.setdefault(f"{name}.{t.tag_field}", []).append(t.tag)
            if (t.cls, name) in seen:
                return
            seen.add((t.cls, name))
            for f in t.fields:
                names.add(f.encode_name)
                walk(f.type, f.encode_name)
        elif isinstance(t, mi.UnionType):
            for member in t.types:
                walk(member, name)
        elif isinstance(t, (mi.ListType, mi.SetType, mi.FrozenSetType, mi.VarTupleType)):
            walk(t.item_type, name)
        elif isinstance(t, mi.TupleType):
            for member in t.item_types:
                walk(member, name)
        elif isinstance(t, mi.DictType):
            walk(t.value_type, name)
        elif isinstance(t, mi.LiteralType) and name:
            values.setdefault(name, []).extend(v for v in t.values if v not in values.get(name, []))

    walk(mi.type_info(Scenario), "")
    return tuple(sorted(names)), {k: tuple(dict.fromkeys(v)) for k, v in values.items()}


class _Known(NamedTuple):
    """What the parts that did not decode still say: the ids of ``[[uav]]`` tables and the
    (from, to) of ``[[edge]]`` tables that failed (so that an edge to one, or a fault on one,
    is no second error), and how many ``[[uav]]`` tables failed."""

    ids: frozenset[int] = frozenset()
    edges: frozenset[tuple[int, int]] = frozenset()
    uavs: int = 0


class _Problems:
    """The problems found, (field, reason) in the order found; one per field, and none about
    a field inside or around one already found not to be a finite number (a ``nan`` is
    not also "must be > 0")."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []
        self._not_finite: list[str] = []

    def add(self, field: str, reason: str) -> None:
        if any(f == field for f, _ in self.items) or any(_nested(field, n) for n in self._not_finite):
            return
        self.items.append((field, reason))

    def not_finite(self, field: str, value: object) -> None:
        self.add(field, f"must be a finite number, got {value}")
        self._not_finite.append(field)


def _nested(a: str, b: str) -> bool:
    """Whether one path is the other or inside it (``$.box.z`` and ``$.box.z[1]``)."""
    short, long = (a, b) if len(a) <= len(b) else (b, a)
    return long.startswith(short) and (len(long) == len(short) or long[len(short)] in ".[")


def _int(value: object) -> Optional[int]:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _decode_parts(raw: dict[str, Any], found: _Problems) -> tuple[Scenario, _Known]:
    """Each section and each list item of ``raw`` decoded on its own; the ones that fail
    added to ``found`` and left out (their defaults instead); the scenario of the rest."""
    fields = {f.encode_name: f for f in msgspec.structs.fields(Scenario)}
    for key in raw:
        if key not in fields:
            found.add("$", _hinted(f"Object contains unknown field `{key}`", "$"))
    values: dict[str, Any] = {"name": "", "uav": []}
    ids: set[int] = set()
    edges: set[tuple[int, int]] = set()
    failed_uavs = 0
    for key, info in fields.items():
        if key not in raw:
            if info.required:
                found.add("$", f"Object missing required field `{key}`")
            continue
        value = raw[key]
        if key in ("uav", "edge", "fault", "adversary") and isinstance(value, list):
            item_type = get_args(info.type)[0]
            items = []
            for k, item in enumerate(value):
                table = item if isinstance(item, dict) else {}
                label = uav_field(k, table.get("id")) if key == "uav" else f"$.{key}[{k}]"
                try:
                    items.append(msgspec.convert(item, item_type))
                except msgspec.ValidationError as exc:
                    reason, path = _split(exc, f".{key}[{k}]")
                    found.add(label + path[1:], reason)
                    if key == "uav":
                        failed_uavs += 1
                        if (uid := _int(table.get("id"))) is not None:
                            ids.add(uid)
                    elif key == "edge" and None not in (j := _int(table.get("from")), i := _int(table.get("to"))):
                        edges.add((j, i))  # type: ignore[arg-type]
            values[info.name] = items
            continue
        try:
            values[info.name] = msgspec.convert(value, info.type)
        except msgspec.ValidationError as exc:
            reason, path = _split(exc, f".{key}")
            found.add(f"$.{key}" + path[1:], reason)
    return Scenario(**values), _Known(frozenset(ids), frozenset(edges), failed_uavs)


def _metre_references(scenario: Scenario, found: _Problems) -> Scenario:
    """Every ``reference_m`` (beta in m) turned into its ``reference`` (p-bar, the transform
    (2) of the box); one outside the box, or beside a ``reference``, a problem."""
    from corral.transform import pbar_of

    if not any(u.reference_m is not None for u in scenario.uav):
        return scenario
    bounds = scenario.box.bounds
    uavs = []
    for k, u in enumerate(scenario.uav):
        if u.reference_m is None:
            uavs.append(u)
            continue
        field = uav_field(k, u.id)
        if u.reference is not None:
            found.add(f"{field}.reference_m", "give reference (p-bar) or reference_m (beta, m), not both")
        elif not all(isinstance(x, (int, float)) and math.isfinite(x) for x in u.reference_m):
            found.not_finite(f"{field}.reference_m", list(u.reference_m))
        elif any(b is not None and not b[0] < x < b[1] for x, b in zip(u.reference_m, bounds)):
            axis = next("xyz"[a] for a, (x, b) in enumerate(zip(u.reference_m, bounds)) if b and not b[0] < x < b[1])
            found.add(
                f"{field}.reference_m", f"must be strictly inside the box, {axis} is not (p-bar is infinite at a wall)"
            )
        else:
            pbar = tuple(pbar_of(float(x), b) for x, b in zip(u.reference_m, bounds))
            u = msgspec.structs.replace(u, reference=pbar, reference_m=None)
        uavs.append(u)
    return msgspec.structs.replace(scenario, uav=uavs)


def _read_traces(scenario: Scenario, base_dir: Path, found: _Problems) -> Scenario:
    """The scenario with every trace fault's ``file`` read into ``points_ms`` (one that
    cannot be: a problem in ``found``, and the fault as it was)."""
    faults = list(scenario.fault)
    for k, fault in enumerate(faults):
        if not isinstance(fault, TraceFault) or fault.file is None:
            continue
        field = f"$.fault[{k}].file"
        if fault.points_ms:
            found.add(field, "give either file or points_ms, not both")
            continue
        path = base_dir / fault.file
        try:
            points = parse_trace_csv(path.read_text())
        except OSError as exc:
            found.add(field, f"{path}: {exc.strerror or exc}")
            continue
        except ValueError as exc:
            found.add(field, f"{path}: {exc}")
            continue
        faults[k] = msgspec.structs.replace(fault, file=None, points_ms=points)
    return msgspec.structs.replace(scenario, fault=faults) if faults != list(scenario.fault) else scenario


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def law_parts(law: str) -> Optional[tuple[str, str]]:
    """``MODULE:CLASS`` or ``PATH.py:CLASS`` as (module or path, class); None for a name
    without a colon (a built-in law or an entry point's name)."""
    if ":" not in law:
        return None
    module, _, name = law.rpartition(":")
    return module, name


def law_problem(law: str) -> Optional[str]:
    """Why ``[control] law`` is not a law's name (None: it is one; whether it imports is
    the loader's, corral.laws.load)."""
    parts = law_parts(law)
    if parts is None:
        if law in BUILTIN_LAWS or _IDENTIFIER.fullmatch(law.replace("-", "_")):
            return None
        forms = f"{' or '.join(BUILTIN_LAWS)}, MODULE:CLASS, PATH.py:CLASS or a corral.laws entry point"
        return f"must be {forms}, got {law!r}"
    module, name = parts
    if not _IDENTIFIER.fullmatch(name):
        return f"{law!r}: {name!r} is not a class name"
    if module.endswith(".py"):
        return None if Path(module).is_file() else f"{law!r}: no file {module}"
    if not all(_IDENTIFIER.fullmatch(part) for part in module.split(".")):
        return f"{law!r}: {module!r} is not a module name"
    return None


def resolved_law(law: str, base_dir: Path) -> str:
    """``law`` as a scenario of the folder ``base_dir`` names it: ``MODULE:CLASS`` where
    ``MODULE.py`` is in that folder, and ``PATH.py:CLASS`` relative to it, become
    ``/abs/PATH.py:CLASS`` (so every process that reads the scenario, in any folder, imports
    the same file); any other as it is."""
    parts = law_parts(law)
    if parts is None:
        return law
    module, name = parts
    if not (module.endswith(".py") or all(_IDENTIFIER.fullmatch(p) for p in module.split("."))):
        return law  # (law_problem says why)
    candidate = base_dir / module if module.endswith(".py") else base_dir / (module.replace(".", "/") + ".py")
    if not candidate.is_file():
        return law  # an installed module (or, for a path, law_problem's "no file")
    return f"{candidate.resolve()}:{name}"


def _resolve_law_file(scenario: Scenario, base_dir: Path, found: _Problems) -> Scenario:
    """The scenario with a law of its own folder named by its absolute path (:func:`resolved_law`)."""
    law = resolved_law(scenario.control.law, base_dir)
    if law == scenario.control.law:
        return scenario
    return msgspec.structs.replace(scenario, control=msgspec.structs.replace(scenario.control, law=law))


def with_faults(scenario: Scenario, faults: list[EdgeFault], seed: Optional[int] = None) -> Scenario:
    """The scenario with ``faults`` after its own, and ``seed`` if given (the command line's);
    raises :class:`ScenarioError` (source "command line") if a fault names no edge of it."""
    out = msgspec.structs.replace(
        scenario, fault=[*scenario.fault, *faults], fault_seed=scenario.fault_seed if seed is None else seed
    )
    bad = first_problem(faults, {(e.from_, e.to) for e in scenario.edge})
    if bad is not None:
        k, field, reason = bad
        raise ScenarioError("command line", f"fault {k} ({field})", reason)
    return out


def to_toml(scenario: Scenario) -> str:
    """The scenario as a TOML file that :func:`decode` reads back equal (no comments)."""
    import tomli_w

    def strip(value: object) -> object:  # TOML has no null: an absent field is its default
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if v is not None}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return tomli_w.dumps(strip(msgspec.to_builtins(scenario)))


def _finite(value: object, field: str, found: _Problems) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        found.not_finite(field, value)
    if isinstance(value, (tuple, list)):
        for k, item in enumerate(value):
            _finite(item, f"{field}[{k}]", found)
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            encoded = value.__struct_encode_fields__[value.__struct_fields__.index(name)]
            _finite(getattr(value, name), f"{field}.{encoded}", found)


def _positive(value: float, field: str, found: _Problems) -> None:
    if not value > 0.0:
        found.add(field, f"must be > 0, got {value}")


def check(scenario: Scenario, *, source: str = "<scenario>") -> None:
    """Check what the types cannot, section by section; raise :class:`ScenarioError` naming
    ``source`` and every problem, each with its field. (Messages on the wire have checks of
    their own: :mod:`corral.validate`.)"""
    found = _Problems()
    _check(scenario, found, _Known())
    if found.items:
        raise ScenarioError.of(source, found.items)


def _check(scenario: Scenario, found: _Problems, known: _Known) -> None:
    """Every section's checks into ``found``; ``known``: what the parts that did not decode say."""
    for name in scenario.__struct_fields__:
        if name != "uav":
            _finite(getattr(scenario, name), f"$.{name}", found)
    for k, u in enumerate(scenario.uav):
        _finite(u, uav_field(k, u.id), found)
    _positive(scenario.duration_s, "$.duration_s", found)
    for section in (_check_clock, _check_control, _check_failsafe, _check_vehicle, _check_box):
        section(scenario, found)
    ids = _check_uavs(scenario, found, known)
    pairs = _check_edges(scenario, ids | known.ids, found)
    edges = set(pairs) | known.edges
    for k, fault in enumerate(scenario.fault):
        bad = problem(fault, edges)
        if bad is not None:
            field, reason = bad
            found.add(f"$.fault[{k}]" + ("" if field == "$" else f".{field}"), reason)
    _check_resilience(scenario, ids | known.ids, found)


def _check_resilience(s: Scenario, ids: set[int], found: _Problems) -> None:
    """``[resilience]`` and every ``[[adversary]]``: f >= 0; a known UAV, once; the field its
    kind needs (and no other kind's); times and sizes not negative."""
    if s.resilience.f < 0:
        found.add("$.resilience.f", f"must be an integer >= 0, got {s.resilience.f}")
    seen: set[int] = set()
    for k, adv in enumerate(s.adversary):
        field = f"$.adversary[{k}]"
        if adv.id in seen:
            found.add(f"{field}.id", f"UAV {adv.id} has an [[adversary]] already")
        seen.add(adv.id)
        for name, reason in adversary_problems(adv, ids):
            found.add(f"{field}.{name}", reason)
    if ids and ids <= seen:
        found.add("$.adversary", "every UAV lies: no normal UAV is left to agree")


def adversary_problems(adv: Adversary, ids: set[int]) -> list[tuple[str, str]]:
    """What is wrong with one adversary, as (its field, the reason): a known UAV; the field
    its kind needs (and no other kind's), finite; times and sizes not negative. The scenario
    loader and a live ``Lie`` edit (corral.config) both ask this."""
    found: list[tuple[str, str]] = []
    if adv.id not in ids:
        found.append(("id", f"unknown UAV id {adv.id}"))
    if not (math.isfinite(adv.start_s) and adv.start_s >= 0.0):
        found.append(("start_s", f"must be a finite number >= 0, got {adv.start_s}"))
    need = ADVERSARY_NEEDS.get(adv.kind)
    for kind, name in ADVERSARY_NEEDS.items():
        value = getattr(adv, name)
        if kind == adv.kind and value is None:
            found.append((name, f"a {adv.kind!r} adversary needs {name}"))
        elif kind != adv.kind and value is not None:
            found.append((name, f"a {adv.kind!r} adversary has no {name} (a {kind!r} one has)"))
        elif value is not None and not all(map(math.isfinite, value if isinstance(value, tuple) else (value,))):
            found.append((name, f"must be finite, got {value}"))
    if need == "sigma_m" and adv.sigma_m is not None and not adv.sigma_m > 0.0:
        found.append(("sigma_m", f"must be > 0, got {adv.sigma_m}"))
    return found


def _check_clock(s: Scenario, found: _Problems) -> None:
    """``[clock]``: positive rates, a whole number of physics steps per control period."""
    _positive(s.clock.physics_dt_s, "$.clock.physics_dt_s", found)
    _positive(s.clock.control_rate_hz, "$.clock.control_rate_hz", found)
    if not 0 <= s.clock.share_delay_ticks <= MAX_SHARE_DELAY_TICKS:
        found.add("$.clock.share_delay_ticks", f"must be 0 to {MAX_SHARE_DELAY_TICKS}, got {s.clock.share_delay_ticks}")
    if not (s.clock.physics_dt_s > 0.0 and s.clock.control_rate_hz > 0.0):
        return
    ratio = 1.0 / (s.clock.control_rate_hz * s.clock.physics_dt_s)
    if not math.isfinite(ratio) or round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        found.add(
            "$.clock.control_rate_hz", f"the control period must be a whole number of physics steps (got {ratio:.4g})"
        )


def _check_control(s: Scenario, found: _Problems) -> None:
    """``[gains]`` and ``[control]``."""
    for name in s.gains.__struct_fields__:
        _positive(getattr(s.gains, name), f"$.gains.{name}", found)
    for name in ("command_filter_hz", "attitude_gain_period_max", "alpha_z_min_g"):
        _positive(getattr(s.control, name), f"$.control.{name}", found)
    c = s.control
    if c.dead_band_m < 0.0:
        found.add("$.control.dead_band_m", f"must be >= 0, got {c.dead_band_m}")
    if not c.alpha_z_min_g < 1.0:
        found.add("$.control.alpha_z_min_g", "must be < 1 (a fraction of g)")
    if not 0.0 < c.envelope_fraction <= 1.0:
        found.add("$.control.envelope_fraction", f"must be in (0, 1], got {c.envelope_fraction}")
    if not 0.0 < c.max_tilt_deg < 90.0:
        found.add("$.control.max_tilt_deg", f"must be in (0, 90), got {c.max_tilt_deg}")
    if (why := law_problem(c.law)) is not None:
        found.add("$.control.law", why)


def _check_failsafe(s: Scenario, found: _Problems) -> None:
    """``[failsafe]``: positive times, in the ladder's order."""
    f = s.failsafe
    for name in ("fresh_s", "hold_position_s", "land_speed_m_s", "torque_age_s", "max_age_s", "reference_horizon_s"):
        _positive(getattr(f, name), f"$.failsafe.{name}", found)
    if not f.fresh_s <= f.hold_position_s:
        found.add("$.failsafe.hold_position_s", f"must be >= fresh_s ({f.fresh_s}), got {f.hold_position_s}")
    if f.land_s != 0.0 and not f.land_s >= f.hold_position_s:
        found.add("$.failsafe.land_s", f"must be 0 (never) or >= hold_position_s, got {f.land_s}")
    if f.land_s != 0.0 and s.control.tracking == "onboard" and not f.land_s >= f.reference_horizon_s:
        found.add("$.failsafe.land_s", f"must be 0 (never) or >= reference_horizon_s, got {f.land_s}")


def _check_vehicle(s: Scenario, found: _Problems) -> None:
    """``[vehicle]``: what is given is positive."""
    v = s.vehicle
    for name in ("mass_kg", "arm_m", "max_thrust_per_motor_n", "yaw_torque_per_thrust_m"):
        if getattr(v, name) is not None:
            _positive(getattr(v, name), f"$.vehicle.{name}", found)
    if v.inertia_kg_m2 is not None:
        for k, value in enumerate(v.inertia_kg_m2):
            _positive(value, f"$.vehicle.inertia_kg_m2[{k}]", found)


def _valid_interval(interval: Optional[Interval]) -> bool:
    return interval is not None and all(math.isfinite(x) for x in interval) and interval[0] < interval[1]


def _check_box(s: Scenario, found: _Problems) -> None:
    """``[box]``: lower < upper on every bounded axis."""
    for axis in AXES:
        interval = getattr(s.box, axis)
        if interval is not None and not interval[0] < interval[1]:
            found.add(f"$.box.{axis}", f"lower must be < upper, got {list(interval)}")


def _check_uavs(s: Scenario, found: _Problems, known: _Known) -> set[int]:
    """Every ``[[uav]]``: ids, gains, offsets, and the initial beta inside the box (on the
    axes whose interval is valid: a bad box is one problem, not one per UAV); returns the ids."""
    if not s.uav and not known.uavs:
        found.add("$.uav", "a scenario needs at least one [[uav]]")
    seen: dict[int, int] = {}
    for k, u in enumerate(s.uav):
        field = uav_field(k, u.id)
        if u.id < 0:  # (an id is part of Zenoh keys and the command line: 0, 1, 2, ...)
            found.add(f"{field}.id", f"must be an integer >= 0, got {u.id}")
        if u.id in seen:
            found.add(
                f"{field}.id",
                f"duplicate id {u.id}: the {_ordinal(k + 1)} [[uav]] has it, and the {_ordinal(seen[u.id] + 1)} too",
            )
        else:
            seen[u.id] = k
        if u.gains is not None:
            for name in u.gains.__struct_fields__:
                if (value := getattr(u.gains, name)) is not None:
                    _positive(value, f"{field}.gains.{name}", found)
        if isinstance(u.offset, CircleOffset):
            _positive(u.offset.radius, f"{field}.offset.radius", found)
        delta = offset_at(u.offset, 0.0).value
        for a, axis in enumerate(AXES):
            interval = s.box.axis(a)
            beta = u.position[a] - delta[a]
            if _valid_interval(interval) and not interval[0] < beta < interval[1]:  # type: ignore[index]
                found.add(
                    f"{field}.position",
                    f"initial beta_{axis} = position - offset = {beta:.6g} m is outside the box "
                    f"({interval[0]}, {interval[1]}) (Assumption 1)",  # type: ignore[index]
                )
    return set(seen)


def _check_edges(s: Scenario, ids: set[int], found: _Problems) -> dict[tuple[int, int], int]:
    """Every ``[[edge]]``: known ends, no self loop or duplicate; returns (from, to) -> index."""
    pairs: dict[tuple[int, int], int] = {}
    for k, e in enumerate(s.edge):
        field = f"$.edge[{k}]"
        for end, value in (("from", e.from_), ("to", e.to)):
            if value not in ids:
                found.add(f"{field}.{end}", f"unknown UAV id {value}")
        if e.from_ == e.to:
            found.add(field, f"self loop on UAV {e.to}")
        _positive(e.weight, f"{field}.weight", found)
        if (e.from_, e.to) in pairs:
            found.add(field, f"duplicate edge {e.from_} -> {e.to} (also $.edge[{pairs[e.from_, e.to]}])")
        else:
            pairs[e.from_, e.to] = k
    return pairs

"""Scenario files (``topologies/*.toml``): the Structs they decode into, and validation.

A scenario is decoded straight into these Structs with unknown fields forbidden, so a
typo fails at load with the field's path; :func:`validate` then checks what types cannot
(duplicate ids, edges to unknown UAVs, positive gains, a box with lower < upper, an
initial beta inside the box, finite numbers). Every failure is a :class:`ScenarioError`
that names the file and the field. The format is documented in ``topologies/README.md``.

Pure: no I/O beyond reading the file in :func:`load`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal, Optional

import msgspec

from corral.edge_faults import EdgeFault, TraceFault, first_problem, parse_trace_csv
from corral.offsets import CircleOffset, Offset, offset_at

Vec3 = tuple[float, float, float]
Interval = tuple[float, float]
AXES = ("x", "y", "z")


class ScenarioError(ValueError):
    """A scenario that cannot be flown; the message names the file and the field."""

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field, reason
        super().__init__(f"{source}: {field}: {reason}")


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


class Clock(_Strict):
    """Rates. The control period must be a whole number of physics steps.

    100 Hz is the rate of an offboard Crazyflie position loop; with the attitude gain
    bounded by (K + lambda_gamma) h <= 0.5 the law is stable there (the paper's unbounded K
    diverges even at 250 Hz: docs/theory.md#attitude-gain-bound). 2 ms is MuJoCo's default step."""

    physics_dt_s: float = 0.002  # MuJoCo / ideal-model integration step, s
    control_rate_hz: float = 100.0  # rate of states, shares and commands, Hz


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
    # prediction buys). Lockstep has no delay to predict over.
    delay_prediction: Literal["on", "off"] = "on"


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
    edge: list[Edge] = []
    fault: list[EdgeFault] = []  # edge faults (corral.edge_faults), as [[fault]] tables
    fault_seed: int = 0  # keys the faults' random draws: same seed, same run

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
    """Decode and validate TOML text; raise :class:`ScenarioError` naming ``source``.
    A ``[[fault]]`` trace's ``file`` is read relative to ``base_dir`` (default: the
    current folder) into its ``points_ms``."""
    try:
        scenario = msgspec.toml.decode(data, type=Scenario)
    except msgspec.ValidationError as exc:
        reason, _, path = str(exc).rpartition(" - at `")
        if not reason:
            raise ScenarioError(source, "$", str(exc)) from None
        raise ScenarioError(source, path.rstrip("`"), reason) from None
    except msgspec.DecodeError as exc:
        raise ScenarioError(source, "(TOML syntax)", str(exc)) from None
    scenario = _read_traces(scenario, source, Path.cwd() if base_dir is None else base_dir)
    check(scenario, source=source)
    return scenario


def load(path: str | Path) -> Scenario:
    """Read, decode and validate one scenario file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(str(path), "(file)", exc.strerror or str(exc)) from None
    return decode(data, source=str(path), base_dir=path.parent)


def _read_traces(scenario: Scenario, source: str, base_dir: Path) -> Scenario:
    """The scenario with every trace fault's ``file`` read into ``points_ms``."""
    faults = list(scenario.fault)
    for k, fault in enumerate(faults):
        if not isinstance(fault, TraceFault) or fault.file is None:
            continue
        field = f"$.fault[{k}].file"
        if fault.points_ms:
            raise ScenarioError(source, field, "give either file or points_ms, not both")
        path = base_dir / fault.file
        try:
            points = parse_trace_csv(path.read_text())
        except OSError as exc:
            raise ScenarioError(source, field, f"{path}: {exc.strerror or exc}") from None
        except ValueError as exc:
            raise ScenarioError(source, field, f"{path}: {exc}") from None
        faults[k] = msgspec.structs.replace(fault, file=None, points_ms=points)
    return msgspec.structs.replace(scenario, fault=faults) if faults != list(scenario.fault) else scenario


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


def _finite(value: object, field: str, source: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(source, field, f"must be a finite number, got {value}")
    if isinstance(value, (tuple, list)):
        for k, item in enumerate(value):
            _finite(item, f"{field}[{k}]", source)
    elif isinstance(value, msgspec.Struct):
        for name in value.__struct_fields__:
            encoded = value.__struct_encode_fields__[value.__struct_fields__.index(name)]
            _finite(getattr(value, name), f"{field}.{encoded}", source)


def _positive(value: float, field: str, source: str) -> None:
    if not value > 0.0:
        raise ScenarioError(source, field, f"must be > 0, got {value}")


def check(scenario: Scenario, *, source: str = "<scenario>") -> None:
    """Check what the types cannot, section by section; raise :class:`ScenarioError` at the
    first problem, naming ``source`` and the field. (Messages on the wire have checks of
    their own: :mod:`corral.validate`.)"""
    _finite(scenario, "$", source)
    _positive(scenario.duration_s, "$.duration_s", source)
    for section in (_check_clock, _check_control, _check_failsafe, _check_vehicle, _check_box):
        section(scenario, source)
    ids = _check_uavs(scenario, source)
    pairs = _check_edges(scenario, ids, source)
    bad = first_problem(scenario.fault, set(pairs))
    if bad is not None:
        k, field, reason = bad
        raise ScenarioError(source, f"$.fault[{k}]" + ("" if field == "$" else f".{field}"), reason)


def _check_clock(s: Scenario, source: str) -> None:
    """``[clock]``: positive rates, a whole number of physics steps per control period."""
    _positive(s.clock.physics_dt_s, "$.clock.physics_dt_s", source)
    _positive(s.clock.control_rate_hz, "$.clock.control_rate_hz", source)
    ratio = 1.0 / (s.clock.control_rate_hz * s.clock.physics_dt_s)
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ScenarioError(
            source,
            "$.clock.control_rate_hz",
            f"the control period must be a whole number of physics steps (got {ratio:.4g})",
        )


def _check_control(s: Scenario, source: str) -> None:
    """``[gains]`` and ``[control]``."""
    for name in s.gains.__struct_fields__:
        _positive(getattr(s.gains, name), f"$.gains.{name}", source)
    for name, value in (
        (n, getattr(s.control, n)) for n in ("command_filter_hz", "attitude_gain_period_max", "alpha_z_min_g")
    ):
        _positive(value, f"$.control.{name}", source)
    if s.control.dead_band_m < 0.0:
        raise ScenarioError(source, "$.control.dead_band_m", f"must be >= 0, got {s.control.dead_band_m}")
    if not s.control.alpha_z_min_g < 1.0:
        raise ScenarioError(source, "$.control.alpha_z_min_g", "must be < 1 (a fraction of g)")
    if not 0.0 < s.control.envelope_fraction <= 1.0:
        raise ScenarioError(
            source, "$.control.envelope_fraction", f"must be in (0, 1], got {s.control.envelope_fraction}"
        )
    if not 0.0 < s.control.max_tilt_deg < 90.0:
        raise ScenarioError(source, "$.control.max_tilt_deg", f"must be in (0, 90), got {s.control.max_tilt_deg}")


def _check_failsafe(s: Scenario, source: str) -> None:
    """``[failsafe]``: positive times, in the ladder's order."""
    f = s.failsafe
    for name in ("fresh_s", "hold_position_s", "land_speed_m_s", "torque_age_s", "max_age_s"):
        _positive(getattr(f, name), f"$.failsafe.{name}", source)
    if not f.fresh_s <= f.hold_position_s:
        raise ScenarioError(
            source, "$.failsafe.hold_position_s", f"must be >= fresh_s ({f.fresh_s}), got {f.hold_position_s}"
        )
    if f.land_s != 0.0 and not f.land_s >= f.hold_position_s:
        raise ScenarioError(source, "$.failsafe.land_s", f"must be 0 (never) or >= hold_position_s, got {f.land_s}")


def _check_vehicle(s: Scenario, source: str) -> None:
    """``[vehicle]``: what is given is positive."""
    v = s.vehicle
    for name in ("mass_kg", "arm_m", "max_thrust_per_motor_n", "yaw_torque_per_thrust_m"):
        if getattr(v, name) is not None:
            _positive(getattr(v, name), f"$.vehicle.{name}", source)
    if v.inertia_kg_m2 is not None:
        for k, value in enumerate(v.inertia_kg_m2):
            _positive(value, f"$.vehicle.inertia_kg_m2[{k}]", source)


def _check_box(s: Scenario, source: str) -> None:
    """``[box]``: lower < upper on every bounded axis."""
    for axis in AXES:
        interval = getattr(s.box, axis)
        if interval is not None and not interval[0] < interval[1]:
            raise ScenarioError(source, f"$.box.{axis}", f"lower must be < upper, got {list(interval)}")


def _check_uavs(s: Scenario, source: str) -> dict[int, int]:
    """Every ``[[uav]]``: ids, gains, offsets, and the initial beta inside the box; returns id -> index."""
    if not s.uav:
        raise ScenarioError(source, "$.uav", "a scenario needs at least one [[uav]]")
    seen: dict[int, int] = {}
    for k, u in enumerate(s.uav):
        field = f"$.uav[{k}]"
        if u.id < 0:  # (an id is part of Zenoh keys and the command line: 0, 1, 2, ...)
            raise ScenarioError(source, f"{field}.id", f"must be an integer >= 0, got {u.id}")
        if u.id in seen:
            raise ScenarioError(source, f"{field}.id", f"duplicate id {u.id} (also $.uav[{seen[u.id]}])")
        seen[u.id] = k
        if u.gains is not None:
            for name in u.gains.__struct_fields__:
                if (value := getattr(u.gains, name)) is not None:
                    _positive(value, f"{field}.gains.{name}", source)
        if isinstance(u.offset, CircleOffset):
            _positive(u.offset.radius, f"{field}.offset.radius", source)
        delta = offset_at(u.offset, 0.0).value
        for a, axis in enumerate(AXES):
            interval = s.box.axis(a)
            beta = u.position[a] - delta[a]
            if interval is not None and not interval[0] < beta < interval[1]:
                raise ScenarioError(
                    source,
                    f"{field}.position",
                    f"initial beta_{axis} = position - offset = {beta:.6g} m is outside the box "
                    f"({interval[0]}, {interval[1]}) (Assumption 1)",
                )
    return seen


def _check_edges(s: Scenario, ids: dict[int, int], source: str) -> dict[tuple[int, int], int]:
    """Every ``[[edge]]``: known ends, no self loop or duplicate; returns (from, to) -> index."""
    for k, e in enumerate(s.edge):
        field = f"$.edge[{k}]"
        for end, value in (("from", e.from_), ("to", e.to)):
            if value not in ids:
                raise ScenarioError(source, f"{field}.{end}", f"unknown UAV id {value}")
        if e.from_ == e.to:
            raise ScenarioError(source, field, f"self loop on UAV {e.to}")
        _positive(e.weight, f"{field}.weight", source)
    pairs: dict[tuple[int, int], int] = {}
    for k, e in enumerate(s.edge):
        if (e.from_, e.to) in pairs:
            raise ScenarioError(
                source, f"$.edge[{k}]", f"duplicate edge {e.from_} -> {e.to} (also $.edge[{pairs[e.from_, e.to]}])"
            )
        pairs[e.from_, e.to] = k
    return pairs

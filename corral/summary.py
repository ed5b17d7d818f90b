"""The summary of a run, as ``corral sim`` and ``corral up`` write it (``--summary``).

One Struct for both runners; a field that does not apply to a runner is left UNSET and
omitted from the JSON, so a ``corral sim`` summary holds no process counts and a
``corral up`` summary no recording count. The plant process
writes its part (:class:`PlantPart`) for the supervisor to merge. Fields are documented in
docs/commands.md ("The summary"). Pure: no I/O.
"""

from __future__ import annotations

from typing import Any, Optional, TypeVar, Union

import msgspec
from msgspec import UNSET, UnsetType

from corral.metrics import CONSENSUS_SPREAD_M, SwarmMetrics

Vec3 = tuple[float, float, float]
T = TypeVar("T")
Maybe = Union[T, UnsetType]  # a field that a runner may leave out


class UavResult(msgspec.Struct):
    final_position_m: Vec3  # world frame, m
    final_beta_m: Vec3  # p - Delta under the adopted offsets, m
    final_yaw_rad: float
    missing_shares: Maybe[int] = UNSET  # in-neighbour shares not there when needed (sim)
    max_tilt_deg: float = 0.0  # largest angle of the body z axis from the vertical, deg
    flipped: bool = False  # the tilt passed 90 deg at some tick
    flipped_at_s: Optional[float] = None  # when it first did, simulation time, s
    # the box's "floor" or "ceiling" where beta came to rest (corral.metrics.CONTACT_M, CONTACT_S),
    # having started away from it, and since when, s; None: never
    ground_contact: Optional[str] = None
    ground_contact_at_s: Optional[float] = None
    max_body_rate_rad_s: float = 0.0  # largest |angular velocity|, body frame, rad/s
    max_thrust_fraction: float = 0.0  # largest commanded thrust / the motors' total
    saturated_ticks: int = 0  # ticks whose command hit a bound (thrust, tilt, alpha_z >= 0.2 g)
    governor_active_s: float = 0.0  # simulated time the governor shaped the demand, s
    # up, realtime: this UAV's own control latency (its state out -> its command back at the
    # plant, us) and the ticks the plant flew it on the failsafe (its command stale or none)
    control_latency_us: Maybe[Latency] = UNSET
    failsafe_ticks: Maybe[int] = UNSET
    # up, realtime: the ticks flown on each step of the vehicle's watchdog (corral.watchdog:
    # fly, onboard, hold-setpoint, hold-position, land, waiting; steps never taken left out),
    # and the age of the state its commands answered when flown (the median of the last 15) at the end, s
    watchdog_ticks: Maybe[dict[str, int]] = UNSET
    command_delay_s: Maybe[float] = UNSET
    # W-MSR ([resilience] f >= 1, corral.agents.msr): the values this UAV's agent left out of (3),
    # per in-neighbour (one per axis x, y, z, yaw and tick); a liar (an [[adversary]], a live lie):
    # the shares it lied in (corral up: its agent's last process's)
    trimmed_from: Maybe[dict[str, int]] = UNSET
    lies: Maybe[int] = UNSET
    # the ticks this UAV's law failed (it raised, or its command was refused: corral.messages.LawFault),
    # each flown on the vehicle's failsafe, and the first: "from 2.00 s: ZeroDivisionError: ..."
    law_faults: Maybe[int] = UNSET
    law_fault: Maybe[str] = UNSET


class Latency(msgspec.Struct):
    """Realtime control latency: state published -> its command back at the plant, us."""

    p50: Optional[float]
    p99: Optional[float]
    n: int


class Outcome(msgspec.Struct):
    """What the metrics say at the end of a run (:class:`corral.metrics.SwarmMetrics`)."""

    final_spread_m: float
    final_yaw_spread_rad: float
    final_consensus_beta_m: Vec3
    time_to_consensus_s: Optional[float]
    min_margin_m: Optional[float]
    violations: int

    @classmethod
    def of(cls, metrics: SwarmMetrics) -> Outcome:
        return cls(
            metrics.final_spread_m,
            metrics.final_yaw_spread_rad,
            metrics.final_mean_beta_m,
            metrics.time_to_consensus_s,
            metrics.min_margin_m,
            metrics.violations,
        )


class Normals(msgspec.Struct):
    """With ``[resilience] f >= 1`` or an ``[[adversary]]``: the normal agents (those that do
    not lie) and what W-MSR's theorem is about (docs/theory.md#resilient-consensus): whether
    they agree, where, and whether that point lies inside their initial range, per axis, of
    the consensus variable: the references' beta_d(0) = the inverse transform of p-bar_d(0)
    (the transform is monotone per axis, so its range is p-bar_d(0)'s)."""

    f: int
    adversaries: list[str]  # "UAV 7: constant from 0 s", one each
    normal_ids: list[int]
    final_spread_m: float  # the normals' spread at the end, m (corral.metrics.spread)
    consensus_beta_m: Vec3  # their mean beta at the end, m
    time_to_consensus_s: Optional[float]  # their spread below 5 cm from then on; None: not at the end
    initial_range_m: list[tuple[float, float]]  # per axis x, y, z: min and max of their beta_d(0), m
    inside_initial_range: list[bool]  # per axis: the consensus point within it
    initial_range_margin_m: list[float]  # per axis: distance inside its nearer end (negative: outside), m
    trimmed_values: Optional[int] = None  # values the normals' agents left out, summed (None: not known)

    @property
    def inside(self) -> bool:
        return all(self.inside_initial_range)


def normals_of(scenario: Any, metrics: SwarmMetrics, trimmed_values: Optional[int] = None) -> Optional[Normals]:
    """The :class:`Normals` of a run of ``scenario`` (None: f = 0 and no adversary), from the
    metrics that kept the normals apart (:func:`normal_indices`)."""
    indices = normal_indices(scenario)
    if indices is None:
        return None
    from corral.theory.prediction import initial_range_beta

    ids = [scenario.ids[k] for k in indices]
    ranges = initial_range_beta(scenario, ids)
    point = metrics.normals_mean_beta_m
    margins = [min(point[k] - lo, hi - point[k]) for k, (lo, hi) in enumerate(ranges)]
    time = metrics.normals_settled_since_s if metrics.normals_spread_m < CONSENSUS_SPREAD_M else None
    return Normals(
        f=scenario.resilience.f,
        adversaries=[f"UAV {a.id}: {a.kind} from {a.start_s:g} s" for a in scenario.adversary],
        normal_ids=ids,
        final_spread_m=metrics.normals_spread_m,
        consensus_beta_m=point,
        time_to_consensus_s=time,
        initial_range_m=ranges,
        inside_initial_range=[m >= 0.0 for m in margins],
        initial_range_margin_m=margins,
        trimmed_values=trimmed_values,
    )


def with_liars(scenario: Any, liars: Any) -> Any:
    """``scenario`` with every UAV that lied during the run as an adversary: its own
    ``[[adversary]]`` and those of live lies (``corral fault lie``: the configurations'
    ``adversaries``, the first of each UAV), so that the normals are those that never lied."""
    known = {a.id for a in scenario.adversary}
    extra = [a for a in liars if a.id not in known]
    if not extra:
        return scenario
    return msgspec.structs.replace(scenario, adversary=[*scenario.adversary, *extra])


def normal_indices(scenario: Any) -> Optional[list[int]]:
    """The scenario-order indices of the UAVs whose agents do not lie, where the run keeps
    them apart (``[resilience] f >= 1`` or an ``[[adversary]]``); None otherwise."""
    if not scenario.adversary and scenario.resilience.f == 0:
        return None
    liars = {a.id for a in scenario.adversary}
    return [k for k, i in enumerate(scenario.ids) if i not in liars]


class PlantPart(msgspec.Struct, omit_defaults=True):  # control_latency_us realtime only
    """The plant process's part of a ``corral up`` summary (``plant.json`` in the run dir)."""

    sim_time_s: float
    wall_time_s: float
    real_time_factor: Optional[float]
    config_version: int
    outcome: Outcome
    uav: dict[str, UavResult]
    counts: dict[str, Any]
    control_latency_us: Optional[Latency] = None  # realtime only
    normals: Optional[Normals] = None  # with W-MSR or an adversary (the agents' trimming: the supervisor's)


class ShardPart(msgspec.Struct, frozen=True):
    """A plant shard's part of a ``corral up --plant-shards`` summary (``plant-shard-<k>.json``):
    what its clock knows of its UAVs (law faults, the vehicle's own loops) and its counts; the
    lead's ``plant.json`` has the rest, for every UAV."""

    shard: int
    uav: dict[str, dict[str, Any]]  # id -> fields of its UavResult
    counts: dict[str, Any]


class Restart(msgspec.Struct):
    """A child that ``corral up`` started again (:mod:`corral.faults.processes`)."""

    process: str  # as alive tokens spell it: "agent/3", "router/0"
    at_s: float  # when the new process started: wall time since corral up started, s
    why: str  # how the old one ended: "killed by signal 9 (injected: kill)", "exit code 1", "requested"
    old_pid: int
    pid: Optional[int]  # the new process (None: it could not be started)
    backoff_s: float = 0.0  # how long the supervisor waited after the death, s


class InjectedFault(msgspec.Struct):
    """A process fault injected on request (``corral fault``, the dashboard)."""

    action: str  # kill, stop, cont, restart
    process: str  # "agent/3", "router/0", ...
    at_s: float  # wall time since corral up started, s
    pid: int  # the process the signal went to
    for_s: Optional[float] = None  # a stop's length when the supervisor times it, s


class RunSummary(msgspec.Struct):
    """A whole run. Fields left UNSET are those of the other runner (or of a plant that did
    not report); they are omitted from the JSON, while a None is written as null."""

    scenario: str
    runner: str  # "sim" or "up"
    plant: str  # "mujoco" or "ideal"
    clock: str  # "lockstep" or "realtime"
    n_uav: int
    predicted_consensus_beta_m: Optional[list[float]]  # corral.theory.prediction, m (None: no point predicted)
    sim_time_s: Maybe[float] = UNSET
    wall_time_s: Maybe[float] = UNSET  # the loop's, s
    real_time_factor: Maybe[Optional[float]] = UNSET
    # why no consensus can come: the graph in force at the end has no directed spanning tree
    # (corral.graph.no_spanning_tree_reason); UNSET where it has one
    no_consensus_because: Maybe[str] = UNSET
    control_rate_hz: Maybe[float] = UNSET  # sim
    physics_dt_s: Maybe[float] = UNSET  # sim
    final_spread_m: Maybe[float] = UNSET
    final_yaw_spread_rad: Maybe[float] = UNSET
    final_consensus_beta_m: Maybe[Vec3] = UNSET
    time_to_consensus_s: Maybe[Optional[float]] = UNSET  # None: never
    min_margin_m: Maybe[Optional[float]] = UNSET  # None: no bounded axis
    violations: Maybe[int] = UNSET
    uav: dict[str, UavResult] = {}
    recording: Maybe[str] = UNSET  # sim --record
    recorded_messages: Maybe[int] = UNSET
    swarm: Maybe[str] = UNSET  # up
    command_wall_time_s: Maybe[float] = UNSET  # up: the whole command, start-up included
    control_latency_us: Maybe[Latency] = UNSET  # up, realtime
    config_version: Maybe[int] = UNSET  # up: the version in force at the end
    processes: Maybe[dict[str, Any]] = UNSET  # up: every process's message counts
    failures: Maybe[list[str]] = UNSET  # up: what went wrong, empty when nothing did
    restarts: Maybe[list[Restart]] = UNSET  # up: every child started again, in order
    process_faults: Maybe[list[InjectedFault]] = UNSET  # up: every fault injected on request
    # the vehicle, over the swarm (per UAV in ``uav``): the longest any UAV's governor acted,
    # the largest tilt and thrust fraction, saturated ticks summed, any UAV flipped, and how
    # far the final consensus is from the predicted point (the governor's reference shaping
    # moves it while it acts), m
    governor_active_s: Maybe[float] = UNSET
    max_tilt_deg: Maybe[float] = UNSET
    max_thrust_fraction: Maybe[float] = UNSET
    saturated_ticks: Maybe[int] = UNSET
    flipped: Maybe[bool] = UNSET
    consensus_shift_m: Maybe[Optional[float]] = UNSET
    # up with link faults: what the predicted point allows for ("100 ms each way on the links of
    # agents 1, 2, 3, 4": corral.sim.link_delay_point), or why no point is predicted
    predicted_for: Maybe[str] = UNSET
    # the messages every receiver dropped, per key (relative to the swarm) and reason
    # (corral.validate: malformed, non-finite, implausible, future-tick, ...), summed over
    # receivers (up: over processes); empty when nothing was refused, as in any undisturbed run
    rejected: Maybe[dict[str, dict[str, int]]] = UNSET
    # the future ticks agents dropped while their own clock was behind the swarm's (before
    # their first state, restarted or started late; after a stop or a stalled link), the
    # same shape: not foreign, so not in rejected (corral.agents.lockstep)
    out_of_sync: Maybe[dict[str, dict[str, int]]] = UNSET
    # edge faults (corral.faults.edge), one line each, and what the delayed invariant says
    # (corral.theory.delay.fault_theory: J at onset, its drift, the predicted point, or why
    # the theory does not apply); both left out when the run had no edge faults
    faults: Maybe[list[str]] = UNSET
    fault_theory: Maybe[dict[str, Any]] = UNSET
    lost_shares: Maybe[int] = UNSET  # shares the edge faults lost, over every edge
    # the run's last line (corral.verdict): "ok: ..." or "FAILED: ...", and whether the flight
    # failed (a flip, a violation or a ground contact: exit status 3)
    verdict: Maybe[str] = UNSET
    flight_failed: Maybe[bool] = UNSET
    interrupted: Maybe[str] = UNSET  # the signal that stopped the run early ("SIGINT"), if one did
    # with [resilience] f >= 1 or an [[adversary]]: the normals' outcome (Normals); the trimming per
    # UAV is in ``uav`` (trimmed_from, lies)
    resilience: Maybe[Normals] = UNSET


def with_outcome(summary: RunSummary, outcome: Outcome) -> RunSummary:
    """``summary`` with the metrics' fields of ``outcome``, and the swarm's vehicle figures
    from its UAVs' (``summary.uav``)."""
    summary = msgspec.structs.replace(summary, **msgspec.structs.asdict(outcome))
    uavs = list(summary.uav.values())
    predicted = summary.predicted_consensus_beta_m
    shift = None
    if predicted is not None:
        shift = sum((a - b) ** 2 for a, b in zip(outcome.final_consensus_beta_m, predicted)) ** 0.5
    if not uavs:
        return msgspec.structs.replace(summary, consensus_shift_m=shift)
    return msgspec.structs.replace(
        summary,
        governor_active_s=max(u.governor_active_s for u in uavs),
        max_tilt_deg=max(u.max_tilt_deg for u in uavs),
        max_thrust_fraction=max(u.max_thrust_fraction for u in uavs),
        saturated_ticks=sum(u.saturated_ticks for u in uavs),
        flipped=any(u.flipped for u in uavs),
        consensus_shift_m=shift,
    )

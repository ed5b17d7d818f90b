"""The messages corral puts on the wire and into recordings: one message, one Struct.

Every high-rate message is a frozen, ``array_like`` msgspec Struct encoded as msgpack.
New fields are only ever appended, with defaults, so old recordings still decode.

Keys (see :mod:`corral.keys`):

- ``uav/<i>/state``  ``State``   written by the plant
- ``uav/<i>/share``  ``Share``   written by agent i, read by its out-neighbours
- ``uav/<i>/cmd``    ``Command`` written by agent i, read by the plant
- ``plant/states``   ``StateSnapshot`` the plant's reply when the supervisor asks
- ``plant/end``      ``PlantEnd`` written by the plant, once, at the normal end of its run

Frames and conventions: world frame is ENU-like with z up (gravity along -z); the body
frame is x forward, y left, z up (thrust along +z body). Euler angles are Z-Y-X
(yaw psi, pitch theta, roll phi), as in the paper's R-bar.
"""

from __future__ import annotations

from typing import Optional, Union

import msgspec

from corral.faults.edge import EdgeFault
from corral.offsets import CircleOffset, ConstantOffset, Offset
from corral.scenario import Adversary

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class State(msgspec.Struct, frozen=True, array_like=True):
    """One UAV's physical state at a plant tick, as measured (e.g. motion capture)."""

    tick: int  # plant tick counter, 0 at start
    t_s: float  # plant (simulation) time, s
    pos_world_m: Vec3  # centre of mass in the world frame, m
    vel_world_m_s: Vec3  # velocity of the centre of mass, world frame, m/s
    quat_wxyz: Quat  # attitude, body to world, scalar first
    rate_body_rad_s: Vec3  # angular velocity in the body frame, rad/s
    config_version: int = 0  # the configuration version the plant adopted at this tick
    # realtime: this UAV's control round trip as the plant measures it on its own clock: the
    # age of the states its commands answer when first flown (the median of the last 15), s;
    # 0 in lockstep. The agent predicts its state over it (agents.predictor).
    command_delay_s: float = 0.0


class Share(msgspec.Struct, frozen=True, array_like=True):
    """What UAV i tells its out-neighbours: the inputs of the reference dynamics (3)."""

    tick: int  # the plant tick of the state this share was computed from
    t_s: float  # plant time of that state, s
    pbar: Vec3  # transformed position p-bar_i (2); equals beta on an unbounded axis
    pbar_dot: Vec3  # its time derivative, 1/s (or m/s on an unbounded axis)
    yaw_rad: float  # psi_i, rad
    yaw_rate_rad_s: float  # psi-dot_i, rad/s


class TorqueCommand(msgspec.Struct, frozen=True, array_like=True, tag="torque"):
    """The paper's inputs: collective thrust T (7) and body moment tau (10)."""

    tick: int  # tick of the state this command answers
    thrust_n: float  # collective thrust along body z, N
    torque_body_n_m: Vec3  # moment about body x, y, z, N*m
    # the attitude set-point (8) the torque drives towards, rad: what the vehicle's onboard
    # attitude controller holds when the torque arrives too late to fly (plant.clock's
    # watchdog); None from a sender that does not give it
    roll_d_rad: Optional[float] = None
    pitch_d_rad: Optional[float] = None
    yaw_d_rad: Optional[float] = None


class AttitudeCommand(msgspec.Struct, frozen=True, array_like=True, tag="attitude"):
    """Thrust and attitude set-points for the vehicle's own attitude controller."""

    tick: int  # tick of the state this command answers
    thrust_n: float  # collective thrust along body z, N
    roll_d_rad: float  # desired roll phi_d (8), rad
    pitch_d_rad: float  # desired pitch theta_d (8), rad
    yaw_d_rad: float  # desired yaw psi_d (3b), rad


class ReferenceCommand(msgspec.Struct, frozen=True, array_like=True, tag="reference"):
    """The consensus part of the law for a vehicle that tracks onboard (``[control] tracking =
    "onboard"``): the in-neighbours' terms of (3a), (3b), summed by the agent from their
    shares, and the own values it took them against. The vehicle owns its reference p-bar_d:
    every tick it takes the own terms from its own newest state (the sums' own values
    exchanged for its current ones, weighted by ``weight``), integrates (3) and tracks it
    with its loops (6)-(10), on the newest of these until a newer one comes. So the own term
    of (3a) is never a round trip old, only the neighbours' are: the form of an edge's
    delay, which the consensus carries at any delay. A late or lost one changes nothing the
    vehicle cannot carry on with. All sums are before the gains k1, k2 (the vehicle's own)."""

    tick: int  # tick of the state this answers
    t_s: float  # that state's time, s
    pbar: Vec3  # the own p-bar the sums were taken against
    pbar_dot: Vec3  # the own p-bar-dot, 1/s
    yaw_rad: float  # the own psi, rad
    yaw_rate_rad_s: float  # the own psi-dot, rad/s
    weight: Vec3  # per axis, sum a_ij over the neighbours in that axis's sums (W-MSR may leave some out)
    yaw_weight: float  # the same for (3b)
    diff: Vec3  # sum a_ij (p-bar_j - p-bar_i)
    diff_rate: Vec3  # sum a_ij (p-bar-dot_j - p-bar-dot_i), 1/s
    spread: Vec3  # sum |a_ij (p-bar_j - p-bar_i)| (the dead band's)
    yaw_diff_rad: float  # sum a_ij wrap(psi_j - psi_i)
    yaw_diff_rate_rad_s: float  # sum a_ij (psi-dot_j - psi-dot_i)


class LawFault(msgspec.Struct, frozen=True, array_like=True, tag="law_fault"):
    """The agent's answer to a state when its law failed: it raised, returned a command the
    wire refuses (not finite, out of bounds, of the wrong mode) or no command at all. The
    vehicle flies its watchdog's failsafe for the tick, as for a command that never came;
    the plant counts it, and the verdict names it (corral.law_interface)."""

    tick: int  # tick of the state this answers
    reason: str  # what failed, one line: "ZeroDivisionError: division by zero"


LAW_FAULT_REASON_MAX = 200  # characters of a LawFault's reason (longer is cut by the agent)

Command = Union[TorqueCommand, AttitudeCommand, ReferenceCommand, LawFault]


class GroundContact(msgspec.Struct, frozen=True):
    """A UAV at rest at the box's floor or ceiling (corral.metrics.SwarmMetrics), since ``since_s``."""

    bound: str  # "floor" or "ceiling"
    since_s: float  # simulation time, s


class Status(msgspec.Struct, frozen=True):
    """A process's message counts, published about once a second on ``status/<role>/<id>``."""

    role: str  # "plant", "agent", "supervisor"
    ident: int
    sent: int
    received: int
    malformed: int
    t_s: float = 0.0  # the simulation time the process last saw, s
    config_version: int = 0
    governor_active_s: float = 0.0  # an agent: simulated time its governor shaped the demand, s
    saturated_ticks: int = 0  # an agent: ticks whose command hit a bound (thrust, tilt, alpha_z)
    # messages this process dropped, per key relative to the swarm and reason (corral.validate)
    rejected: dict[str, dict[str, int]] = msgspec.field(default_factory=dict)
    # an agent: per in-neighbour id, how old the share it last used was (its tick's time
    # minus the share's), s; 0 in lockstep without faults (realtime: the newest share may be
    # a tick or two old); absent for a neighbour not heard from yet
    share_age_s: dict[int, float] = msgspec.field(default_factory=dict)
    # the plant, realtime: per UAV id, the step of the watchdog's ladder it is flown on now
    # (plant.clock.STEPS: "waiting", "fly", "onboard", "hold-setpoint", "hold-position", "land")
    watchdog: dict[int, str] = msgspec.field(default_factory=dict)
    # the plant: the flight's events so far (corral.metrics), per UAV id: when it first
    # tilted past 90 degrees (simulation time, s), and any ground contact
    flipped_at_s: dict[int, float] = msgspec.field(default_factory=dict)
    ground_contact: dict[int, GroundContact] = msgspec.field(default_factory=dict)


class StateSnapshot(msgspec.Struct, frozen=True):
    """The plant's answer to a ``plant/states`` query: every UAV's state of one tick."""

    states: list[State]


class PlantTick(msgspec.Struct, frozen=True):
    """The lead plant shard -> the other shards on ``plant/tick``, once a tick (``corral up
    --plant-shards``): publish the states of ``tick`` stamped ``config_version``, fly it; or,
    with ``end``, send the states of ``tick`` and end the run there."""

    tick: int
    t_s: float  # the tick's time, s
    config_version: int  # the version in force at the tick (every shard stamps the same)
    end: bool = False


class ShardStates(msgspec.Struct, frozen=True):
    """A plant shard -> the lead on ``plant/shard/<i>/states``, once a tick: the states of
    its UAVs (its contiguous range of the scenario's UAVs, in order) at ``tick``, for the
    swarm's metrics and the ``plant/states`` answers that the lead keeps."""

    tick: int
    states: list[State]
    late_ticks: int = 0  # the shard's ticks so far that waited out GIVE_UP_S for a command


class PlantEnd(msgspec.Struct, frozen=True):
    """Plant -> everyone on ``plant/end``, once: its run has ended normally (its ``--duration``
    flown, or SIGINT / SIGTERM), put just before it undeclares ``alive/plant/0``. A process
    started by hand leaves when it hears this and sees that token go (:mod:`corral.plant_presence`);
    a plant that dies sends nothing, and its silence is what they leave on."""

    tick: int  # the tick the run ended at (the last states published are of the tick before)
    t_s: float  # that tick's time, s
    reason: str = "duration"  # "duration" (flown to the end) or "stopped" (SIGINT / SIGTERM)


class RunControl(msgspec.Struct, frozen=True):
    """Supervisor -> plant on ``run``: hold the simulation clock (paused) or let it go."""

    paused: bool


# -- the live configuration (key ``config``) and its edits (queryable ``config/edit``) ------

DEFAULT_TRANSITION_S = 2.0  # s, how long an offset edit blends from the old offset to the new


class EdgeWeight(msgspec.Struct, frozen=True, array_like=True):
    from_id: int
    to_id: int
    weight: float


MAX_TRANSITION_DEPTH = 8  # transitions nested in one offset (an edit during another adds one; ended ones drop)


class OffsetTransition(msgspec.Struct, frozen=True, tag="transition", tag_field="kind"):
    """From ``old`` to ``new`` over ``duration_s``, from ``start_s`` (simulation time; None:
    from the tick the plant adopts the version carrying it). ``old`` is the offset in force
    when the edit came, itself a transition if one was still under way, so the offset moves
    on without a jump (corral.config says how the supervisor builds it)."""

    old: ConfigOffset
    new: Optional[Offset]
    duration_s: float
    start_s: Optional[float] = None


ConfigOffset = Union[CircleOffset, ConstantOffset, OffsetTransition, None]


class Config(msgspec.Struct, frozen=True):
    """One version of the swarm's live configuration (key ``config``)."""

    version: int
    edges: tuple[EdgeWeight, ...]
    offsets: dict[int, ConfigOffset]  # UAV id -> offset (None: no offset)
    forced: bool = False  # accepted with force: may lack a spanning tree
    faults: tuple[EdgeFault, ...] = ()  # edge faults in force (corral.faults.edge), in order
    fault_seed: int = 0  # keys every fault's random draws (corral.faults.edge_line)
    # the lying agents in force (corral.agents.adversary): the scenario's [[adversary]] and live lies
    adversaries: tuple[Adversary, ...] = ()


class AddEdge(msgspec.Struct, frozen=True, tag="add_edge"):
    from_id: int
    to_id: int
    weight: float = 1.0
    force: bool = False


class RemoveEdge(msgspec.Struct, frozen=True, tag="remove_edge"):
    from_id: int
    to_id: int
    force: bool = False


class SetWeight(msgspec.Struct, frozen=True, tag="set_weight"):
    from_id: int
    to_id: int
    weight: float
    force: bool = False


class SetOffset(msgspec.Struct, frozen=True, tag="set_offset"):
    """New offsets for some UAVs (id -> offset, None removes it)."""

    offsets: dict[int, Optional[Offset]]
    transition_s: float = DEFAULT_TRANSITION_S
    force: bool = False


class SetEdges(msgspec.Struct, frozen=True, tag="set_edges"):
    """Replace the whole graph (a preset topology)."""

    edges: tuple[EdgeWeight, ...]
    force: bool = False


class Reset(msgspec.Struct, frozen=True, tag="reset"):
    """Back to the scenario file's graph and offsets (offsets through a transition)."""

    transition_s: float = DEFAULT_TRANSITION_S
    force: bool = False


class SetFaults(msgspec.Struct, frozen=True, tag="set_faults"):
    """Replace the edge faults in force (an empty tuple clears them); the seed stays."""

    faults: tuple[EdgeFault, ...] = ()
    force: bool = False  # (not needed: faults never break the graph; kept for a uniform edit)


class Lie(msgspec.Struct, frozen=True, tag="lie"):
    """Make UAV ``adversary.id``'s agent lie from the tick its version is adopted (a test of
    resilience: ``corral fault RUN-DIR lie``). Refused, unless forced, where the graph and
    ``[resilience] f`` do not tolerate the liars it makes (corral.config)."""

    adversary: Adversary
    force: bool = False


class Honest(msgspec.Struct, frozen=True, tag="honest"):
    """UAV ``uav_id``'s agent stops lying (``corral fault RUN-DIR honest``)."""

    uav_id: int
    force: bool = False  # (not needed: an honest agent never weakens the swarm; kept for a uniform edit)


class Pause(msgspec.Struct, frozen=True, tag="pause"):
    """Hold (paused=True) or release the simulation clock (either clock); not a configuration change."""

    paused: bool = True


Edit = Union[AddEdge, RemoveEdge, SetWeight, SetOffset, SetEdges, Reset, SetFaults, Lie, Honest, Pause]


class EditReply(msgspec.Struct, frozen=True):
    accepted: bool
    reason: str  # why not, or what was done
    version: int  # the version in force after the edit


# -- process faults (queryable ``fault/process``, answered by the supervisor) --------------


class ProcessFault(msgspec.Struct, frozen=True):
    """A fault to inject into one process of the run (:mod:`corral.faults.processes`)."""

    action: str  # "kill" (SIGKILL), "stop" (SIGSTOP), "cont" (SIGCONT), "restart"
    target: str  # "agent/3" (or "agent-3"), "plant", "router", "recorder", "dashboard"
    for_s: Optional[float] = None  # stop only: the supervisor sends SIGCONT after this long, s


class ProcessFaultReply(msgspec.Struct, frozen=True):
    accepted: bool
    reason: str  # what was done, or why not
    pid: Optional[int] = None  # the target's PID after the action (restart: the new process's)


MESSAGE_TYPES: dict[str, type] = {
    "state": State,
    "share": Share,
    "cmd": Command,  # type: ignore[dict-item]
}


def json_schema(kind: str) -> bytes:
    """JSON schema of one message kind (``state``, ``share`` or ``cmd``), for MCAP."""
    return msgspec.json.encode(msgspec.json.schema(MESSAGE_TYPES[kind]))

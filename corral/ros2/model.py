"""What corral's messages become on ROS 2 topics: standard ROS 2 Jazzy types, built as
rosbags' message classes and serialised by rosbags' CDR serialiser (little-endian, with
its 4-byte encapsulation header). No I/O: the live bridges (:mod:`corral.ros2.poll`)
and the rosbag2 export (:mod:`corral.ros2.bag`) both feed a :class:`Ros2Model`.

- ``/tf``  ``tf2_msgs/msg/TFMessage``, one per state: ``world`` -> ``uav_<i>``, the state's
  position and attitude (body to world);
- ``/corral/uav_<i>/pose``  ``geometry_msgs/msg/PoseStamped``, one per state, frame ``world``;
- ``/corral/uav_<i>/odom``  ``nav_msgs/msg/Odometry``, one per state: the pose in ``world``,
  the twist in the body frame ``uav_<i>`` (REP 105's convention: linear velocity rotated
  into the body, the body rates as the plant gives them); covariances zero (the plant's
  state is exact, and nothing here estimates it);
- ``/corral/markers``  ``visualization_msgs/msg/MarkerArray``, one per tick whose states all
  came: a ``DELETEALL`` first (edges come and go with the configuration), then ``box``
  (LINE_LIST, the constraint box on beta; these two, when the box is bounded on every axis,
  built once and stamped 0), ``beta`` (a sphere per UAV at beta_i = p_i -
  Delta_i, id i, the UAV's colour), ``mean_beta``, ``predicted_beta`` (the scenario's
  predicted consensus beta, gold, only while the graph in force is the scenario's),
  ``edges`` (an ARROW j -> i per edge, green) and ``faulted_edges`` (purple: an edge fault
  acts on it);
- ``/corral/swarm``  ``std_msgs/msg/String``, one per complete tick: the JSON object of
  the Foxglove export's ``/swarm`` (``corral.Swarm``: tick, t_s, config_version, spread_m,
  mean_beta_m, margin_m; :mod:`corral.foxglove.model`).

Everything is validated first by :class:`corral.telemetry.Telemetry` (the
checks of :mod:`corral.validate`): a refused message gives nothing and is counted there.
Every stamp is the caller's ``stamp_ns``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Optional

import msgspec
import numpy as np
from rosbags.typesys import Stores, get_typestore

from corral.messages import State
from corral.scenario import Scenario
from corral.scene import BOX_COLOUR, EDGE_COLOURS, FAULT_COLOUR, box_edges, box_extent, config_edge_arrows, uav_colour
from corral.telemetry import Telemetry, Tick
from corral.theory.prediction import predicted_consensus_beta

STORE = Stores.ROS2_JAZZY  # the definitions whose RIHS01 hashes name the keys (rmw_zenoh: Jazzy and later)
WORLD = "world"
TF, MARKERS, SWARM = "/tf", "/corral/markers", "/corral/swarm"
TF_TYPE = "tf2_msgs/msg/TFMessage"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
ODOM_TYPE = "nav_msgs/msg/Odometry"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
SWARM_TYPE = "std_msgs/msg/String"
BETA_DIAMETER_M, MEAN_DIAMETER_M, PREDICTED_DIAMETER_M = 0.08, 0.14, 0.2
BOX_LINE_M = 0.015
EDGE_CLEARANCE_M, EDGE_LATERAL_M = 0.25, 0.06
SHAFT_DIAMETER_M, HEAD_DIAMETER_M, HEAD_LENGTH_M = 0.024, 0.08, 0.08
MEAN_RGB, PREDICTED_RGB = (40, 40, 40), (230, 170, 0)
_encode_json = msgspec.json.Encoder().encode


def frame(uav_id: int) -> str:
    """UAV i's body frame in the TF tree (child of ``world``)."""
    return f"uav_{uav_id}"


def uav_topic(uav_id: int, kind: str) -> str:
    """``/corral/uav_<i>/<kind>`` (kind: pose, odom)."""
    return f"/corral/uav_{uav_id}/{kind}"


def topics(ids: Sequence[int]) -> dict[str, str]:
    """Every topic of a swarm of ``ids`` -> its message type."""
    out = {TF: TF_TYPE}
    for i in ids:
        out[uav_topic(i, "pose")] = POSE_TYPE
        out[uav_topic(i, "odom")] = ODOM_TYPE
    return out | {MARKERS: MARKERS_TYPE, SWARM: SWARM_TYPE}


def typestore():
    """rosbags' store of ROS 2 Jazzy's standard message types."""
    return get_typestore(STORE)


def _conjugate(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[0], -q[1], -q[2], -q[3])


def _rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """R(q) v for a unit quaternion wxyz."""
    w, x, y, z = q
    tx, ty, tz = 2.0 * (y * v[2] - z * v[1]), 2.0 * (z * v[0] - x * v[2]), 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx))


class Ros2Model:
    """The ROS 2 messages of one swarm: :meth:`state` per state, :meth:`tick` per complete
    tick, :meth:`serialize` for the wire. The configurations go to :attr:`telemetry`."""

    def __init__(self, scenario: Scenario, store: Any = None) -> None:
        self.ids = list(scenario.ids)
        self.telemetry = Telemetry(scenario)
        self.store = store if store is not None else typestore()
        self.bounds = scenario.box.bounds
        self.predicted_m = predicted_consensus_beta(scenario)
        self.scenario_edges = {(e.from_, e.to): e.weight for e in scenario.edge}
        self.colours = {i: uav_colour(k) for k, i in enumerate(self.ids)}
        self.T = {name.rsplit("/", 1)[1]: self.store.types[name] for name in _CLASSES}
        self._static: list | None = None  # the markers that never change (DELETEALL, a bounded box)
        self._zeros36 = np.zeros(36, dtype=np.float64)
        self._no_bytes = np.zeros(0, dtype=np.uint8)
        self._colours: dict[tuple, Any] = {}  # ColorRGBA, by (rgb, alpha)
        # A marker's fields that never change, built once and shared by every marker (the
        # serialiser only reads them; the live bridge sends a MarkerArray at every poll)
        T = self.T
        self._marker_defaults = {
            "pose": self._pose((0.0, 0.0, 0.0)),
            "scale": self._vector((1.0, 1.0, 1.0)),
            "color": self._colour((255, 255, 255)),
            "text": "",
            "lifetime": T["Duration"](sec=0, nanosec=0),
            "frame_locked": False,
            "texture_resource": "",
            # (an unused texture's header: stamp 0, as the static markers; RViz2 reads the
            # texture only for a TRIANGLE_LIST with a texture_resource)
            "texture": T["CompressedImage"](header=self._header(0), format="", data=self._no_bytes),
            "uv_coordinates": [],
            "mesh_resource": "",
            "mesh_file": T["MeshFile"](filename="", data=self._no_bytes),
            "mesh_use_embedded_materials": False,
        }
        self._sizes: dict[float, Any] = {}  # a sphere's scale, by diameter
        for msgtype in set(topics(self.ids).values()):  # rosbags builds a type's serialisers at its first
            self.store.get_msgdef(msgtype)  # use: ~80 ms in all here, now rather than at a viewer's first poll

    def serialize(self, message: Any, msgtype: str) -> bytes:
        """CDR, little-endian (rosbags' serialiser)."""
        return bytes(self.store.serialize_cdr(message, msgtype, little_endian=True))

    # -- the small types
    def _header(self, stamp_ns: int, frame_id: str = WORLD):
        T = self.T
        return T["Header"](
            stamp=T["Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000), frame_id=frame_id
        )

    def _point(self, p: Sequence[float]):
        return self.T["Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def _vector(self, v: Sequence[float]):
        return self.T["Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def _quat(self, q_wxyz: Sequence[float]):
        return self.T["Quaternion"](x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3]), w=float(q_wxyz[0]))

    def _pose(self, p: Sequence[float], q_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)):
        return self.T["Pose"](position=self._point(p), orientation=self._quat(q_wxyz))

    def _colour(self, rgb: Sequence[int], alpha: float = 1.0):
        """A ColorRGBA, built once per colour (shared, so never modified)."""
        key = (tuple(rgb), alpha)
        if key not in self._colours:
            self._colours[key] = self.T["ColorRGBA"](r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=alpha)
        return self._colours[key]

    # -- per state
    def state(
        self, uav_id: int, state: State, stamp_ns: int, wanted: Optional[Callable[[str], bool]] = None
    ) -> list[tuple[str, Any]]:
        """``/tf``, ``/corral/uav_<i>/pose``, ``/corral/uav_<i>/odom`` of a valid state of a
        new tick (topic, message), only the topics ``wanted`` says yes to (None: all); [] if
        it is refused, a re-send or of no UAV here. The state is validated and kept for the
        tick's markers and swarm whatever is wanted."""
        if self.telemetry.state(uav_id, state) is None:
            return []
        T = self.T
        header = self._header(stamp_ns)
        p, q = state.pos_world_m, state.quat_wxyz
        pose_topic, odom_topic = uav_topic(uav_id, "pose"), uav_topic(uav_id, "odom")
        out = []
        if wanted is None or wanted(TF):
            transform = T["TransformStamped"](
                header=header,
                child_frame_id=frame(uav_id),
                transform=T["Transform"](translation=self._vector(p), rotation=self._quat(q)),
            )
            out.append((TF, T["TFMessage"](transforms=[transform])))
        pose = self._pose(p, q)
        if wanted is None or wanted(pose_topic):
            out.append((pose_topic, T["PoseStamped"](header=header, pose=pose)))
        if wanted is None or wanted(odom_topic):
            v_body = _rotate(_conjugate(q), state.vel_world_m_s)
            odom = T["Odometry"](
                header=header,
                child_frame_id=frame(uav_id),
                pose=T["PoseWithCovariance"](pose=pose, covariance=self._zeros36),
                twist=T["TwistWithCovariance"](
                    twist=T["Twist"](linear=self._vector(v_body), angular=self._vector(state.rate_body_rad_s)),
                    covariance=self._zeros36,
                ),
            )
            out.append((odom_topic, odom))
        return out

    # -- per complete tick
    def tick(self, stamp_ns: int, *, markers: bool = True) -> list[tuple[str, Any]]:
        """``/corral/markers`` (unless not ``markers``) and ``/corral/swarm`` of the newest tick
        whose states have all come (once); [] if there is none."""
        tick = self.telemetry.complete_tick()
        if tick is None:
            return []
        swarm = [(SWARM, self.T["String"](data=_encode_json(self.telemetry.swarm(tick)).decode()))]
        return ([(MARKERS, self.markers(tick, stamp_ns))] if markers else []) + swarm

    def _marker(self, header, ns: str, ident: int, kind: int, **fields):
        M = self.T["Marker"]
        values = self._marker_defaults | fields
        action = values.pop("action", M.ADD)
        return M(
            header=header,
            ns=ns,
            id=ident,
            type=kind,
            action=action,
            points=values.pop("points", []),
            colors=[],
            **values,
        )

    def _sphere(self, header, ns: str, ident: int, p: Sequence[float], diameter_m: float, rgb: Sequence[int]):
        if diameter_m not in self._sizes:
            self._sizes[diameter_m] = self._vector((diameter_m, diameter_m, diameter_m))
        return self._marker(
            header,
            ns,
            ident,
            self.T["Marker"].SPHERE,
            pose=self._pose(p),
            scale=self._sizes[diameter_m],
            color=self._colour(rgb),
        )

    def markers(self, tick: Tick, stamp_ns: int):
        """The MarkerArray of a complete tick (the module docstring lists its markers)."""
        M = self.T["Marker"]
        header = self._header(stamp_ns)
        positions = {i: tick.states[i].pos_world_m for i in self.ids}
        if self._static is None:  # built once: stamp 0 (they do not move; RViz2 takes 0 as "the latest")
            self._static = [self._marker(self._header(0), "", 0, M.ARROW, action=M.DELETEALL)]
            if all(b is not None for b in self.bounds):
                self._static.append(self._box(self._header(0), positions))
        out = list(self._static)
        if len(out) == 1:  # a box with an unbounded axis spans the UAVs: it moves with them
            out.append(self._box(header, positions))
        for i in self.ids:
            out.append(self._sphere(header, "beta", i, tick.betas_m[i], BETA_DIAMETER_M, self.colours[i]))
        n = len(self.ids)
        mean = [sum(tick.betas_m[i][k] for i in self.ids) / n for k in range(3)]
        out.append(self._sphere(header, "mean_beta", 0, mean, MEAN_DIAMETER_M, MEAN_RGB))
        if self.predicted_m is not None and self._scenario_graph(tick):
            out.append(self._sphere(header, "predicted_beta", 0, self.predicted_m, PREDICTED_DIAMETER_M, PREDICTED_RGB))
        out.extend(self._edges(header, tick, positions))
        return self.T["MarkerArray"](markers=out)

    def _box(self, header, positions: dict[int, Sequence[float]]):
        lo, hi = box_extent(self.bounds, positions.values())
        points = [self._point(p) for p in box_edges(lo, hi).reshape(-1, 3)]
        scale, colour = self._vector((BOX_LINE_M, 0.0, 0.0)), self._colour(BOX_COLOUR)
        return self._marker(header, "box", 0, self.T["Marker"].LINE_LIST, scale=scale, color=colour, points=points)

    def _scenario_graph(self, tick: Tick) -> bool:
        return {(e.from_id, e.to_id): e.weight for e in tick.config.edges} == self.scenario_edges

    def _edges(self, header, tick: Tick, positions: dict[int, Sequence[float]]) -> list:
        M = self.T["Marker"]
        edges = {(e.from_id, e.to_id) for e in tick.config.edges}
        acting = [f for f in tick.config.faults if f.active_at(tick.t_s)]
        faulted = {(j, i) for j, i in edges if any(f.applies_to(j, i) for f in acting)}
        scale = self._vector((SHAFT_DIAMETER_M, HEAD_DIAMETER_M, HEAD_LENGTH_M))
        out = []
        arrows = config_edge_arrows(edges, positions, faulted, clearance_m=EDGE_CLEARANCE_M, lateral_m=EDGE_LATERAL_M)
        for k, pts, faulty in arrows:
            ns, rgb = ("faulted_edges", FAULT_COLOUR) if faulty else ("edges", EDGE_COLOURS["wired"])
            points = [self._point(pts[0]), self._point(pts[1])]
            out.append(self._marker(header, ns, k, M.ARROW, scale=scale, color=self._colour(rgb), points=points))
        return out


_CLASSES = (  # the message classes the topics are built of, by their short name
    "builtin_interfaces/msg/Time",
    "builtin_interfaces/msg/Duration",
    "std_msgs/msg/Header",
    "std_msgs/msg/ColorRGBA",
    "std_msgs/msg/String",
    "geometry_msgs/msg/Point",
    "geometry_msgs/msg/Vector3",
    "geometry_msgs/msg/Quaternion",
    "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovariance",
    "geometry_msgs/msg/Twist",
    "geometry_msgs/msg/TwistWithCovariance",
    "geometry_msgs/msg/Transform",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "sensor_msgs/msg/CompressedImage",
    "visualization_msgs/msg/MeshFile",
    "visualization_msgs/msg/Marker",
    "visualization_msgs/msg/MarkerArray",
)

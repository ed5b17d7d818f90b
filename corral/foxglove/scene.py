"""Foxglove's 3D messages of a swarm, built with foxglove-sdk's schemas (protobuf):
``foxglove.FrameTransform`` world -> ``uav<i>`` from each state, and one
``foxglove.SceneUpdate`` on ``/scene`` per complete tick
(:class:`corral.telemetry.Tick`), with what does not move on ``/scene/static``
(:meth:`Scene.static`, once a second: 0.5 KB a tick instead of 9). The entities:

- ``box``: the constraint box on beta, its 12 edges (static; with an unbounded axis it
  spans the UAVs plus 1 m, as the dashboard draws it, and moves with them);
- ``uav<i>`` (static): the quadrotor's X frame and its label, in its own frame
  (``frame_locked``: it moves with the transform);
- ``beta<i>``: a sphere at beta_i = p_i - Delta_i in the world, in the UAV's colour;
  ``mean_beta``: a darker one at the mean;
- ``edges``: an arrow j -> i per edge of the configuration in force, from UAV j to UAV i
  (the arrow points at the UAV that hears), green, purple while an edge fault acts on it.

Geometry and colours are the dashboard's (:mod:`corral.scene`). Every timestamp is
the message's log time. No I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from corral.foxglove.model import frame
from corral.messages import State
from corral.scene import (
    BOX_COLOUR,
    EDGE_COLOURS,
    box_edges,
    box_extent,
    config_edge_arrows,
    quad_body_segments,
    uav_colour,
)
from corral.telemetry import Tick

WORLD = "world"
ARM_M = 0.15  # the drawn quadrotor's arm (the dashboard's: a Crazyflie's 46 mm would not be seen in the box)
BETA_DIAMETER_M = 0.08
MEAN_DIAMETER_M = 0.14
BOX_LINE_M = 0.015
BODY_LINE_M = 0.01
LABEL_ABOVE_M = 0.12
EDGE_CLEARANCE_M = 0.25  # arrows stop this far from the UAVs
EDGE_LATERAL_M = 0.06  # both directions of an edge: each arrow this far to its side
SHAFT_DIAMETER_M, HEAD_DIAMETER_M, HEAD_LENGTH_M = 0.024, 0.08, 0.08
FAULT_RGB = (150, 40, 200)
MEAN_RGB = (40, 40, 40)
_BODY = quad_body_segments(ARM_M).reshape(-1, 3)


def timestamp(t_ns: int) -> Timestamp:
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def colour(rgb: Sequence[int], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=alpha)


def _point(p: Sequence[float]) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _at(p: Sequence[float], q: Quaternion | None = None) -> Pose:
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=q or Quaternion(w=1.0))


def frame_transform(uav_id: int, state: State, t_ns: int) -> FrameTransform:
    """world -> ``uav<i>``: the state's position and attitude (body to world)."""
    (x, y, z), (qw, qx, qy, qz) = state.pos_world_m, state.quat_wxyz
    return FrameTransform(
        timestamp=timestamp(t_ns),
        parent_frame_id=WORLD,
        child_frame_id=frame(uav_id),
        translation=Vector3(x=x, y=y, z=z),
        rotation=Quaternion(x=qx, y=qy, z=qz, w=qw),
    )


def x_to(d: Sequence[float]) -> Quaternion:
    """The rotation that takes +x onto the unit vector ``d`` (an arrow's orientation)."""
    w, x, y, z = 1.0 + d[0], 0.0, -d[2], d[1]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-9:  # d = -x: half a turn about z
        return Quaternion(x=0.0, y=0.0, z=1.0, w=0.0)
    return Quaternion(x=x / n, y=y / n, z=z / n, w=w / n)


def _arrow(start: Sequence[float], end: Sequence[float], rgb: Sequence[int]) -> ArrowPrimitive:
    d = [end[k] - start[k] for k in range(3)]
    length = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    return ArrowPrimitive(
        pose=_at(start, x_to([c / length for c in d])),
        shaft_length=max(length - HEAD_LENGTH_M, 0.0),
        shaft_diameter=SHAFT_DIAMETER_M,
        head_length=min(HEAD_LENGTH_M, length),
        head_diameter=HEAD_DIAMETER_M,
        color=colour(rgb),
    )


class Scene:
    """The scene of each complete tick of one swarm (the module docstring lists its
    entities); what never moves (the UAVs' bodies and labels in their frames, a box
    bounded on every axis) is built once."""

    def __init__(self, ids: Sequence[int], bounds: Sequence) -> None:
        self.ids, self.bounds = list(ids), bounds
        self.bodies = {i: self._body(k, i) for k, i in enumerate(self.ids)}
        self.colours = {i: colour(uav_colour(k)) for k, i in enumerate(self.ids)}
        self.fixed_box = self._box(()) if all(b is not None for b in bounds) else None

    @staticmethod
    def _body(index: int, uav_id: int) -> tuple[LinePrimitive, TextPrimitive]:
        rgb = colour(uav_colour(index))
        body = LinePrimitive(
            type=LinePrimitiveLineType.LineList, thickness=BODY_LINE_M, points=[_point(p) for p in _BODY], color=rgb
        )
        label = TextPrimitive(
            pose=_at((0.0, 0.0, LABEL_ABOVE_M)), billboard=True, font_size=14.0, scale_invariant=True, color=rgb,
            text=f"UAV {uav_id}",
        )  # fmt: skip
        return body, label

    def _box(self, positions) -> LinePrimitive:
        lo, hi = box_extent(self.bounds, positions)
        points = [_point(p) for p in box_edges(lo, hi).reshape(-1, 3)]
        return LinePrimitive(
            type=LinePrimitiveLineType.LineList, thickness=BOX_LINE_M, points=points, color=colour(BOX_COLOUR)
        )

    def static(self, t_ns: int) -> SceneUpdate:
        """``/scene/static``: the UAVs' bodies and labels in their frames, and a box bounded
        on every axis (the same every time: sent once a second, for a viewer that seeks)."""
        stamp = timestamp(t_ns)
        entities = (
            []
            if self.fixed_box is None
            else [SceneEntity(timestamp=stamp, frame_id=WORLD, id="box", lines=[self.fixed_box])]
        )
        for i in self.ids:
            body, label = self.bodies[i]
            entities.append(
                SceneEntity(
                    timestamp=stamp, frame_id=frame(i), id=f"uav{i}", frame_locked=True, lines=[body], texts=[label]
                )
            )
        return SceneUpdate(entities=entities)

    def update(self, tick: Tick, t_ns: int) -> SceneUpdate:
        """``/scene``: what moves at ``tick`` (beta, their mean, the edges; a box with an
        unbounded axis, which spans the UAVs), stamped ``t_ns``."""
        stamp = timestamp(t_ns)
        positions = {i: tick.states[i].pos_world_m for i in self.ids}
        entities = []
        if self.fixed_box is None and any(b is not None for b in self.bounds):
            entities.append(
                SceneEntity(timestamp=stamp, frame_id=WORLD, id="box", lines=[self._box(positions.values())])
            )
        beta_size = Vector3(x=BETA_DIAMETER_M, y=BETA_DIAMETER_M, z=BETA_DIAMETER_M)
        for i in self.ids:
            sphere = SpherePrimitive(pose=_at(tick.betas_m[i]), size=beta_size, color=self.colours[i])
            entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id=f"beta{i}", spheres=[sphere]))
        n = len(self.ids)
        mean = [sum(tick.betas_m[i][k] for i in self.ids) / n for k in range(3)]
        size = Vector3(x=MEAN_DIAMETER_M, y=MEAN_DIAMETER_M, z=MEAN_DIAMETER_M)
        mean_sphere = SpherePrimitive(pose=_at(mean), size=size, color=colour(MEAN_RGB))
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="mean_beta", spheres=[mean_sphere]))
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="edges", arrows=self._arrows(tick, positions)))
        return SceneUpdate(entities=entities)

    @staticmethod
    def _arrows(tick: Tick, positions: dict[int, Sequence[float]]) -> list[ArrowPrimitive]:
        edges = {(e.from_id, e.to_id) for e in tick.config.edges}
        acting = [f for f in tick.config.faults if f.active_at(tick.t_s)]
        faulted = {(j, i) for j, i in edges if any(f.applies_to(j, i) for f in acting)}
        arrows = config_edge_arrows(edges, positions, faulted, clearance_m=EDGE_CLEARANCE_M, lateral_m=EDGE_LATERAL_M)
        return [_arrow(pts[0], pts[1], FAULT_RGB if faulty else EDGE_COLOURS["wired"]) for _, pts, faulty in arrows]

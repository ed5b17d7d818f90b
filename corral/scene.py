"""Pure drawing geometry of the dashboard's 3D scene: no viser, no zenoh, only numbers.

World frame as everywhere in corral: z up, metres. Every function returns numpy arrays in
the shapes viser's primitives take (line segments and arrows: ``(N, 2, 3)``).

- :func:`box_extent` / :func:`box_edges`: the constraint box on beta = p - Delta (an
  unbounded axis is drawn over a display extent around the UAVs); :func:`initial_camera`,
  where the page's camera starts, looking at it.
- :func:`quad_body_segments` / :func:`quad_segments`: a quadrotor's X frame (two arms, a
  rotor ring at each motor, a nose tick along body x), in the body frame or posed by a
  position and a quaternion wxyz (body to world).
- :func:`config_edge_arrows`: the same arrows of a configuration's edges, faulted ones
  marked, for the Foxglove and ROS 2 bridges.
- :func:`edge_state`, :func:`edge_arrows` (:func:`edge_arrow_points`, :func:`arrow_arrays`):
  the directed edges j -> i coloured by what the liveliness tokens say, as arrows shortened
  so they stop at the UAV markers, and pushed sideways when both directions exist so the
  two arrows do not overlap; an edge with an edge fault acting is drawn apart: thinner, in
  :data:`FAULTY_EDGE_COLOURS` (purple while wired), under purple :func:`dashes`, and
  labelled at its arrow's middle.
- :class:`Trail`: the last few seconds of positions of one UAV, as line segments.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Literal, Optional

import numpy as np

Vec3 = tuple[float, float, float]
Rgb = tuple[int, int, int]
Interval = Optional[tuple[float, float]]
EdgeState = Literal["wired", "down", "unconfigured"]

# Tableau 10: distinguishable on white, and the same colour per UAV in scene and plots
# (uav_colour: then Tableau 20's light halves, then hues a golden angle apart, so that
# UAVs past the tenth do not repeat the first ten's).
UAV_COLOURS: tuple[Rgb, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
EDGE_COLOURS: dict[str, Rgb] = {
    "wired": (30, 160, 60),  # the agent holds its subscription and both ends are alive
    "down": (220, 40, 40),  # configured, but not wired or an endpoint is not alive
    "unconfigured": (240, 150, 0),  # wired but no longer (or not yet) in the config
}
# an edge with an edge fault acting on it: a thinner arrow, purple while wired, under
# purple dashes of a fixed width on screen (seen at any distance), and labelled
FAULT_COLOUR: Rgb = (150, 40, 200)
FAULTY_EDGE_COLOURS: dict[str, Rgb] = {**EDGE_COLOURS, "wired": FAULT_COLOUR}
BOX_COLOUR: Rgb = (70, 90, 200)


UAV_COLOURS_LIGHT: tuple[Rgb, ...] = (  # Tableau 20's light half, in Tableau 10's order
    (174, 199, 232),
    (255, 187, 120),
    (152, 223, 138),
    (255, 152, 150),
    (197, 176, 213),
    (196, 156, 148),
    (247, 182, 210),
    (199, 199, 199),
    (219, 219, 141),
    (158, 218, 229),
)
GOLDEN_TURN = (math.sqrt(5.0) - 1.0) / 2.0  # hue step past the 20 tabulated colours, in turns


def uav_colour(index: int) -> Rgb:
    """Colour of the UAV at ``index`` (its position in the scenario's list): Tableau 10, then
    its light halves (UAVs 11-20), then hues a golden angle apart, alternating two shades;
    no two of the first 600 UAVs share one."""
    if index < len(UAV_COLOURS):
        return UAV_COLOURS[index]
    if index < len(UAV_COLOURS) + len(UAV_COLOURS_LIGHT):
        return UAV_COLOURS_LIGHT[index - len(UAV_COLOURS)]
    import colorsys

    k = index - len(UAV_COLOURS) - len(UAV_COLOURS_LIGHT)
    r, g, b = colorsys.hsv_to_rgb((k * GOLDEN_TURN) % 1.0, 0.75, 0.85 if k % 2 == 0 else 0.6)
    return round(255 * r), round(255 * g), round(255 * b)


def hex_colour(rgb: Rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def box_extent(
    bounds: Sequence[Interval], positions_m: Iterable[Sequence[float]] = (), *, margin_m: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners of the box to draw, m, shape (3,) each.

    A bounded axis uses its bounds; an unbounded one spans the given positions plus
    ``margin_m`` (or +-``margin_m`` about 0 without positions)."""
    pts = np.asarray(list(positions_m), dtype=float).reshape(-1, 3)
    lower, upper = np.empty(3), np.empty(3)
    for k in range(3):
        b = bounds[k]
        if b is not None:
            lower[k], upper[k] = b
        elif len(pts):
            lower[k], upper[k] = pts[:, k].min() - margin_m, pts[:, k].max() + margin_m
        else:
            lower[k], upper[k] = -margin_m, margin_m
    return lower, upper


PAGE_MARGIN_M = 1.5  # the dashboard's box on an axis without walls: the UAVs' start positions, plus this


def page_box(bounds: Sequence[Interval], start_positions_m: Iterable[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """The box the dashboard draws, and aims its first camera at (:func:`initial_camera`):
    :func:`box_extent` of the scenario's bounds and its UAVs' start positions."""
    return box_extent(bounds, start_positions_m, margin_m=PAGE_MARGIN_M)


SWARM_MARGIN_M = 0.5  # the camera on the swarm: its UAVs' extent, this much wider on every side


def swarm_extent(positions_m: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners of the UAVs' extent plus :data:`SWARM_MARGIN_M`, m: what the
    dashboard's "camera on the swarm" frames with :func:`initial_camera`'s rule."""
    pts = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    return pts.min(axis=0) - SWARM_MARGIN_M, pts.max(axis=0) + SWARM_MARGIN_M


def initial_camera(lower_m: Sequence[float], upper_m: Sequence[float]) -> tuple[Vec3, Vec3, Vec3]:
    """(position, look-at point, up vector) of the page's first camera, world frame, m: from
    the front right and above the drawn box ``lower_m``..``upper_m``, far enough to see all of
    it, aimed a little above its centre; z up."""
    lo, hi = np.asarray(lower_m, dtype=float), np.asarray(upper_m, dtype=float)
    centre, dims = (lo + hi) / 2.0, hi - lo
    position = centre + np.array([0.6, -1.0, 0.5]) * max(dims[0], dims[1]) * 1.1
    look_at = centre + np.array([0.0, 0.0, 0.2 * dims[2]])
    return tuple(float(x) for x in position), tuple(float(x) for x in look_at), (0.0, 0.0, 1.0)  # type: ignore[return-value]


CAMERA_FOV_RAD = math.radians(75.0)  # viser's camera: a vertical field of view of 75 degrees
UAV_LABEL_ABOVE_M = 0.12  # "UAV i" is anchored at its bottom centre this far above the UAV


def project_px(
    points_m: Sequence[Sequence[float]] | np.ndarray,
    camera: tuple[Vec3, Vec3, Vec3],
    size_px: tuple[float, float],
    *,
    fov_rad: float = CAMERA_FOV_RAD,
) -> np.ndarray:
    """World points (N, 3), m, to pixels (N, 2) as (x right, y down) on a canvas ``size_px``
    = (width, height), seen by ``camera`` = (position, look-at, up) (:func:`initial_camera`),
    a pinhole of ``fov_rad`` vertically (viser's first camera: :data:`CAMERA_FOV_RAD`)."""
    position, look_at, up = (np.asarray(v, dtype=float) for v in camera)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    d = np.atleast_2d(np.asarray(points_m, dtype=float)) - position
    depth, t = d @ forward, math.tan(fov_rad / 2.0)
    w, h = size_px
    x = ((d @ right) / (depth * t * w / h) + 1.0) / 2.0 * w
    y = (1.0 - (d @ true_up) / (depth * t)) / 2.0 * h
    return np.stack([x, y], axis=1)


def box_edges(lower_m: Sequence[float], upper_m: Sequence[float]) -> np.ndarray:
    """The 12 edges of an axis-aligned box, shape (12, 2, 3), m."""
    lo, hi = np.asarray(lower_m, dtype=float), np.asarray(upper_m, dtype=float)
    corners = np.array([[(hi if (c >> k) & 1 else lo)[k] for k in range(3)] for c in range(8)])
    edges = [(a, a | (1 << k)) for a in range(8) for k in range(3) if not (a >> k) & 1]
    return np.stack([np.stack([corners[a], corners[b]]) for a, b in edges])


def quat_matrix(quat_wxyz: Sequence[float]) -> np.ndarray:
    """Rotation matrix (3, 3), body to world, of a unit quaternion wxyz (normalised here)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quad_body_segments(arm_m: float = 0.15, *, rotor_radius_m: float = 0.06, rotor_sides: int = 10) -> np.ndarray:
    """An X quadrotor in its body frame (x forward, z up), shape (2 + 4 * sides + 1, 2, 3), m.

    Motors at (+-a, +-a, 0) with a = arm_m / sqrt(2), joined by two diagonal arms; a ring of
    ``rotor_sides`` segments around each motor; a nose tick from the centre along +x."""
    a = arm_m / math.sqrt(2.0)
    motors = np.array([[a, a, 0.0], [-a, -a, 0.0], [a, -a, 0.0], [-a, a, 0.0]])
    segments = [motors[0:2], motors[2:4]]
    angles = np.linspace(0.0, 2.0 * math.pi, rotor_sides + 1)
    ring = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1) * rotor_radius_m
    for m in motors:
        pts = ring + m
        segments.extend(np.stack([pts[:-1], pts[1:]], axis=1))
    segments.append(np.array([[0.0, 0.0, 0.0], [arm_m * 0.8, 0.0, 0.0]]))
    return np.stack(segments)


def _prism(outline: np.ndarray, z0_m: float, z1_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A convex prism over a counter-clockwise outline (K, 2) in the xy plane: vertices,
    faces (triangles, outward)."""
    k = len(outline)
    bottom = np.column_stack([outline, np.full(k, z0_m)])
    top = np.column_stack([outline, np.full(k, z1_m)])
    faces = [(0, b + 1, b) for b in range(1, k - 1)]  # bottom, seen from below
    faces += [(k, k + b, k + b + 1) for b in range(1, k - 1)]  # top
    for b in range(k):
        c = (b + 1) % k
        faces += [(b, c, k + c), (b, k + c, k + b)]
    return np.vstack([bottom, top]), np.asarray(faces, dtype=np.int32)


def quad_body_mesh(
    arm_m: float = 0.15, *, rotor_radius_m: float = 0.06, rotor_sides: int = 10, thickness_m: float = 0.012
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`quad_body_segments`' quadrotor as one mesh (vertices (V, 3) m, faces (F, 3)),
    for a batched mesh that draws a whole swarm as one scene node: two diagonal arms and a
    nose as thin bars, a flat disc at each motor."""
    a = arm_m / math.sqrt(2.0)
    half = thickness_m / 2.0
    parts = []
    for start, end in (((a, a), (-a, -a)), ((a, -a), (-a, a)), ((0.0, 0.0), (arm_m * 0.8, 0.0))):
        p, q = np.asarray(start), np.asarray(end)
        along = (q - p) / np.linalg.norm(q - p)
        side = np.array([-along[1], along[0]]) * half
        parts.append(_prism(np.array([p - side, q - side, q + side, p + side]), -half, half))
    angles = np.linspace(0.0, 2.0 * math.pi, rotor_sides, endpoint=False)
    disc = np.column_stack([np.cos(angles), np.sin(angles)]) * rotor_radius_m
    for m in ((a, a), (-a, -a), (a, -a), (-a, a)):
        parts.append(_prism(disc + np.asarray(m), -half / 2.0, half / 2.0))
    vertices, faces, base = [], [], 0
    for v, f in parts:
        vertices.append(v)
        faces.append(f + base)
        base += len(v)
    return np.vstack(vertices).astype(np.float32), np.vstack(faces).astype(np.int32)


def quad_segments(pos_world_m: Sequence[float], quat_wxyz: Sequence[float], arm_m: float = 0.15) -> np.ndarray:
    """:func:`quad_body_segments` posed in the world: R(q) x + p, shape (K, 2, 3), m."""
    body = quad_body_segments(arm_m)
    return body @ quat_matrix(quat_wxyz).T + np.asarray(pos_world_m, dtype=float)


def edge_state(
    from_id: int, to_id: int, *, configured: bool, wires: set[tuple[int, int]], alive_agents: set[int]
) -> Optional[EdgeState]:
    """What the liveliness tokens say of edge ``from_id -> to_id`` (None: nothing to draw).

    wired: agent ``to_id`` holds ``wire/<from>/<to>`` and both agents are alive; down: the
    config has the edge but it is not wired, or an endpoint is not alive; unconfigured:
    wired although the config does not have it (an edit on its way)."""
    wired = (from_id, to_id) in wires
    ends_alive = from_id in alive_agents and to_id in alive_agents
    if wired and ends_alive:
        return "wired" if configured else "unconfigured"
    return "down" if configured else None


def arrow_points(
    p_from_m: Sequence[float], p_to_m: Sequence[float], *, clearance_m: float, lateral_m: float = 0.0
) -> Optional[np.ndarray]:
    """Start and end (2, 3) of an arrow from one UAV to another, m, or None if they are
    closer than twice the clearance.

    Both ends are pulled in by ``clearance_m`` so the arrow does not pierce the markers;
    ``lateral_m`` shifts it sideways (horizontal normal to its direction, to the right of
    travel seen from above), so j -> i and i -> j sit side by side."""
    # (scalar arithmetic: on 3-vectors numpy's per-call overhead is most of the cost, and
    # the bridges draw every edge at every poll)
    ax, ay, az = float(p_from_m[0]), float(p_from_m[1]), float(p_from_m[2])
    bx, by, bz = float(p_to_m[0]), float(p_to_m[1]), float(p_to_m[2])
    dx, dy, dz = bx - ax, by - ay, bz - az
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if length <= 2.0 * clearance_m:
        return None
    ux, uy, uz = dx / length, dy / length, dz / length
    n = math.sqrt(uy * uy + ux * ux)  # |u x z|, the side (uy, -ux, 0) before it is made unit
    sx, sy = (uy / n, -ux / n) if n > 1e-9 else (1.0, 0.0)
    shift = (sx * lateral_m, sy * lateral_m, 0.0)
    cx, cy, cz = ux * clearance_m, uy * clearance_m, uz * clearance_m
    return np.array(
        [
            [ax + cx + shift[0], ay + cy + shift[1], az + cz + shift[2]],
            [bx - cx + shift[0], by - cy + shift[1], bz - cz + shift[2]],
        ]
    )


def config_edge_arrows(
    edges: set[tuple[int, int]],
    positions_m: Mapping[int, Sequence[float]],
    faulted: set[tuple[int, int]],
    *,
    clearance_m: float = 0.25,
    lateral_m: float = 0.06,
) -> list[tuple[int, np.ndarray, bool]]:
    """The bridges' edge arrows (``corral foxglove``, ``corral ros2``): for each edge (j, i)
    of ``edges`` in sorted order, (its index k in that order, the start and end (2, 3) of its
    arrow j -> i as :func:`arrow_points` makes it, j -> i and i -> j side by side, whether
    it is in ``faulted``); an edge whose ends have no position, or are too close for an
    arrow, is left out (its index with it)."""
    out = []
    for k, (j, i) in enumerate(sorted(edges)):
        if j not in positions_m or i not in positions_m:
            continue
        lateral = lateral_m if (i, j) in edges else 0.0
        pts = arrow_points(positions_m[j], positions_m[i], clearance_m=clearance_m, lateral_m=lateral)
        if pts is not None:
            out.append((k, pts, (j, i) in faulted))
    return out


def edge_arrow_points(
    positions_m: Mapping[int, Sequence[float]],
    edges: Mapping[tuple[int, int], EdgeState],
    *,
    clearance_m: float = 0.25,
    lateral_m: float = 0.06,
) -> dict[tuple[int, int], np.ndarray]:
    """Start and end (2, 3) of each edge's arrow, m, by edge, in edge order.

    Edges whose endpoints have no position yet, or are too close, are left out; an edge
    whose reverse is also in ``edges`` is shifted sideways by ``lateral_m``."""
    out = {}
    for j, i in sorted(edges):
        if j not in positions_m or i not in positions_m:
            continue
        lateral = lateral_m if (i, j) in edges else 0.0
        pts = arrow_points(positions_m[j], positions_m[i], clearance_m=clearance_m, lateral_m=lateral)
        if pts is not None:
            out[(j, i)] = pts
    return out


def edge_arrows(
    positions_m: Mapping[int, Sequence[float]],
    edges: Mapping[tuple[int, int], EdgeState],
    *,
    clearance_m: float = 0.25,
    lateral_m: float = 0.06,
) -> tuple[np.ndarray, np.ndarray]:
    """Arrows (N, 2, 3) and their colours (N, 3) uint8 for ``{(from, to): state}``
    (:func:`edge_arrow_points`, coloured by :data:`EDGE_COLOURS`)."""
    arrows = edge_arrow_points(positions_m, edges, clearance_m=clearance_m, lateral_m=lateral_m)
    return arrow_arrays(arrows, edges, arrows)


def arrow_arrays(
    arrows: Mapping[tuple[int, int], np.ndarray],
    edges: Mapping[tuple[int, int], EdgeState],
    chosen: Collection[tuple[int, int]],
    colours: Mapping[str, Rgb] = EDGE_COLOURS,
) -> tuple[np.ndarray, np.ndarray]:
    """The arrows of :func:`edge_arrow_points` whose edge is in ``chosen``, (N, 2, 3), and
    their colours by state from ``colours``, (N, 3) uint8, in edge order."""
    picked = [e for e in arrows if e in chosen]
    if not picked:
        return np.zeros((0, 2, 3)), np.zeros((0, 3), dtype=np.uint8)
    return np.stack([arrows[e] for e in picked]), np.asarray([colours[edges[e]] for e in picked], dtype=np.uint8)


def dashes(segments_m: np.ndarray, *, dash_m: float = 0.1, gap_m: float = 0.06) -> np.ndarray:
    """Each segment of ``segments_m`` (N, 2, 3) cut into dashes of ``dash_m`` with gaps of
    ``gap_m`` from its start (the last dash may be shorter), shape (M, 2, 3), m."""
    out = []
    for a, b in np.asarray(segments_m, dtype=float).reshape(-1, 2, 3):
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        u = (b - a) / length
        starts = np.arange(0.0, length, dash_m + gap_m)
        ends = np.minimum(starts + dash_m, length)
        out.extend(np.stack([a + u * s0, a + u * s1]) for s0, s1 in zip(starts, ends))
    return np.stack(out) if out else np.zeros((0, 2, 3))


class Trail:
    """Positions of one UAV over the last ``length_s`` seconds of simulation time.

    Not thread-safe on its own (the dashboard's model holds a lock around it)."""

    def __init__(self, length_s: float = 4.0) -> None:
        self.length_s = length_s
        self._points: deque[tuple[float, Vec3]] = deque()

    def append(self, t_s: float, pos_m: Sequence[float]) -> None:
        """Add a sample; time going backwards (a new run) clears the trail first."""
        if self._points and t_s < self._points[-1][0]:
            self._points.clear()
        self._points.append((t_s, (float(pos_m[0]), float(pos_m[1]), float(pos_m[2]))))
        while self._points and self._points[0][0] < t_s - self.length_s:
            self._points.popleft()

    def __len__(self) -> int:
        return len(self._points)

    def points(self) -> np.ndarray:
        """(M, 3), oldest first, m."""
        if not self._points:
            return np.zeros((0, 3))
        return np.array([p for _, p in self._points])

    def segments(self) -> np.ndarray:
        """(M - 1, 2, 3) consecutive pairs, m."""
        pts = self.points()
        if len(pts) < 2:
            return np.zeros((0, 2, 3))
        return np.stack([pts[:-1], pts[1:]], axis=1)


def trail_segments(trails: Sequence[np.ndarray], colours: Sequence[Rgb]) -> tuple[np.ndarray, np.ndarray]:
    """All trails as one set of line segments (N, 2, 3) with per-point colours (N, 2, 3),
    each trail fading from white (oldest) to its UAV colour (newest)."""
    seg_list, col_list = [], []
    for pts, rgb in zip(trails, colours):
        if len(pts) < 2:
            continue
        seg_list.append(np.stack([pts[:-1], pts[1:]], axis=1))
        fade = np.linspace(0.15, 1.0, len(pts))[:, None]
        c = 255.0 - fade * (255.0 - np.asarray(rgb, dtype=float))
        col_list.append(np.stack([c[:-1], c[1:]], axis=1))
    if not seg_list:
        return np.zeros((0, 2, 3)), np.zeros((0, 2, 3), dtype=np.uint8)
    return np.concatenate(seg_list), np.concatenate(col_list).round().astype(np.uint8)

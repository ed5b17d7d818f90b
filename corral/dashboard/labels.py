"""Which labels the dashboard's scene shows: as many as fit without two overlapping on screen.

Pure (numpy only). Every label is a box on the canvas about its anchor's projection, as
viser draws it (:func:`label_box_px`: a 12 px em, anchored at its bottom centre or top
centre). :func:`pick_labels` walks the candidates in priority order and keeps each one
whose box, with :data:`GAP_PX` around it, meets no box kept before it and lies on the
canvas; the rest are hidden. :func:`label_priority` is the UAVs' order: the UAV picked in
the page, the UAVs nearest to a wall and farthest from the mean β (the extremes an
operator watches), then every other UAV by id; the dashboard offers the mean and predicted
β's labels after them, and keeps at most :data:`MAX_UAV_LABELS` UAV labels. So with 4 UAVs
every UAV's label is shown, and with 64 a dozen or so are, never on top of each other from
the camera they were picked for.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Literal, NamedTuple, Optional

import numpy as np

from corral import scene

Anchor = Literal["bottom-center", "top-center"]
EM_PX = 12.0  # viser's screen-size labels: a 12 CSS px em at font scale 1
CHAR_PX = 0.62 * EM_PX  # a character of its sans-serif font, at most (digits and capitals about 0.6 em)
HEIGHT_PX = 1.5 * EM_PX  # a line, with the label's background padding
PAD_PX = 0.5 * EM_PX  # the background's padding either side
GAP_PX = 4.0  # at least this between two labels' boxes
MAX_UAV_LABELS = 16  # UAV labels shown at most


class Label(NamedTuple):
    """A label the scene may show: ``key`` names it, ``anchor_m`` is where it is anchored
    (world frame, m), ``text`` what it says, ``anchor`` which side of its box is there;
    ``counted`` False: not counted against :func:`pick_labels`' limit."""

    key: Hashable
    anchor_m: tuple[float, float, float]
    text: str
    anchor: Anchor = "bottom-center"
    counted: bool = True


def label_box_px(anchor_px: Sequence[float], text: str, anchor: Anchor = "bottom-center") -> np.ndarray:
    """(x0, y0, x1, y1), canvas pixels (y down), of a label anchored at ``anchor_px``."""
    x, y = float(anchor_px[0]), float(anchor_px[1])
    half = (len(text) * CHAR_PX + 2.0 * PAD_PX) / 2.0
    top = y - HEIGHT_PX if anchor == "bottom-center" else y
    return np.array([x - half, top, x + half, top + HEIGHT_PX])


def overlap(a: np.ndarray, b: np.ndarray, gap_px: float = 0.0) -> bool:
    """True if boxes ``a`` and ``b`` (x0, y0, x1, y1), each grown by ``gap_px`` / 2, meet."""
    g = gap_px / 2.0
    return bool(a[0] - g < b[2] + g and b[0] - g < a[2] + g and a[1] - g < b[3] + g and b[1] - g < a[3] + g)


def pick_labels(
    labels: Sequence[Label],
    camera: tuple[scene.Vec3, scene.Vec3, scene.Vec3],
    size_px: tuple[float, float],
    *,
    fov_rad: float = scene.CAMERA_FOV_RAD,
    limit: Optional[int] = None,
) -> list[Hashable]:
    """Keys of the labels to show, in ``labels``' order: each kept one's box (grown by
    :data:`GAP_PX`) meets no box kept before it, and lies on the canvas in front of the
    camera; at most ``limit`` of those ``counted``."""
    if not labels:
        return []
    anchors = np.array([lab.anchor_m for lab in labels], dtype=float)
    px = scene.project_px(anchors, camera, size_px, fov_rad=fov_rad)
    position, look_at, _ = (np.asarray(v, dtype=float) for v in camera)
    forward = look_at - position
    in_front = (anchors - position) @ forward > 0.0
    w, h = size_px
    kept: list[np.ndarray] = []
    keys = []
    counted = 0
    for lab, p, front in zip(labels, px, in_front):
        if limit is not None and lab.counted and counted >= limit:
            continue
        box = label_box_px(p, lab.text, lab.anchor)
        if not front or not np.all(np.isfinite(box)) or box[0] < 0 or box[1] < 0 or box[2] > w or box[3] > h:
            continue
        if any(overlap(box, other, GAP_PX) for other in kept):
            continue
        kept.append(box)
        keys.append(lab.key)
        counted += lab.counted
    return keys


def label_priority(
    ids: Sequence[int],
    betas_m: Mapping[int, Sequence[float]],
    margins_m: Mapping[int, float],
    *,
    picked: Optional[int] = None,
) -> list[int]:
    """The UAVs in the order their labels are wanted: ``picked``, the one nearest a wall
    (smallest ``margins_m``), the one farthest from the mean beta, then every other by id."""
    order: list[int] = []

    def add(i: Optional[int]) -> None:
        if i is not None and i in ids and i not in order:
            order.append(i)

    add(picked)
    if margins_m:
        add(min(margins_m, key=lambda i: (margins_m[i], i)))
    if betas_m:
        b = {i: np.asarray(v, dtype=float) for i, v in betas_m.items()}
        mean = np.mean(list(b.values()), axis=0)
        add(max(b, key=lambda i: (float(np.linalg.norm(b[i] - mean)), -i)))
    for i in ids:
        add(i)
    return order

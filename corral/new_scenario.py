"""Scenario files for swarms of any size: N UAVs, a graph kind, an offset kind, a box that holds them.

:func:`scenario_text` writes the TOML of a scenario that ``corral check`` accepts: the UAVs on
a grid near the floor (1.2 m apart), each with a formation offset, references in the middle
of the box (in p-bar, as the paper writes them), the paper's clock (100 Hz control, 2 ms
physics) unless told otherwise, and a box that holds the grid, the offsets and a margin.
``corral new`` prints or writes it; the benches and the scale tests use it.

Graph kinds (:data:`GRAPHS`; an edge j -> i means i hears j):

- ``ring``: k -> k + 1, weight 1 (a directed ring: a spanning tree, 1-robust at most);
- ``ring-chords``: the ring and, from every even k, a chord k -> k + N / 3 of weight 0.5
  (the benches' graph);
- ``complete``: every j -> i, weight 1 (N (N - 1) edges: meant for small N);
- ``random``: the ring (so a spanning tree) and each other pair j -> i with probability
  ``3 / N`` (about three in-neighbours each), weights 0.5 to 2, from ``seed``;
- ``circulant``: i hears its ``degree`` nearest on each side (i +- 1 ... i +- degree), weight
  1: an undirected circulant, which is ``degree``-robust and more for N large enough (what
  W-MSR asks of a graph; ``corral check`` computes it up to 20 UAVs).

Offset kinds (:data:`OFFSETS`): ``circle`` (radius 1 m, 0.2 rad/s, phases spread around it:
a turning ring formation), ``constant`` (each UAV's grid position about the centre: a fixed
formation, so the swarm meets at one point and keeps its grid), ``none`` (every UAV to one point).
"""

from __future__ import annotations

import math
import random
from typing import Optional

GRAPHS = ("ring", "ring-chords", "complete", "random", "circulant")
OFFSETS = ("circle", "constant", "none")
SPACING_M = 1.2  # between grid neighbours
CIRCLE_RADIUS_M, CIRCLE_RATE_RAD_S = 1.0, 0.2
HEIGHT_M = 4.0  # the box's height
START_Z_M = 0.3


def _bernoulli_indices(draw: random.Random, count: int, p: float) -> list[int]:
    """The indices 0 .. count - 1 each kept with probability ``p``, in order: the gaps between
    kept ones are geometric, so the cost is the number kept, not ``count``."""
    if p >= 1.0:
        return list(range(count))
    out, k, log_q = [], -1, math.log1p(-p)
    while True:
        k += 1 + int(math.log(1.0 - draw.random()) / log_q)
        if k >= count:
            return out
        out.append(k)


def edges_of(n: int, graph: str, *, seed: Optional[int] = None, degree: int = 2) -> dict[tuple[int, int], float]:
    """(j, i) -> weight over the scenario indices 0 .. n - 1 (see the module docstring)."""
    if graph not in GRAPHS:
        raise ValueError(f"graph {graph!r}: one of {', '.join(GRAPHS)}")
    ring = {(k, (k + 1) % n): 1.0 for k in range(n)} if n > 1 else {}
    if graph == "ring":
        return ring
    if graph == "ring-chords":
        chords = {(k, (k + n // 3) % n): 0.5 for k in range(0, n, 2)} if n > 3 else {}
        return {e: w for e, w in {**ring, **chords}.items() if e[0] != e[1]}
    if graph == "complete":
        return {(j, i): 1.0 for i in range(n) for j in range(n) if i != j}
    if graph == "random":
        draw = random.Random(seed)
        p = min(1.0, 3.0 / n)
        extra = {}
        for i in range(n):  # (per UAV, its in-neighbours drawn by geometric skips: O(n) in all, not n^2)
            for c in _bernoulli_indices(draw, n - 1, p):
                extra[c if c < i else c + 1, i] = round(draw.uniform(0.5, 2.0), 3)
        return {**extra, **ring}
    if not 1 <= degree <= max(1, (n - 1) // 2):
        raise ValueError(f"circulant degree {degree} for {n} UAVs: between 1 and {max(1, (n - 1) // 2)}")
    return {((i + d) % n, i): 1.0 for i in range(n) for s in (1, -1) for d in range(s, s * (degree + 1), s)}


def scenario_text(
    n: int,
    *,
    graph: str = "ring-chords",
    offset: str = "circle",
    seed: Optional[int] = None,
    degree: int = 2,
    name: Optional[str] = None,
    duration_s: float = 30.0,
    control_rate_hz: float = 100.0,
    physics_dt_s: float = 0.002,
    share_delay_ticks: int = 0,
) -> str:
    """The TOML text of an ``n``-UAV scenario (see the module docstring); ``share_delay_ticks``:
    its ``[clock]`` field (written when not 0)."""
    if n < 1:
        raise ValueError(f"{n} UAVs: at least 1")
    if offset not in OFFSETS:
        raise ValueError(f"offset {offset!r}: one of {', '.join(OFFSETS)}")
    edges = edges_of(n, graph, seed=seed, degree=degree)
    side = math.ceil(math.sqrt(n))
    half = 0.5 * SPACING_M * side + 2.0  # the grid and a margin that holds a circle offset's reach
    name = name or f"{graph}-{n}"
    lines = [
        f"# {n} UAVs, graph {graph}{f' (seed {seed})' if graph == 'random' else ''}, offsets {offset}: corral new",
        f'name = "{name}"',
        f'description = "{n} UAVs, {graph} graph, {offset} offsets, box [{-half:g}, {half:g}]^2 x [0, {HEIGHT_M:g}] m"',
        f"duration_s = {duration_s!r}",
        "",
        "[clock]",
        f"physics_dt_s = {physics_dt_s!r}",
        f"control_rate_hz = {control_rate_hz!r}",
        *([f"share_delay_ticks = {share_delay_ticks}"] if share_delay_ticks else []),
        "",
        "[box]",
        f"x = [{-half!r}, {half!r}]",
        f"y = [{-half!r}, {half!r}]",
        f"z = [0.0, {HEIGHT_M!r}]",
    ]
    for k in range(n):
        x, y = SPACING_M * (k % side - (side - 1) / 2), SPACING_M * (k // side - (side - 1) / 2)
        phase = 2 * math.pi * k / n
        if offset == "circle":
            dx, dy = CIRCLE_RADIUS_M * math.cos(phase), CIRCLE_RADIUS_M * math.sin(phase)
            off = (
                f'{{ kind = "circle", radius = {CIRCLE_RADIUS_M!r}, rate = {CIRCLE_RATE_RAD_S!r}, phase = {phase!r} }}'
            )
        elif offset == "constant":
            dx, dy = x, y
            off = f'{{ kind = "constant", value = [{x!r}, {y!r}, 0.0] }}'
        else:
            dx, dy, off = 0.0, 0.0, None
        lines += ["", "[[uav]]", f"id = {k + 1}", f"position = [{x + dx!r}, {y + dy!r}, {START_Z_M!r}]"]
        if off is not None:
            lines.append(f"offset = {off}")
        lines.append(f"reference = [{x / half!r}, {y / half!r}, {0.5 + 0.5 * (k % 3) / 3!r}]")
    for (j, i), w in edges.items():
        lines += ["", "[[edge]]", f"from = {j + 1}", f"to = {i + 1}", f"weight = {w!r}"]
    return "\n".join(lines) + "\n"

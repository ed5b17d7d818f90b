"""Pure text and edits behind the dashboard's panels: no viser, no zenoh.

- markdown of the status panel (sim time, real-time factor, clock, the flight's events:
  flips and ground contact; every process alive or not with its message counts), of the
  per-UAV table, of the "who hears whom" table and of the graph's robustness;
- the topology editor's candidate edges;
- the formation editor: :class:`Formation` read from a configuration, and the offsets of
  a :class:`corral.messages.SetOffset` built from one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from corral import graph as g
from corral.config import offset_for_time
from corral.dashboard.fault_panel import liars_markdown
from corral.dashboard.state import ProcessRow, Snapshot
from corral.messages import Config, EdgeWeight
from corral.metrics import margin
from corral.offsets import CircleOffset, ConstantOffset, Offset, offset_at, settled
from corral.scene import EdgeState
from corral.theory import robustness as rb
from corral.watchdog import FLOWN

Vec3 = tuple[float, float, float]
FormationKind = Literal["circle", "constant", "none"]
EDGE_WORDS = {"wired": "wired", "down": "**down**", "unconfigured": "unwiring"}
ALL_PAIRS_UP_TO = 5  # with at most this many UAVs every ordered pair gets a toggle
UAV_ROWS = 12  # the UAV table's rows a page
PROCESS_ROWS = 12  # past this many agents, the process table sums them up and lists only those in trouble


def _num(x: Optional[float], fmt: str = ".2f", unit: str = "") -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:{fmt}}{unit}"


def _vec(v: Optional[Sequence[float]]) -> str:
    return "–" if v is None else "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def events_markdown(snap: Snapshot) -> str:
    """The flight's events from the plant's status, in the verdict's words (corral.verdict):
    each flip with its UAV and time, each ground contact; ``none`` while there are none."""
    parts = [f"UAV {i} flipped at {t:.2f} s" for i, t in sorted((snap.flipped_at_s or {}).items())]
    parts += [
        f"UAV {i} at the box's {c.bound} from {c.since_s:.2f} s" for i, c in sorted((snap.ground_contact or {}).items())
    ]
    if snap.flipped_at_s is None:
        return "**events** – (no status from the plant yet)"
    return "**events** none" if not parts else "**events** ⚠ **" + " · ".join(parts) + "**"


def status_markdown(snap: Snapshot, *, clock: str, swarm: str) -> str:
    """Sim time, real-time factor, clock mode, config versions, the swarm's figures, the
    flight's events (flips, ground contact) and the liars in force."""
    rtf = snap.real_time_factor
    rtf_text = "–" if rtf is None else ("paused or stalled" if rtf == 0.0 else f"{rtf:.2f}×")
    lines = [
        f"**swarm** `{swarm}` · **clock** {clock}",
        f"**sim time** {_num(snap.t_s, '.2f', ' s')} · **real-time factor** {rtf_text}",
        f"**config** v{snap.config.version} (adopted by the plant: v{_num(snap.adopted_version, 'd')})"
        + (" · *no spanning tree (forced)*" if snap.config.forced else ""),
        f"**spread** {_num(None if snap.spread_m is None else snap.spread_m * 100, '.2f', ' cm')} · "
        f"**min margin** {_num(snap.margin_m, '.3f', ' m')}",
        f"**mean β** {_vec(snap.mean_beta_m)} m",
        f"**predicted β** {_vec(snap.predicted_beta_m)} m"
        + ("" if snap.predicted_valid else " (*for the scenario's graph only: the graph was edited*)"),
        events_markdown(snap),
        liars_markdown(snap.config),
    ]
    return "  \n".join(lines)


def _process_cells(r: ProcessRow, vehicle_on_agent: bool) -> tuple[tuple[str, str, str, str], int]:
    """A process's cells after "alive" (sent, received, rejected, governor) and how many
    messages it dropped."""
    s = r.status
    if s is None:
        return ("–", "–", "–", "–"), 0
    stale = r.status_age_s is not None and r.status_age_s > 3.0
    reasons: dict[str, int] = {}
    for by_reason in s.rejected.values():
        for reason, n in by_reason.items():
            reasons[reason] = reasons.get(reason, 0) + n
    dropped = max(s.malformed, sum(reasons.values()))
    commonest = f" ({max(reasons, key=reasons.__getitem__)})" if reasons else ""
    vehicle = (
        ""
        if r.role != "agent"
        else "onboard"
        if not vehicle_on_agent
        else f"{s.governor_active_s:.1f} / {s.saturated_ticks}"
    )
    return (str(s.sent), str(s.received), f"{dropped}{commonest}" + (" (old)" if stale else ""), vehicle), dropped


def processes_markdown(
    rows: Sequence[ProcessRow],
    *,
    dashboard_malformed: int = 0,
    vehicle_on_agent: bool = True,
    max_agents: int = PROCESS_ROWS,
) -> str:
    """One row per process: alive (liveliness token), its last status message's counts
    (rejected: every message it dropped, malformed or not valid, with the commonest reason),
    and for an agent how long its governor has shaped the demand and how many ticks saturated
    (``vehicle_on_agent`` False, tracking onboard: the vehicle's loops have those, not the
    agent: "onboard"). More than ``max_agents`` agents: one row sums them up, and only those
    down or dropping messages are listed (at most ``max_agents``)."""
    out = ["| process | alive | sent | received | rejected | governor s / saturated |", "|---|---|---|---|---|---|"]
    total = 0
    agents = [r for r in rows if r.role == "agent"]
    summed = len(agents) > max_agents
    trouble: list[str] = []
    sums = [0, 0, 0]
    for r in rows:
        cells, dropped = _process_cells(r, vehicle_on_agent)
        total += dropped
        line = f"| {r.role} {r.ident} | {'yes' if r.alive else '**no**'} | {' | '.join(cells)} |"
        if not (summed and r.role == "agent"):
            out.append(line)
            continue
        if r.status is not None:
            sums[0], sums[1], sums[2] = sums[0] + r.status.sent, sums[1] + r.status.received, sums[2] + dropped
        if not r.alive or dropped:
            trouble.append(line)
    if summed:
        alive = sum(r.alive for r in agents)
        out.append(
            f"| **agents ({len(agents)})** | {alive} of {len(agents)} | {sums[0]} | {sums[1]} | {sums[2]} | "
            f"{'onboard' if not vehicle_on_agent else ''} |"
        )
        out += trouble[:max_agents]
        if len(trouble) > max_agents:
            out.append(f"| … {len(trouble) - max_agents} more agents down or dropping | | | | | |")
    out.append("")
    out.append(f"Messages dropped (malformed or not valid): **{total}** (from the processes' status messages)")
    return "\n".join(out)


SORTS = ("id", "margin", "off the mean", "watchdog")  # the UAV table's orders


def _cvec(v: Optional[Sequence[float]]) -> str:
    """A vector compactly: ``-1.45 0.19 3.59`` (a table cell that does not wrap)."""
    return "–" if v is None else " ".join(f"{x:.2f}" for x in v)


def uav_margins(snap: Snapshot, bounds) -> dict[int, float]:
    """Each UAV's distance of beta to the box, m (UAVs with no beta, or no bounded axis: absent)."""
    out = {}
    for i, b in snap.betas_m.items():
        m = margin([b], bounds)
        if m is not None:
            out[i] = m
    return out


def _off_mean(snap: Snapshot) -> dict[int, float]:
    if snap.mean_beta_m is None:
        return {}
    mean = snap.mean_beta_m
    return {i: math.dist(b, mean) for i, b in snap.betas_m.items()}


def swarm_markdown(snap: Snapshot, ids: Sequence[int], bounds) -> str:
    """One line for the whole swarm: UAVs, agents down, the worst margin and the farthest
    beta from the mean (with their UAVs), UAVs on a failsafe step, processes down."""
    margins, off = uav_margins(snap, bounds), _off_mean(snap)
    down = [i for i in ids if f"agent/{i}" not in snap.alive]
    worst = min(margins, key=lambda i: (margins[i], i)) if margins else None
    far = max(off, key=lambda i: (off[i], -i)) if off else None
    failsafe = sorted(i for i, step in (snap.watchdog or {}).items() if step not in FLOWN)
    procs_down = [r for r in snap.processes or () if not r.alive]
    parts = [
        f"**{len(ids)} UAVs**",
        "agents down " + (f"**{len(down)}** ({_ids(down)})" if down else "0"),
        "worst margin " + ("–" if worst is None else f"{margins[worst]:.3f} m (UAV {worst})"),
        "farthest from mean β " + ("–" if far is None else f"{off[far]:.2f} m (UAV {far})"),
        "on a failsafe step " + (f"**{len(failsafe)}** ({_ids(failsafe)})" if failsafe else "0"),
        "processes down " + (f"**{len(procs_down)}**" if procs_down else "0"),
    ]
    return " · ".join(parts)


def _ids(ids: Sequence[int], most: int = 6) -> str:
    shown = ", ".join(str(i) for i in list(ids)[:most])
    return shown + (f" and {len(ids) - most} more" if len(ids) > most else "")


def uav_order(snap: Snapshot, ids: Sequence[int], bounds, sort: str = "id") -> list[int]:
    """The UAVs in the table's order: by id; smallest margin first; farthest from the mean
    beta first; or those on a failsafe step first (then by id)."""
    if sort == "margin":
        m = uav_margins(snap, bounds)
        return sorted(ids, key=lambda i: (m.get(i, math.inf), i))
    if sort == "off the mean":
        off = _off_mean(snap)
        return sorted(ids, key=lambda i: (-off.get(i, -math.inf), i))
    if sort == "watchdog":
        steps = snap.watchdog or {}
        return sorted(ids, key=lambda i: (steps.get(i, "–") in FLOWN, i))
    return list(ids)


def parse_ids(text: str, ids: Sequence[int], *, most: int) -> tuple[int, ...]:
    """UAV ids from ``text`` ("3, 17 40": commas or spaces), in order, each once; ValueError
    naming what is wrong (not a number, not a UAV, more than ``most``)."""
    out: list[int] = []
    for word in text.replace(",", " ").split():
        try:
            i = int(word)
        except ValueError:
            raise ValueError(f"{word!r} is not a UAV id") from None
        if i not in ids:
            raise ValueError(f"no UAV {i} in this swarm")
        if i not in out:
            out.append(i)
    if len(out) > most:
        raise ValueError(f"at most {most} UAVs, not {len(out)}")
    return tuple(out)


def pages(n: int, rows: int = UAV_ROWS) -> int:
    return max(1, math.ceil(n / rows))


def uav_markdown(
    snap: Snapshot, ids: Sequence[int], *, bounds=None, sort: str = "id", page: int = 1, rows: int = UAV_ROWS
) -> str:
    """Per UAV: alive, position and beta (m), its margin to the box (m, with ``bounds``),
    and in realtime the step of the vehicle's watchdog it is flown on (corral.watchdog;
    anything but fly or onboard in bold). In ``sort`` order (:func:`uav_order`), ``rows``
    a page: page ``page`` (from 1) of :func:`pages`, with a line saying which rows these are."""
    watchdog = snap.watchdog
    margins = uav_margins(snap, bounds) if bounds is not None else None
    extra = [name for name, on in (("margin", margins is not None), ("watchdog", bool(watchdog))) if on]
    head = "| UAV | agent | p (m) | β (m) |" + "".join(f" {x} |" for x in extra)
    out = [head, "|---|---|---|---|" + "---|" * len(extra)]
    order = uav_order(snap, ids, bounds, sort)
    page = min(max(1, page), pages(len(order), rows))
    shown = order[(page - 1) * rows : page * rows]
    for i in shown:
        alive = "up" if f"agent/{i}" in snap.alive else "**down**"
        row = f"| UAV {i} | {alive} | {_cvec(snap.positions_m.get(i))} | {_cvec(snap.betas_m.get(i))} |"
        if margins is not None:
            row += f" {_num(margins.get(i), '.3f')} |"
        if watchdog:
            step = watchdog.get(i, "–")
            row += f" {step if step in FLOWN or step == '–' else f'**{step}**'} |"
        out.append(row)
    if len(order) > rows:
        first = (page - 1) * rows + 1
        last, n_pages = first + len(shown) - 1, pages(len(order), rows)
        out += ["", f"UAVs {first}–{last} of {len(order)}, by {sort} (page {page} of {n_pages})"]
    return "\n".join(out)


def hears_markdown(
    config: Config, edges: Mapping[tuple[int, int], EdgeState], ids: Sequence[int], *, only: Sequence[int] = ()
) -> str:
    """Who hears whom: per receiving UAV i (of ``only``, if given), its in-neighbours j with
    a_ij and the wiring."""
    out = ["| UAV | hears (a_ij) | wiring |", "|---|---|---|"]
    weights = {(e.from_id, e.to_id): e.weight for e in config.edges}
    for i in only or ids:
        ins = sorted(j for (j, to) in weights if to == i)
        extra = sorted(j for (j, to), st in edges.items() if to == i and st == "unconfigured")
        hears = ", ".join(f"{j} ({weights[(j, i)]:g})" for j in ins) or "*nobody*"
        wiring = ", ".join(f"{j} → {i} {EDGE_WORDS[edges.get((j, i), 'down')]}" for j in ins + extra) or "–"
        out.append(f"| {i} | {hears} | {wiring} |")
    return "\n".join(out)


ADJACENCY_RGB: dict[str, tuple[int, int, int]] = {
    "none": (255, 255, 255),
    "self": (215, 215, 215),
    "wired": (30, 160, 60),
    "down": (220, 40, 40),
    "unconfigured": (240, 150, 0),
}
ADJACENCY_PX = 320  # the matrix image's side, about (each cell a whole number of pixels)


def adjacency_rgb(
    config: Config, edges: Mapping[tuple[int, int], EdgeState], ids: Sequence[int], *, side_px: int = ADJACENCY_PX
) -> np.ndarray:
    """The graph as a matrix image (H, W, 3) uint8: row i (receiver), column j (sender), in
    the scenario's order; a configured edge j -> i green while wired, red while not, one no
    longer configured but still wired orange; the diagonal grey, a grid line every 5 UAVs."""
    n = len(ids)
    cell = max(1, side_px // max(1, n))
    index = {u: k for k, u in enumerate(ids)}
    grid = np.zeros((n, n), dtype=object)
    grid[:] = "none"
    for k in range(n):
        grid[k, k] = "self"
    for e in config.edges:
        if e.from_id in index and e.to_id in index:
            state = edges.get((e.from_id, e.to_id), "down")
            grid[index[e.to_id], index[e.from_id]] = "down" if state == "unconfigured" else state
    for (j, i), state in edges.items():
        if state == "unconfigured" and j in index and i in index:
            grid[index[i], index[j]] = "unconfigured"
    rgb = np.array([[ADJACENCY_RGB[c] for c in row] for row in grid], dtype=np.uint8).reshape(n, n, 3)
    image = np.repeat(np.repeat(rgb, cell, axis=0), cell, axis=1)
    if cell >= 3:
        for k in range(0, n + 1, 5):
            at = min(k * cell, n * cell - 1)
            image[at, :] = image[:, at] = (120, 120, 120)
    return image


def robustness_markdown(config: Config, ids: Sequence[int], f: int) -> str:
    """The graph in force's robustness (:mod:`corral.theory.robustness`) and whether ``[resilience]
    f`` is tolerated: f-local (2f+1-robust), f-total ((f+1, f+1)-robust); the two sets at
    fault when it is not; above the exact limit, the bound."""
    graph = g.Graph.of(ids, [(e.from_id, e.to_id, e.weight) for e in config.edges])
    t = rb.tolerance(graph, f)
    if t.robust is None:
        head = f"**robustness** not computed above {rb.EXACT_MAX_UAVS} UAVs (at most {t.bound}-robust)"
    else:
        assert t.rs is not None
        rs = f"({t.rs.r}, {t.rs.s})-robust" if t.rs.s else f"not ({t.rs.r}, 1)-robust"
        head = f"**robustness** {t.robust.r}-robust · {rs}"
    if f == 0:
        return head + " · **f** 0, the paper's law" + ("" if t.local_ok else " · **no spanning tree**")
    words = {True: "tolerated", False: "**not tolerated**", None: "not checked"}
    lines = [
        head,
        f"**f** {f}: {words[t.local_ok]} with up to f liars among any UAV's in-neighbours "
        f"(needs {2 * f + 1}-robust) · {words[t.total_ok]} with up to f in all (needs ({f + 1}, {f + 1})-robust)",
    ]
    if t.local_ok is False and t.robust is not None and t.robust.witness is not None:
        lines.append(f"neither of {rb.describe(t.robust.witness)} is {2 * f + 1}-reachable")
    return "  \n".join(lines)


def candidate_edges(ids: Sequence[int], *edge_sets: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Edges that get a toggle: every ordered pair for a small swarm, else the union of the
    given sets (scenario, presets, current config), sorted by receiver then sender."""
    pairs = {(j, i) for s in edge_sets for (j, i) in s}
    if len(ids) <= ALL_PAIRS_UP_TO:
        pairs |= {(j, i) for i in ids for j in ids if i != j}
    return sorted(pairs, key=lambda p: (p[1], p[0]))


@dataclass
class Formation:
    """The formation editor's fields. Circle: UAV k (0-based, scenario order) has phase
    ``phase_rad + k * phase_step_rad``; constant: one vector per UAV."""

    kind: FormationKind = "circle"
    radius_m: float = 1.0
    rate_rad_s: float = 0.0
    phase_rad: float = 0.0
    phase_step_rad: float = 0.0
    center_m: Vec3 = (0.0, 0.0, 0.0)
    constants_m: dict[int, Vec3] = field(default_factory=dict)


def settled_offsets(config: Config, ids: Sequence[int]) -> dict[int, Optional[Offset]]:
    """What every UAV's offset is (or is becoming, through a transition) under ``config``."""
    return {i: settled(offset_for_time(config.offsets.get(i), 0.0), math.inf) for i in ids}


def formation_of(config: Config, ids: Sequence[int], t_s: float = 0.0) -> Formation:
    """The editor's fields for ``config``: circle parameters from the first circle, and
    every UAV's offset at ``t_s`` as its constant (so circle -> constant freezes it)."""
    offsets = settled_offsets(config, ids)
    constants = {i: tuple(offset_at(o, t_s).value) for i, o in offsets.items()}
    circles = [(k, o) for k, o in enumerate(offsets.values()) if isinstance(o, CircleOffset)]
    if circles:
        (k0, c0) = circles[0]
        step = 0.0
        if len(circles) > 1:
            (k1, c1) = circles[1]
            step = (c1.phase - c0.phase) / (k1 - k0)
        kind: FormationKind = "circle" if len(circles) == len(ids) else "constant"
        return Formation(kind, c0.radius, c0.rate, c0.phase - k0 * step, step, tuple(c0.center), constants)
    kind = "constant" if any(isinstance(o, ConstantOffset) for o in offsets.values()) else "none"
    return Formation(kind, constants_m=constants)


def offsets_of(form: Formation, ids: Sequence[int]) -> dict[int, Optional[Offset]]:
    """The offsets of a SetOffset edit for every UAV from the editor's fields."""
    if form.kind == "circle":
        return {
            i: CircleOffset(
                radius=form.radius_m,
                rate=form.rate_rad_s,
                phase=form.phase_rad + k * form.phase_step_rad,
                center=tuple(form.center_m),
            )
            for k, i in enumerate(ids)
        }
    if form.kind == "constant":
        return {i: ConstantOffset(value=tuple(form.constants_m.get(i, (0.0, 0.0, 0.0)))) for i in ids}
    return {i: None for i in ids}


def edges_with_weights(config: Config, weights: Mapping[tuple[int, int], float]) -> tuple[EdgeWeight, ...]:
    """The configured edges with the weights from the editor (for a SetEdges edit)."""
    return tuple(
        EdgeWeight(e.from_id, e.to_id, float(weights.get((e.from_id, e.to_id), e.weight))) for e in config.edges
    )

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

from corral import graph as g
from corral.config import offset_for_time
from corral.dashboard.fault_panel import liars_markdown
from corral.dashboard.state import ProcessRow, Snapshot
from corral.messages import Config, EdgeWeight
from corral.offsets import CircleOffset, ConstantOffset, Offset, offset_at, settled
from corral.scene import EdgeState
from corral.theory import robustness as rb
from corral.watchdog import FLOWN

Vec3 = tuple[float, float, float]
FormationKind = Literal["circle", "constant", "none"]
EDGE_WORDS = {"wired": "wired", "down": "**down**", "unconfigured": "unwiring"}
ALL_PAIRS_UP_TO = 5  # with at most this many UAVs every ordered pair gets a toggle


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


def processes_markdown(
    rows: Sequence[ProcessRow], *, dashboard_malformed: int = 0, vehicle_on_agent: bool = True
) -> str:
    """One row per process: alive (liveliness token), its last status message's counts
    (rejected: every message it dropped, malformed or not valid, with the commonest reason),
    and for an agent how long its governor has shaped the demand and how many ticks saturated
    (``vehicle_on_agent`` False, tracking onboard: the vehicle's loops have those, not the
    agent: "onboard")."""
    out = ["| process | alive | sent | received | rejected | governor s / saturated |", "|---|---|---|---|---|---|"]
    total = 0
    for r in rows:
        s = r.status
        stale = r.status_age_s is not None and r.status_age_s > 3.0
        if s is None:
            cells = ("–", "–", "–", "–")
        else:
            reasons: dict[str, int] = {}
            for by_reason in s.rejected.values():
                for reason, n in by_reason.items():
                    reasons[reason] = reasons.get(reason, 0) + n
            dropped = max(s.malformed, sum(reasons.values()))
            total += dropped
            commonest = f" ({max(reasons, key=reasons.__getitem__)})" if reasons else ""
            vehicle = (
                ""
                if r.role != "agent"
                else "onboard"
                if not vehicle_on_agent
                else f"{s.governor_active_s:.1f} / {s.saturated_ticks}"
            )
            cells = (str(s.sent), str(s.received), f"{dropped}{commonest}" + (" (old)" if stale else ""), vehicle)
        out.append(f"| {r.role} {r.ident} | {'yes' if r.alive else '**no**'} | {' | '.join(cells)} |")
    out.append("")
    out.append(f"Messages dropped (malformed or not valid): **{total}** (from the processes' status messages)")
    return "\n".join(out)


def uav_markdown(snap: Snapshot, ids: Sequence[int]) -> str:
    """Per UAV: alive, position and beta (m), and in realtime the step of the vehicle's
    watchdog it is flown on (corral.watchdog; anything but fly or onboard in bold)."""
    watchdog = snap.watchdog
    out = [
        "| UAV | agent | p (m) | β (m) |" + (" watchdog |" if watchdog else ""),
        "|---|---|---|---|" + ("---|" if watchdog else ""),
    ]
    for i in ids:
        alive = "up" if f"agent/{i}" in snap.alive else "**down**"
        row = f"| UAV {i} | {alive} | {_vec(snap.positions_m.get(i))} | {_vec(snap.betas_m.get(i))} |"
        if watchdog:
            step = watchdog.get(i, "–")
            row += f" {step if step in FLOWN or step == '–' else f'**{step}**'} |"
        out.append(row)
    return "\n".join(out)


def hears_markdown(config: Config, edges: Mapping[tuple[int, int], EdgeState], ids: Sequence[int]) -> str:
    """Who hears whom: per receiving UAV i, its in-neighbours j with a_ij and the wiring."""
    out = ["| UAV | hears (a_ij) | wiring |", "|---|---|---|"]
    weights = {(e.from_id, e.to_id): e.weight for e in config.edges}
    for i in ids:
        ins = sorted(j for (j, to) in weights if to == i)
        extra = sorted(j for (j, to), st in edges.items() if to == i and st == "unconfigured")
        hears = ", ".join(f"{j} ({weights[(j, i)]:g})" for j in ins) or "*nobody*"
        wiring = ", ".join(f"{j} → {i} {EDGE_WORDS[edges.get((j, i), 'down')]}" for j in ins + extra) or "–"
        out.append(f"| {i} | {hears} | {wiring} |")
    return "\n".join(out)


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

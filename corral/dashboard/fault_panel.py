"""Pure logic of the dashboard's Faults tab: no viser, no zenoh.

The tab sets a delay (ms) and a loss probability on one edge j -> i of the graph in force,
or on every edge (``*``), by one :class:`corral.messages.SetFaults` edit holding the faults
in force (the newest configuration's ``faults``) with that edge's delay and loss replaced:

- :func:`with_edge_faults`: the faults in force without the edge's ``delay`` and ``loss``
  faults (whatever their window), plus a :class:`corral.faults.edge.DelayFault` if the delay is
  > 0 and a :class:`corral.faults.edge.LossFault` if the probability is > 0, both from time 0
  (so acting at once); the edge's other kinds (jitter, bursts, traces) and every other
  edge's faults stay. ``*`` names the faults of ``edge = "*"`` only, not each edge's own.
- :func:`without_edge_faults`: the faults in force without any fault of that edge (every
  kind): "Clear edge". "Clear all" is ``SetFaults(())``.

The supervisor validates the edit (``corral.config.check_faults_edit``: finite numbers,
delay in [0, 10 000] ms, probability in [0, 1], an edge of the graph in force) and its
reply is what the page shows; :func:`check_fields` refuses what is not a number before
anything is sent.

Drawing: :func:`acting_on_edges` says, per edge of the graph, what acts on it at a
simulation time (delays added, jitter, loss combined, bursts), :func:`edge_label` the
scene's label of a faulty edge. :func:`edges_markdown` is the tab's table: per edge, the
faults acting and the receiving agent's share age (its newest ``Status.share_age_s`` for
that in-neighbour: how old the share its last command used was).

Lies and link faults: :func:`lie_of` makes the :class:`corral.messages.Lie` edit of the
tab's fields (``corral fault RUN lie``'s), :func:`link_fault_of` the
:class:`corral.faults.link.LinkFault` of its link fields (``corral link``'s, to the
supervisor's ``fault/link``); :func:`liars_markdown` is the status panel's line of the
liars in force.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Optional

from corral.dashboard.state import ProcessRow
from corral.faults.edge import (
    EVERY_EDGE,
    BurstFault,
    DelayFault,
    EdgeFault,
    EdgeSpec,
    JitterFault,
    LossFault,
    TraceFault,
    describe,
    trace_delay_ms,
)
from corral.faults.link import LinkFault, LinkRequest
from corral.messages import Config, Lie
from corral.scenario import Adversary

EVERY_EDGE_CHOICE = "every edge (*)"
STALE_STATUS_S = 3.0  # a status older than this (wall s) is shown as old: its agent may be down


def edge_name(edge: tuple[int, int]) -> str:
    """``"1 → 2"``: the dropdown's and the tables' spelling of edge j -> i."""
    return f"{edge[0]} → {edge[1]}"


def faulted_edges(faults: Iterable[EdgeFault]) -> set[tuple[int, int]]:
    """The edges named by a fault (not ``*``)."""
    return {(int(f.edge[0]), int(f.edge[1])) for f in faults if f.edge != EVERY_EDGE}


def edge_choices(config: Config) -> tuple[str, ...]:
    """The edge dropdown: every edge, then the graph's edges and any edge a fault in force
    still names (so a fault left on a removed edge can be cleared), by receiver then sender."""
    edges = {(e.from_id, e.to_id) for e in config.edges} | faulted_edges(config.faults)
    return (EVERY_EDGE_CHOICE, *(edge_name(p) for p in sorted(edges, key=lambda p: (p[1], p[0]))))


def parse_choice(choice: str) -> EdgeSpec:
    """The edge of a dropdown entry: ``"*"`` or (j, i); ValueError for anything else."""
    if choice == EVERY_EDGE_CHOICE:
        return EVERY_EDGE
    parts = choice.split(" → ")
    if len(parts) != 2 or not all(p.isdigit() and p.isascii() for p in parts):
        raise ValueError(f"not an edge: {choice!r} (expected 'j → i' or {EVERY_EDGE_CHOICE!r})")
    return (int(parts[0]), int(parts[1]))


def _same_edge(fault: EdgeFault, edge: EdgeSpec) -> bool:
    if edge == EVERY_EDGE or fault.edge == EVERY_EDGE:
        return fault.edge == edge
    return tuple(fault.edge) == tuple(edge)


def check_fields(delay_ms: object, probability: object, *, stop_for_s: object = 0.0) -> Optional[str]:
    """Why the tab's fields cannot make a request before the supervisor is asked (None: they
    can; the ranges are the supervisor's to check, so its reason is the one shown; only
    "stop for" is checked here, >= 0, since 0 means "no for_s")."""
    fields = (("delay (ms)", delay_ms), ("loss probability", probability), ("stop for (s)", stop_for_s))
    for name, value in fields:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} must be a finite number, got {value!r}"
    if stop_for_s < 0.0:  # type: ignore[operator]
        return f"stop for (s) must be >= 0 (0: until Continue), got {stop_for_s!r}"
    return None


def with_edge_faults(
    faults: Sequence[EdgeFault], edge: EdgeSpec, *, delay_ms: float, probability: float
) -> tuple[EdgeFault, ...]:
    """The faults in force with ``edge``'s delay and loss replaced (see the module doc)."""
    kept = [f for f in faults if not (_same_edge(f, edge) and isinstance(f, (DelayFault, LossFault)))]
    spec: EdgeSpec = edge if edge == EVERY_EDGE else (int(edge[0]), int(edge[1]))
    if delay_ms != 0.0:
        kept.append(DelayFault(edge=spec, delay_ms=float(delay_ms)))
    if probability != 0.0:
        kept.append(LossFault(edge=spec, probability=float(probability)))
    return tuple(kept)


def without_edge_faults(faults: Sequence[EdgeFault], edge: EdgeSpec) -> tuple[EdgeFault, ...]:
    """The faults in force without any fault of ``edge`` (every kind)."""
    return tuple(f for f in faults if not _same_edge(f, edge))


def edge_fields(faults: Sequence[EdgeFault], edge: EdgeSpec) -> tuple[float, float]:
    """(delay_ms, probability) the tab shows for ``edge``: its own delay faults added and
    its loss faults combined (0, 0 without)."""
    delay = sum(f.delay_ms for f in faults if isinstance(f, DelayFault) and _same_edge(f, edge))
    keep = math.prod(1.0 - f.probability for f in faults if isinstance(f, LossFault) and _same_edge(f, edge))
    return float(delay), round(1.0 - keep, 12)


@dataclass(frozen=True)
class Acting:
    """What acts on one edge at one simulation time."""

    delay_ms: float = 0.0  # constant delays and traces, added
    jitter_ms: float = 0.0  # the jitters' half-widths, added
    loss: float = 0.0  # the probability that a share is lost to some loss fault
    burst: bool = False  # a Gilbert-Elliott loss acts too

    def __bool__(self) -> bool:
        return self.delay_ms > 0.0 or self.jitter_ms > 0.0 or self.loss > 0.0 or self.burst


def acting_on_edges(
    faults: Sequence[EdgeFault], edges: Iterable[tuple[int, int]], t_s: Optional[float]
) -> dict[tuple[int, int], Acting]:
    """Per edge of ``edges``, what its faults do at simulation time ``t_s`` (None: before
    the first state, taken as 0); edges on which nothing acts are left out."""
    t = 0.0 if t_s is None else t_s
    out = {}
    for j, i in edges:
        mine = [f for f in faults if f.applies_to(j, i) and f.active_at(t)]
        delay = sum(f.delay_ms for f in mine if isinstance(f, DelayFault))
        delay += sum(trace_delay_ms(f.points_ms, t) for f in mine if isinstance(f, TraceFault))
        keep = math.prod(1.0 - f.probability for f in mine if isinstance(f, LossFault))
        acting = Acting(
            delay_ms=float(delay),
            jitter_ms=float(sum(f.jitter_ms for f in mine if isinstance(f, JitterFault))),
            loss=1.0 - keep,
            burst=any(isinstance(f, BurstFault) for f in mine),
        )
        if acting:
            out[(j, i)] = acting
    return out


def acting_text(acting: Optional[Acting]) -> str:
    """``"500 ms · ±20 ms · loss 20 %"`` (``"–"``: nothing acts)."""
    if not acting:
        return "–"
    parts = []
    if acting.delay_ms > 0.0:
        parts.append(f"{acting.delay_ms:g} ms")
    if acting.jitter_ms > 0.0:
        parts.append(f"±{acting.jitter_ms:g} ms")
    if acting.loss > 0.0:
        parts.append(f"loss {100.0 * acting.loss:.3g} %")
    if acting.burst:
        parts.append("burst loss")
    return " · ".join(parts)


def edge_label(edge: tuple[int, int], acting: Acting) -> str:
    """The scene's label on a faulty edge: ``"1 → 2: 500 ms · loss 20 %"``."""
    return f"{edge_name(edge)}: {acting_text(acting)}"


def share_ages(rows: Iterable[ProcessRow]) -> dict[int, tuple[dict[int, float], bool]]:
    """Per agent id: its newest status's share ages (in-neighbour id -> s) and whether that
    status is old (an agent that stopped publishing: killed, stopped, or not yet back)."""
    out = {}
    for r in rows:
        if r.role == "agent" and r.ident.isdigit() and r.status is not None:
            stale = r.status_age_s is not None and r.status_age_s > STALE_STATUS_S
            out[int(r.ident)] = (dict(r.status.share_age_s), stale)
    return out


ROWS = 12  # past this many edges (or agents), the tables list only those that matter most


def edges_markdown(
    config: Config, rows: Iterable[ProcessRow], alive: Iterable[str], t_s: Optional[float], *, most: int = ROWS
) -> str:
    """The tab's table: per edge j -> i of the graph in force, the faults acting on it now
    and agent i's share age for j (s); then agent i's largest share age, per agent. More
    than ``most`` edges: those with a fault acting, then the oldest shares, ``most`` in
    all, and a line for the rest; the same for the agents (those down first)."""
    edges = sorted(((e.from_id, e.to_id) for e in config.edges), key=lambda p: (p[1], p[0]))
    acting = acting_on_edges(config.faults, edges, t_s)
    ages = share_ages(rows)
    up = set(alive)

    def age_of(j: int, i: int) -> float:
        got, _ = ages.get(i, ({}, False))
        return got.get(j, -1.0)

    shown = edges
    if len(edges) > most:
        shown = sorted(edges, key=lambda e: (e not in acting, -age_of(*e), e[1], e[0]))[:most]
        shown.sort(key=lambda p: (p[1], p[0]))
    out = ["| edge j → i | acting now | share age at i (s) |", "|---|---|---|"]
    for j, i in shown:
        got, stale = ages.get(i, ({}, False))
        age = "–" if j not in got else f"{got[j]:.2f}" + (" (old)" if stale else "")
        out.append(f"| {edge_name((j, i))} | {acting_text(acting.get((j, i)))} | {age} |")
    if len(shown) < len(edges):
        rest = [age_of(*e) for e in edges if e not in shown]
        oldest = max(rest)
        out.append(f"| … {len(rest)} more | nothing | {'–' if oldest < 0 else f'at most {oldest:.2f}'} |")
    agents = sorted({i for _, i in edges} | set(ages))

    def largest(i: int) -> float:
        got, _ = ages.get(i, ({}, False))
        return max(got.values()) if got else -1.0

    listed = agents
    if len(agents) > most:
        listed = sorted(agents, key=lambda i: (f"agent/{i}" in up, -largest(i), i))[:most]
        listed.sort()
    out += ["", "| agent | alive | largest share age (s) |", "|---|---|---|"]
    for i in listed:
        got, stale = ages.get(i, ({}, False))
        big = "–" if not got else f"{max(got.values()):.2f}" + (" (old)" if stale else "")
        out.append(f"| agent {i} | {'yes' if f'agent/{i}' in up else '**no**'} | {big} |")
    if len(listed) < len(agents):
        rest = [largest(i) for i in agents if i not in listed]
        oldest = max(rest)
        out.append(f"| … {len(rest)} more | yes | {'–' if oldest < 0 else f'at most {oldest:.2f}'} |")
    return "\n".join(out)


def faults_markdown(config: Config) -> str:
    """The faults in force, one line each (:func:`corral.faults.edge.describe`), with the version."""
    if not config.faults:
        return f"**Faults in force** (config v{config.version}): none"
    lines = [f"**Faults in force** (config v{config.version}, seed {config.fault_seed}):", ""]
    lines += [f"- {describe(f)}" for f in config.faults]
    return "\n".join(lines)


def process_choices(ids: Sequence[int], seen: Iterable[str] = ()) -> tuple[str, ...]:
    """The process dropdown: every agent (``agent/<i>``), then the router and the recorder
    if the run has them (the plant is left out: its death ends the run)."""
    names = set(seen)
    return (*(f"agent/{i}" for i in ids), *(r for r in ("router/0", "recorder/0") if r in names))


# -- lies and link faults --------------------------------------------------------------------------
LIE_KINDS = ("constant", "ramp", "noise", "frozen")  # corral fault lie --kind's


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def agent_id(target: str) -> int:
    """The UAV id of an ``agent/<i>`` dropdown entry; ValueError for anything else."""
    role, _, ident = target.partition("/")
    if role != "agent" or not (ident.isdigit() and ident.isascii()):
        raise ValueError(f"only an agent lies or has its link faulted here: agent/<i>, got {target!r}")
    return int(ident)


def lie_of(
    target: str,
    kind: str,
    *,
    value_m: Sequence[object] = (0.0, 0.0, 0.0),
    rate_m_s: Sequence[object] = (0.0, 0.0, 0.0),
    sigma_m: object = 0.0,
    seed: object = 0,
    start_s: object = 0.0,
    force: bool = False,
) -> Lie:
    """The :class:`corral.messages.Lie` of the tab's fields, as ``corral fault RUN lie TARGET
    --kind KIND`` makes it: only the field the kind needs (``value_m`` for constant,
    ``rate_m_s`` for ramp, ``sigma_m`` and ``seed`` for noise, none for frozen), ``start_s``
    0 for now (the supervisor starts a lie no earlier than the simulation time it is
    adopted at). ValueError, naming the field, for what is not a number; the supervisor
    checks the rest (a known UAV, sigma > 0, whether the graph and f tolerate it)."""
    uid = agent_id(target)
    if kind not in LIE_KINDS:
        raise ValueError(f"kind must be one of {', '.join(LIE_KINDS)}, got {kind!r}")
    start = _finite("start at (s)", start_s)
    if start < 0.0:
        raise ValueError(f"start at (s) must be >= 0 (0: now), got {start_s!r}")
    fields: dict[str, object] = {}
    if kind == "constant":
        fields["value_m"] = tuple(_finite("value (m)", v) for v in value_m)
    elif kind == "ramp":
        fields["rate_m_s"] = tuple(_finite("rate (m/s)", v) for v in rate_m_s)
    elif kind == "noise":
        fields["sigma_m"] = _finite("sigma (m)", sigma_m)
        if isinstance(seed, bool) or not isinstance(seed, (int, float)) or seed != int(seed) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        fields["seed"] = int(seed)
    return Lie(Adversary(id=uid, kind=kind, start_s=start, **fields), force=bool(force))  # type: ignore[arg-type]


def link_fault_of(
    target: str, *, delay_ms: object, jitter_ms: object, loss: object, stall_s: object = 0.0
) -> LinkFault:
    """The :class:`corral.faults.link.LinkFault` of "Set link": the delay, jitter and loss
    shown, and a stall from now if "stall for" > 0 (as ``corral link RUN TARGET --delay-ms D
    --jitter-ms J --loss P [--stall-s S]``). ValueError, naming the field, for what is not a
    number or a negative stall; the ranges are the proxy's to check (its reason is shown)."""
    agent_id(target)
    stall = _finite("stall for (s)", stall_s)
    if stall < 0.0:
        raise ValueError(f"stall for (s) must be >= 0 (0: none), got {stall_s!r}")
    request = LinkRequest(
        delay_ms=_finite("link delay (ms)", delay_ms),
        jitter_ms=_finite("link jitter (ms)", jitter_ms),
        loss=_finite("link loss", loss),
        stall_s=stall if stall > 0.0 else None,
    )
    return LinkFault(target, request)


def describe_lie(a: Adversary) -> str:
    """``"UAV 3: constant (0.00, 0.00, 1.00) m from 12.3 s"``: one liar, as the page shows it."""
    what = {
        "constant": lambda: " β = (" + ", ".join(f"{v:.2f}" for v in a.value_m or ()) + ") m",
        "ramp": lambda: " + (" + ", ".join(f"{v:.2f}" for v in a.rate_m_s or ()) + ") m/s · t",
        "noise": lambda: f" σ {a.sigma_m:g} m (seed {a.seed})",
        "frozen": lambda: "",
    }[a.kind]()
    return f"UAV {a.id}: {a.kind}{what} from {a.start_s:.1f} s"


def liars_markdown(config: Config) -> str:
    """The status panel's line of the liars in force (the newest configuration's adversaries:
    the scenario's ``[[adversary]]`` and live lies), ``none`` without."""
    if not config.adversaries:
        return "**liars** none"
    return "**liars** ⚠ " + " · ".join(describe_lie(a) for a in config.adversaries)

"""Edge faults: what can go wrong with the shares on one edge j -> i, as data.

A fault acts where agent i receives UAV j's share (:mod:`corral.faults.edge_line` turns these
specs into each share's arrival tick), in simulation time, so it is the same in
``corral sim`` and in ``corral up``. A scenario lists them as ``[[fault]]`` tables; the
command line's ``--edge-*`` flags add more; an edit (:class:`corral.messages.SetFaults`)
replaces them live. Every fault has

- ``edge``: ``[j, i]`` (the edge j -> i: i hears j), or ``"*"``: every edge of the graph;
- ``start_s``, ``end_s``: it acts on the shares of ticks whose time is in
  [start_s, end_s) (``end_s`` absent: to the end of the run);

and a ``kind`` with its parameters:

- ``delay``: ``delay_ms``, constant;
- ``jitter``: ``jitter_ms``, a delay drawn per share uniformly in [-jitter_ms, +jitter_ms]
  and added to the edge's other delays (netem's default distribution); the sum is clipped at 0;
- ``loss``: ``probability`` that a share never arrives, independently per share;
- ``burst``: Gilbert-Elliott loss, a two-state chain stepped once per share tick:
  good -> bad with ``p_good_bad``, bad -> good with ``p_bad_good`` (a burst lasts
  1 / p_bad_good ticks on average), and a share lost with ``loss_good`` or ``loss_bad``;
- ``trace``: a delay replayed from ``points_ms``, (t_s, delay_ms) rows in time order: the
  delay at time t is that of the last row at or before t (the first row's before it). In a
  scenario file ``file = "trace.csv"`` (relative to the scenario's folder; two columns,
  t in s and delay in ms, an optional header) is read into ``points_ms`` at load.

Several faults on one edge add their delays, and a share is lost if any of them loses it.
Pure: no I/O (the CSV is read by :mod:`corral.scenario`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Literal, Optional, Union

import msgspec

MAX_DELAY_MS = 10_000.0  # the largest delay (each fault's, and their sum) an edge can be given
EVERY_EDGE = "*"
EdgeSpec = Union[tuple[int, int], Literal["*"]]


class _Fault(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True, tag_field="kind"):
    edge: EdgeSpec = EVERY_EDGE
    start_s: float = 0.0
    end_s: Optional[float] = None  # None: to the end of the run

    def applies_to(self, from_id: int, to_id: int) -> bool:
        return self.edge == EVERY_EDGE or tuple(self.edge) == (from_id, to_id)

    def active_at(self, t_s: float) -> bool:
        return self.start_s <= t_s and (self.end_s is None or t_s < self.end_s)


class DelayFault(_Fault, tag="delay"):
    delay_ms: float


class JitterFault(_Fault, tag="jitter"):
    jitter_ms: float


class LossFault(_Fault, tag="loss"):
    probability: float


class BurstFault(_Fault, tag="burst"):
    p_good_bad: float
    p_bad_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0


class TraceFault(_Fault, tag="trace"):
    points_ms: tuple[tuple[float, float], ...] = ()  # (t_s, delay_ms), t increasing
    file: Optional[str] = None  # in a scenario file only: read into points_ms at load


EdgeFault = Union[DelayFault, JitterFault, LossFault, BurstFault, TraceFault]
KINDS = ("delay", "jitter", "loss", "burst", "trace")


def problem(fault: EdgeFault, edges: Optional[set[tuple[int, int]]] = None) -> Optional[tuple[str, str]]:
    """What is wrong with one fault, as (field, reason), or None. ``edges``: the graph's
    edges (from, to), when a named edge must be one of them."""
    values = [fault.start_s] + ([] if fault.end_s is None else [fault.end_s])
    if isinstance(fault, TraceFault):
        values += [x for row in fault.points_ms for x in row]
    else:
        values += [getattr(fault, f) for f in fault.__struct_fields__ if f not in ("edge", "start_s", "end_s")]
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
        return "$", "every number must be finite"
    if fault.edge != EVERY_EDGE:
        j, i = fault.edge
        if j == i:
            return "edge", f"self loop on UAV {i}"
        if edges is not None and (j, i) not in edges:
            return "edge", f"no edge {j} -> {i} in the graph"
    if fault.start_s < 0.0:
        return "start_s", f"must be >= 0, got {fault.start_s}"
    if fault.end_s is not None and not fault.end_s > fault.start_s:
        return "end_s", f"must be > start_s ({fault.start_s}), got {fault.end_s}"
    if isinstance(fault, DelayFault):
        return _within("delay_ms", fault.delay_ms, 0.0, MAX_DELAY_MS)
    if isinstance(fault, JitterFault):
        return _within("jitter_ms", fault.jitter_ms, 0.0, MAX_DELAY_MS)
    if isinstance(fault, LossFault):
        return _within("probability", fault.probability, 0.0, 1.0)
    if isinstance(fault, BurstFault):
        for name in ("p_good_bad", "p_bad_good", "loss_good", "loss_bad"):
            if (bad := _within(name, getattr(fault, name), 0.0, 1.0)) is not None:
                return bad
        if fault.p_bad_good == 0.0 and fault.p_good_bad > 0.0:
            return "p_bad_good", "must be > 0 (else the first burst never ends)"
        return None
    if not fault.points_ms:
        return "points_ms", "a trace needs at least one (t_s, delay_ms) row"
    for k, (t, d) in enumerate(fault.points_ms):
        if k and not t > fault.points_ms[k - 1][0]:
            return f"points_ms[{k}]", f"times must increase, got {t} after {fault.points_ms[k - 1][0]}"
        if (bad := _within(f"points_ms[{k}]", d, 0.0, MAX_DELAY_MS)) is not None:
            return bad
    return None


def _within(name: str, value: float, low: float, high: float) -> Optional[tuple[str, str]]:
    if not low <= value <= high:
        return name, f"must be in [{low:g}, {high:g}], got {value}"
    return None


def first_problem(
    faults: Iterable[EdgeFault], edges: Optional[set[tuple[int, int]]] = None
) -> Optional[tuple[int, str, str]]:
    """The first fault with a problem, as (index, field, reason), or None."""
    for k, fault in enumerate(faults):
        if (bad := problem(fault, edges)) is not None:
            return k, *bad
    return None


def max_delay_ms(fault: EdgeFault) -> float:
    """The most this fault can add to a share's delay, ms."""
    if isinstance(fault, DelayFault):
        return fault.delay_ms
    if isinstance(fault, JitterFault):
        return fault.jitter_ms
    if isinstance(fault, TraceFault):
        return max(d for _, d in fault.points_ms)
    return 0.0


def trace_delay_ms(points_ms: tuple[tuple[float, float], ...], t_s: float) -> float:
    """The trace's delay at ``t_s``: the last row at or before it (the first row before it)."""
    lo, hi = 0, len(points_ms)
    while lo < hi:  # the number of rows with t <= t_s
        mid = (lo + hi) // 2
        if points_ms[mid][0] <= t_s:
            lo = mid + 1
        else:
            hi = mid
    return points_ms[max(lo - 1, 0)][1]


def parse_trace_csv(text: str) -> tuple[tuple[float, float], ...]:
    """(t_s, delay_ms) rows of a two-column CSV (comma or whitespace separated; a first
    line that is not numbers is a header; ``#`` starts a comment). Raises ValueError
    naming the line."""
    rows: list[tuple[float, float]] = []
    header_allowed = True
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cells = line.replace(",", " ").split()
        try:
            t, d = (float(c) for c in cells)
        except ValueError:
            if header_allowed:  # the first line that is not a comment may be a header
                header_allowed = False
                continue
            raise ValueError(f"line {n}: expected two numbers (t_s, delay_ms), got {line!r}") from None
        header_allowed = False
        rows.append((t, d))
    return tuple(rows)


def describe(fault: EdgeFault) -> str:
    """One line for a person: ``delay 200 ms on 1 -> 2 from 5 s``."""
    if isinstance(fault, DelayFault):
        what = f"delay {fault.delay_ms:g} ms"
    elif isinstance(fault, JitterFault):
        what = f"jitter +-{fault.jitter_ms:g} ms"
    elif isinstance(fault, LossFault):
        what = f"loss {fault.probability:g}"
    elif isinstance(fault, BurstFault):
        what = f"burst loss (good->bad {fault.p_good_bad:g}, bad->good {fault.p_bad_good:g})"
    else:
        what = f"delay trace of {len(fault.points_ms)} rows"
    where = "every edge" if fault.edge == EVERY_EDGE else f"{fault.edge[0]} -> {fault.edge[1]}"
    when = "" if fault.start_s == 0.0 and fault.end_s is None else f" in [{fault.start_s:g}, {fault.end_s or 'end'}) s"
    return f"{what} on {where}{when}"

"""The ``--edge-*`` flags of ``corral sim``, ``corral up``, ``corral faults`` and ``corral edit fault``.

Each flag is repeatable and takes ``VALUE`` (every edge) or ``J-I=VALUE`` (the edge J -> I,
I hears J)::

    --edge-delay-ms 200            --edge-delay-ms 1-2=500
    --edge-jitter-ms 20            (uniform in [-20, +20] ms around the edge's delay)
    --edge-loss 0.5                (each share lost with probability 0.5)
    --edge-burst 0.02,0.02[,LOSS_GOOD,LOSS_BAD]   (Gilbert-Elliott: p good->bad, p bad->good)
    --edge-trace FILE.csv          (t_s, delay_ms rows, replayed)
    --edge-window START:END        (s; the window of every fault these flags add; END may be empty)
    --seed N                       (the faults' draws; default the scenario's fault_seed)

They become :mod:`corral.faults.edge` Structs after the scenario's own ``[[fault]]`` entries.
Values are checked as argparse types (one line, exit 2); an edge that is not in the
scenario's graph is a :class:`corral.flags.args.BadInput` naming the flag.
"""

from __future__ import annotations

import argparse
import math
from argparse import ArgumentTypeError
from pathlib import Path
from typing import Optional, Union

from corral.faults.edge import (
    EVERY_EDGE,
    MAX_DELAY_MS,
    BurstFault,
    DelayFault,
    EdgeFault,
    EdgeSpec,
    JitterFault,
    LossFault,
    TraceFault,
    parse_trace_csv,
    problem,
)
from corral.flags.args import BadInput, dest, whole_number

Value = Union[float, tuple[float, ...], tuple[tuple[float, float], ...]]


def _split(text: str) -> tuple[EdgeSpec, str]:
    if "=" not in text:
        return EVERY_EDGE, text
    edge, _, value = text.partition("=")
    ends = edge.split("-")
    try:
        j, i = (int(e) for e in ends)
    except ValueError:
        raise ArgumentTypeError(f"the edge must be J-I (two UAV ids, I hears J), got {edge!r}") from None
    if j < 0 or i < 0 or j == i:
        raise ArgumentTypeError(f"the edge must be J-I with two different ids >= 0, got {edge!r}")
    return (j, i), value


def _number(text: str, low: float, high: float, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
    if not (math.isfinite(value) and low <= value <= high):
        raise ArgumentTypeError(f"{what} must be in [{low:g}, {high:g}], got {text!r}")
    return value


def delay_spec(text: str) -> tuple[EdgeSpec, float]:
    """``MS`` or ``J-I=MS``: a delay in ms in [0, MAX_DELAY_MS]."""
    edge, value = _split(text)
    return edge, _number(value, 0.0, MAX_DELAY_MS, "the delay (ms)")


def probability_spec(text: str) -> tuple[EdgeSpec, float]:
    """``P`` or ``J-I=P``: a probability in [0, 1]."""
    edge, value = _split(text)
    return edge, _number(value, 0.0, 1.0, "the loss probability")


def burst_spec(text: str) -> tuple[EdgeSpec, tuple[float, ...]]:
    """``PGB,PBG[,LOSS_GOOD,LOSS_BAD]`` or ``J-I=...``: Gilbert-Elliott probabilities."""
    edge, value = _split(text)
    cells = value.split(",")
    if len(cells) not in (2, 4):
        raise ArgumentTypeError(f"must be P_GOOD_BAD,P_BAD_GOOD[,LOSS_GOOD,LOSS_BAD], got {value!r}")
    numbers = tuple(_number(c, 0.0, 1.0, "each probability") for c in cells)
    if numbers[1] == 0.0 and numbers[0] > 0.0:
        raise ArgumentTypeError("P_BAD_GOOD must be > 0 (else the first burst never ends)")
    return edge, numbers


def trace_spec(text: str) -> tuple[EdgeSpec, tuple[tuple[float, float], ...]]:
    """``FILE`` or ``J-I=FILE``: a CSV of (t_s, delay_ms) rows, read now."""
    edge, value = _split(text)
    path = Path(value)
    try:
        points = parse_trace_csv(path.read_text())
    except OSError as exc:
        raise ArgumentTypeError(f"cannot read {value!r}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ArgumentTypeError(f"{value}: {exc}") from None
    bad = problem(TraceFault(points_ms=points))
    if bad is not None:
        raise ArgumentTypeError(f"{value}: {bad[0]}: {bad[1]}")
    return edge, points


def window_spec(text: str) -> tuple[float, Optional[float]]:
    """``START:END`` in s (END empty: to the end), START >= 0, END > START."""
    start, sep, end = text.partition(":")
    if not sep:
        raise ArgumentTypeError(f"must be START:END in s (END may be empty), got {text!r}")
    first = _number(start, 0.0, math.inf, "START")
    last = None if end == "" else _number(end, 0.0, math.inf, "END")
    if last is not None and not last > first:
        raise ArgumentTypeError(f"END must be > START, got {text!r}")
    return first, last


FLAGS = ("--edge-delay-ms", "--edge-jitter-ms", "--edge-loss", "--edge-burst", "--edge-trace")


def add(parser: argparse.ArgumentParser, *, with_seed: bool = True) -> None:
    """The ``--edge-*`` flags (and ``--seed``) on ``parser``."""
    g = parser.add_argument_group("edge faults (simulation time, seeded; docs/design.md#edge-faults)")
    more = "; repeatable; VALUE for every edge or J-I=VALUE for the edge J -> I"
    g.add_argument(
        "--edge-delay-ms", action="append", type=delay_spec, metavar="[J-I=]MS", help="constant delay" + more
    )
    g.add_argument(
        "--edge-jitter-ms",
        action="append",
        type=delay_spec,
        metavar="[J-I=]MS",
        help="delay uniform in [-MS, +MS] around the edge's delay" + more,
    )
    g.add_argument("--edge-loss", action="append", type=probability_spec, metavar="[J-I=]P", help="share loss" + more)
    g.add_argument(
        "--edge-burst",
        action="append",
        type=burst_spec,
        metavar="[J-I=]PGB,PBG[,LG,LB]",
        help="Gilbert-Elliott bursty loss" + more,
    )
    g.add_argument(
        "--edge-trace", action="append", type=trace_spec, metavar="[J-I=]FILE.csv", help="delay trace" + more
    )
    g.add_argument(
        "--edge-window", type=window_spec, default=None, metavar="START:END", help="when these flags' faults act, s"
    )
    if with_seed:
        g.add_argument("--seed", type=whole_number, default=None, metavar="N", help="the faults' random draws")


def faults_of(args: argparse.Namespace, edges: Optional[set[tuple[int, int]]]) -> list[EdgeFault]:
    """The faults of ``args``' ``--edge-*`` flags, in flag order per kind; an edge not in
    ``edges`` (the graph's (from, to); None: not checked here) is :class:`BadInput` naming the flag."""
    start, end = args.edge_window or (0.0, None)
    when = {"start_s": start, "end_s": end}
    out: list[EdgeFault] = []
    for flag, make in (
        ("--edge-delay-ms", lambda e, v: DelayFault(edge=e, delay_ms=v, **when)),
        ("--edge-jitter-ms", lambda e, v: JitterFault(edge=e, jitter_ms=v, **when)),
        ("--edge-loss", lambda e, v: LossFault(edge=e, probability=v, **when)),
        (
            "--edge-burst",
            lambda e, v: BurstFault(
                edge=e, **dict(zip(("p_good_bad", "p_bad_good", "loss_good", "loss_bad"), v)), **when
            ),
        ),
        ("--edge-trace", lambda e, v: TraceFault(edge=e, points_ms=v, **when)),
    ):
        for edge, value in getattr(args, dest(flag)) or ():
            if edges is not None and edge != EVERY_EDGE and edge not in edges:
                raise BadInput(flag, f"no edge {edge[0]} -> {edge[1]} in the scenario's graph")
            out.append(make(edge, value))
    return out

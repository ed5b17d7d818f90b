"""What a sweep of ``corral faults`` varies: its parameters, ``--sweep``'s values and the
levels they make (every combination), for the lockstep edge-fault sweep
(:mod:`corral.sweeps.edge`) and the realtime link-fault one (:mod:`corral.sweeps.link`)."""

from __future__ import annotations

import itertools
import math
from argparse import ArgumentTypeError

from corral.faults.edge import MAX_DELAY_MS, DelayFault, JitterFault, LossFault

# --realtime, link faults: --sweep name -> highest value
LINK = {"link-delay-ms": 60000.0, "link-jitter-ms": 60000.0, "link-loss": 0.5}
EDGE = {  # lockstep, edge faults: --sweep name -> (fault type, field, highest value)
    "edge-delay-ms": (DelayFault, "delay_ms", MAX_DELAY_MS),
    "edge-jitter-ms": (JitterFault, "jitter_ms", MAX_DELAY_MS),
    "edge-loss": (LossFault, "probability", 1.0),
}


def sweep_spec(text: str) -> tuple[str, tuple[float, ...]]:
    """``NAME=V1,V2,...`` with NAME one of :data:`EDGE` (lockstep, edge faults) or of
    :data:`LINK` (``--realtime``, link faults) (argparse type)."""
    highs = {**{n: p[2] for n, p in EDGE.items()}, **LINK}
    name, sep, values = text.partition("=")
    if not sep or name not in highs:
        raise ArgumentTypeError(f"must be NAME=V1,V2,... with NAME one of {', '.join(highs)}, got {text!r}")
    high = highs[name]
    out = []
    for cell in values.split(","):
        try:
            value = float(cell)
        except ValueError:
            raise ArgumentTypeError(f"{name}: {cell!r} is not a number") from None
        if not (math.isfinite(value) and 0.0 <= value <= high):
            raise ArgumentTypeError(f"{name}: each value must be in [0, {high:g}], got {cell!r}")
        out.append(value)
    if len(set(out)) != len(out):
        raise ArgumentTypeError(f"{name}: a value is given twice in {values!r}")
    return name, tuple(out)


def levels_of(sweeps: list[tuple[str, tuple[float, ...]]]) -> list[dict[str, float]]:
    """Every combination of the sweeps' values, the first sweep varying slowest."""
    if not sweeps:
        return []
    names = [n for n, _ in sweeps]
    if len(set(names)) != len(names):
        raise ValueError("each parameter may be swept once")
    return [dict(zip(names, combo)) for combo in itertools.product(*(v for _, v in sweeps))]


def level_name(level: dict[str, float]) -> str:
    """A level as its row names it: ``edge-delay-ms=50 edge-loss=0.2``."""
    return " ".join(f"{k}={v:g}" for k, v in level.items())

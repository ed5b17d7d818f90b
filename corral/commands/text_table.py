"""The plain-text tables the batch commands print (``corral faults``, lockstep and realtime)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Optional


def number(x: Optional[float], scale: float = 1.0, digits: int = 3) -> str:
    """``x * scale`` with ``digits`` decimals, or ``-`` for none."""
    return "-" if x is None else f"{x * scale:.{digits}f}"


def columns(head: Sequence[str], lines: Sequence[Sequence[str]]) -> str:
    """``head`` and ``lines`` as left-aligned columns two spaces apart."""
    widths = [max(len(h), *(len(line[k]) for line in lines)) for k, h in enumerate(head)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    out += ["  ".join(c.ljust(w) for c, w in zip(line, widths)) for line in lines]
    return "\n".join(out)

"""The plain-text tables the sweeps print (``corral faults``, lockstep and realtime) and their
cells that both sweeps share."""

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


def flips_cell(flipped: dict[str, Optional[float]]) -> str:
    """The flips of a level in a table's cell: ``0``, or ``UAV 2 at 3.10 s, ...``."""
    if not flipped:
        return "0"
    return ", ".join(f"UAV {uid}" + ("" if at is None else f" at {at:.2f} s") for uid, at in flipped.items())


def contact_cell(touching: dict[str, tuple[str, float]]) -> str:
    """The ground contacts of a level in a table's cell: ``-``, or ``UAVs 1, 3 floor from 2.10 s``."""
    cells = []
    for bound in ("floor", "ceiling"):
        ids = [uid for uid, (b, _) in touching.items() if b == bound]
        if ids:
            since = min(touching[uid][1] for uid in ids)
            cells.append(("UAV " if len(ids) == 1 else "UAVs ") + ", ".join(ids) + f" {bound} from {since:.2f} s")
    return "; ".join(cells) or "-"


def consensus_cell(time_to_consensus_s: Optional[float]) -> str:
    return "none" if time_to_consensus_s is None else f"{time_to_consensus_s:.2f}"

"""A run's verdict: one line that says what happened, and whether the flight failed.

Every ``corral sim`` and ``corral up`` ends with it on stderr, and the summary holds it
(``verdict``, ``flight_failed``). A flight **failed** when a UAV flipped (tilted past 90°),
when β left the box (a violation), or when a UAV came to rest at the box's floor or ceiling
(:data:`corral.metrics.CONTACT_S` within :data:`corral.metrics.CONTACT_M` of it), where it
did not start and where the predicted consensus point is not. Those runs exit with
:data:`EXIT_FLIGHT_FAILED`, apart from a process failure (exit 1). Not reaching consensus
within the run is said, but it is not a failure: the run may simply be short.

Pure: a summary in, a string out.
"""

from __future__ import annotations

from typing import Optional

import msgspec

from corral.summary import RunSummary
from corral.watchdog import FLOWN, WAITING

EXIT_FLIGHT_FAILED = 3  # a flip, a violation or a ground contact (1 is a process that failed)


def _uavs(ids: list[str]) -> str:
    return ("UAV " if len(ids) == 1 else "UAVs ") + ", ".join(ids)


def contacts(summary: RunSummary) -> dict[str, tuple[str, float]]:
    """UAV id -> (``"floor"`` or ``"ceiling"``, since when) for each UAV that came to rest
    at the box's floor or ceiling (:class:`corral.metrics.SwarmMetrics` says when)."""
    return {
        uid: (u.ground_contact, u.ground_contact_at_s)
        for uid, u in summary.uav.items()
        if u.ground_contact is not None and u.ground_contact_at_s is not None
    }


def failed(summary: RunSummary) -> bool:
    """Whether the flight failed (the module docstring)."""
    flips = any(u.flipped for u in summary.uav.values())
    violations = summary.violations if isinstance(summary.violations, int) else 0
    return bool(flips or violations > 0 or contacts(summary))


def judged(summary: RunSummary, period_s: float) -> RunSummary:
    """``summary`` with its ``verdict`` and ``flight_failed``."""
    return msgspec.structs.replace(summary, verdict=line(summary, period_s), flight_failed=failed(summary))


def line(summary: RunSummary, period_s: float) -> str:
    """The verdict, one line: ``ok`` or ``FAILED``, then what happened (``period_s``: the
    control period, for the failsafe's time)."""
    parts: list[str] = []
    flips = {uid: u.flipped_at_s for uid, u in summary.uav.items() if u.flipped}
    for uid, at in flips.items():
        parts.append(f"UAV {uid} flipped" + (f" at {at:.2f} s" if at is not None else ""))
    touching = contacts(summary)
    for bound in ("floor", "ceiling"):
        ids = [uid for uid, (b, _) in touching.items() if b == bound]
        if ids:
            since = min(touching[uid][1] for uid in ids)
            parts.append(f"{_uavs(ids)} at the box's {bound} from {since:.2f} s")
    violations = summary.violations if isinstance(summary.violations, int) else 0
    parts.append(f"{violations} violation{'s' if violations != 1 else ''}")
    failsafe = _failsafe_s(summary, period_s)
    if failsafe:
        parts.append(f"failsafe {failsafe:.2f} s (the longest of any UAV)")
    spread_cm = summary.final_spread_m * 100 if isinstance(summary.final_spread_m, float) else float("nan")
    if isinstance(summary.time_to_consensus_s, float):
        parts.append(f"consensus at {summary.time_to_consensus_s:.2f} s (spread {spread_cm:.3f} cm)")
    else:
        run_s = summary.sim_time_s if isinstance(summary.sim_time_s, float) else 0.0
        parts.append(f"no consensus within {run_s:.1f} s (spread {spread_cm:.3f} cm)")
    shift = summary.consensus_shift_m
    if isinstance(shift, float) and isinstance(summary.time_to_consensus_s, float):
        parts.append(f"{shift:.3f} m from the predicted point")
    head = "FAILED" if failed(summary) else "ok"
    return f"{head}: " + ", ".join(parts)


def _failsafe_s(summary: RunSummary, period_s: float) -> Optional[float]:
    """The longest time any UAV was flown on a failsafe step after its first command
    (realtime), s; None where there was none (and in lockstep)."""
    worst = 0
    for u in summary.uav.values():
        ticks = u.watchdog_ticks if isinstance(u.watchdog_ticks, dict) else {}
        worst = max(worst, sum(n for step, n in ticks.items() if step not in FLOWN and step != WAITING))
    return worst * period_s if worst else None

"""A run's verdict: one line that says what happened, and whether the flight failed.

Every ``corral sim`` and ``corral up`` ends with it on stderr, and the summary holds it
(``verdict``, ``flight_failed``). A flight **failed** when a UAV flipped (tilted past 90°),
when β left the box (a violation), or when a UAV came to rest at the box's floor or ceiling
(:data:`corral.metrics.CONTACT_S` within :data:`corral.metrics.CONTACT_M` of it), where it
did not start and where the predicted consensus point is not, or when a UAV's law failed
(it raised, or the wire refused its command: the vehicle flew the failsafe for it). Those runs exit with
:data:`corral.exit_codes.EXIT_FLIGHT_FAILED`, apart from a process failure (exit 1). Not reaching consensus
within the run is said, but it is not a failure: the run may simply be short.

A sweep of fault levels (``corral faults``) ends with one line too, :func:`sweep_line`:
which levels failed their flight and how, then where consensus came. Only a level whose
flight failed (or whose run did not finish: a process failure) fails the sweep; a level
without consensus does not, since finding where consensus stops is what a sweep is for.

With ``[resilience] f >= 1`` or an ``[[adversary]]`` the consensus part speaks of the
normals (the UAVs whose agents do not lie, :class:`corral.summary.Normals`): their
consensus, and whether its point lies inside their initial range; the predicted point is
left out, since W-MSR's trimming and a liar both move it (docs/theory.md#resilient-consensus).

Pure: a summary in, a string out.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import msgspec

from corral.summary import Normals, RunSummary
from corral.watchdog import FLOWN, WAITING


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


def problems(summary: RunSummary) -> list[str]:
    """What failed the flight, a phrase each: every flip (UAV and time), every law that
    failed (UAV, ticks, the first failure), every ground contact (UAVs, bound, since when),
    the violations; empty where it flew safely."""
    return _events(summary) + ([_violations_phrase(summary)] if _violations(summary) else [])


def _events(summary: RunSummary) -> list[str]:
    """The flips and the ground contacts, a phrase each."""
    parts: list[str] = []
    for uid, u in summary.uav.items():
        if u.flipped:
            parts.append(f"UAV {uid} flipped" + (f" at {u.flipped_at_s:.2f} s" if u.flipped_at_s is not None else ""))
    for uid, u in summary.uav.items():
        if isinstance(u.law_faults, int) and u.law_faults:
            parts.append(f"UAV {uid}'s law failed {u.law_faults} tick{'s' if u.law_faults != 1 else ''} {u.law_fault}")
    touching = contacts(summary)
    for bound in ("floor", "ceiling"):
        ids = [uid for uid, (b, _) in touching.items() if b == bound]
        if ids:
            since = min(touching[uid][1] for uid in ids)
            parts.append(f"{_uavs(ids)} at the box's {bound} from {since:.2f} s")
    return parts


def _violations(summary: RunSummary) -> int:
    return summary.violations if isinstance(summary.violations, int) else 0


def _violations_phrase(summary: RunSummary) -> str:
    n = _violations(summary)
    return f"{n} violation{'s' if n != 1 else ''}"


def failed(summary: RunSummary) -> bool:
    """Whether the flight failed (the module docstring)."""
    return bool(problems(summary))


def judged(summary: RunSummary, period_s: float) -> RunSummary:
    """``summary`` with its ``verdict`` and ``flight_failed``."""
    return msgspec.structs.replace(summary, verdict=line(summary, period_s), flight_failed=failed(summary))


def line(summary: RunSummary, period_s: float) -> str:
    """The verdict, one line: ``ok`` or ``FAILED``, then what happened (``period_s``: the
    control period, for the failsafe's time)."""
    parts = _events(summary) + [_violations_phrase(summary)]  # "0 violations" too
    failsafe = _failsafe_s(summary, period_s)
    if failsafe:
        parts.append(f"failsafe {failsafe:.2f} s (the longest of any UAV)")
    normals = summary.resilience
    if isinstance(normals, Normals):  # W-MSR or a liar: the claim is about the normals
        parts.append(_normals_phrase(summary, normals))
        return f"{'FAILED' if failed(summary) else 'ok'}: " + ", ".join(parts)
    spread_cm = summary.final_spread_m * 100 if isinstance(summary.final_spread_m, float) else float("nan")
    if isinstance(summary.time_to_consensus_s, float):
        parts.append(f"consensus at {summary.time_to_consensus_s:.2f} s (spread {spread_cm:.3f} cm)")
    else:
        run_s = summary.sim_time_s if isinstance(summary.sim_time_s, float) else 0.0
        parts.append(f"no consensus within {run_s:.1f} s (spread {spread_cm:.3f} cm)")
    shift, allowing = summary.consensus_shift_m, summary.predicted_for
    if isinstance(summary.time_to_consensus_s, float):
        if isinstance(shift, float):
            parts.append(
                f"{shift:.3f} m from the predicted point" + (f" ({allowing})" if isinstance(allowing, str) else "")
            )
        elif summary.predicted_consensus_beta_m is None and isinstance(allowing, str):
            parts.append(f"no point predicted ({allowing})")
    head = "FAILED" if failed(summary) else "ok"
    because = summary.no_consensus_because
    if isinstance(because, str) and not isinstance(summary.time_to_consensus_s, float):
        head = "FAILED" if failed(summary) else "NO CONSENSUS"  # (not a plain ok: it could not converge)
        parts.append(because)
    return f"{head}: " + ", ".join(parts)


def _normals_phrase(summary: RunSummary, normals: Normals) -> str:
    """Where the normals (the UAVs whose agents do not lie) came: consensus or not, and
    whether inside their initial range (the range of their beta_d(0), per axis)."""
    who = "the normals" if normals.adversaries else "all UAVs (no adversary)"
    lying = [uid for uid in summary.uav if int(uid) not in normals.normal_ids]
    liars = f" ({_uavs(lying)} lying)" if lying else ""
    spread_cm = normals.final_spread_m * 100
    if normals.time_to_consensus_s is not None:
        head = f"{who}{liars} at consensus at {normals.time_to_consensus_s:.2f} s (spread {spread_cm:.3f} cm)"
    else:
        run_s = summary.sim_time_s if isinstance(summary.sim_time_s, float) else 0.0
        head = f"{who}{liars}: no consensus within {run_s:.1f} s (spread {spread_cm:.3f} cm)"
    outside = [axis for axis, ok in zip("xyz", normals.inside_initial_range) if not ok]
    if not outside:
        return head + ", inside their initial range"
    worst = -min(normals.initial_range_margin_m)
    return head + f", outside their initial range on {', '.join(outside)} (by up to {worst:.3f} m)"


def _failsafe_s(summary: RunSummary, period_s: float) -> Optional[float]:
    """The longest time any UAV was flown on a failsafe step after its first command
    (realtime), s; None where there was none (and in lockstep)."""
    worst = 0
    for u in summary.uav.values():
        ticks = u.watchdog_ticks if isinstance(u.watchdog_ticks, dict) else {}
        worst = max(worst, sum(n for step, n in ticks.items() if step not in FLOWN and step != WAITING))
    return worst * period_s if worst else None


class LevelVerdict(NamedTuple):
    """One level of a sweep, as :func:`sweep_line` judges it."""

    level: str  # as the sweep's table names it: "edge-loss=0.5", "edge-delay-ms=50 edge-loss=0.2"
    problems: tuple[str, ...]  # what failed its flight (:func:`problems`); empty: it flew safely
    consensus: bool  # reached within the run (and held to its end)
    error: Optional[str] = None  # the level's run did not finish (a process failed): nothing to judge


def level_verdict(level: str, summary: RunSummary) -> LevelVerdict:
    """A level flown to ``summary``."""
    consensus = isinstance(summary.time_to_consensus_s, float)
    return LevelVerdict(level, tuple(problems(summary)), consensus)


def sweep_failed(levels: list[LevelVerdict]) -> bool:
    """Whether a level's flight failed (a flip, a violation, a ground contact) or its run did not finish."""
    return any(v.problems or v.error is not None for v in levels)


def _named(levels: list[str]) -> str:
    """Levels of one parameter compressed, ``edge-loss=0, 0.2, 0.5``; of several, listed."""
    keys = {name.partition("=")[0] for name in levels}
    if len(keys) == 1 and all(" " not in name for name in levels):
        return f"{keys.pop()}=" + ", ".join(name.partition("=")[2] for name in levels)
    return ", ".join(levels)


def sweep_line(levels: list[LevelVerdict], run_s: float) -> str:
    """The sweep's verdict, one line: ``FAILED: at LEVEL: what failed; ...`` or ``ok: every
    level flew safely``, then where consensus came within ``run_s`` (module docstring)."""
    bad = [v for v in levels if v.problems or v.error is not None]
    parts = [
        f"at {v.level}: " + (", ".join(v.problems) if v.error is None else f"the run did not finish ({v.error})")
        for v in bad
    ]
    flown = [v for v in levels if v.error is None]
    if not bad:
        parts.append("every level flew safely (no flip, no violation, no ground contact)")
    reached = [v.level for v in flown if v.consensus]
    missed = [v.level for v in flown if not v.consensus]
    if flown and not missed:
        parts.append("consensus at every level" if len(flown) > 1 else f"consensus at {_named(reached)}")
    elif flown and not reached:
        parts.append(f"no consensus within {run_s:.1f} s at any level")
    elif flown:
        parts.append(f"consensus at {_named(reached)}, none within {run_s:.1f} s at {_named(missed)}")
    return ("FAILED: " if bad else "ok: ") + "; ".join(parts)

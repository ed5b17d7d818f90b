"""``corral faults SCENARIO --sweep edge-delay-ms=0,50,200 [--sweep edge-loss=0,0.2] ...``:
a batch of lockstep runs (:func:`corral.sim.runner.run`, in this process) over fault levels,
held against the delayed invariant (:mod:`corral.theory.delay`).

Every combination of the ``--sweep`` values is one level; each level flies the scenario
with those faults on every edge (after the scenario's own faults and the ``--edge-*``
flags). A delay level always adds its ``DelayFault`` (0 ms included, so the theory applies
at 0); a jitter or loss of 0 adds nothing. Per level the table shows the final spread, the
time to consensus, the shift of the final consensus from the no-fault prediction, the
theory's point (J / (1 + h sum omega_i k1_i a_ij d_ij), from the run's J at onset) and the
distance to it, the minimum margin, the violations, the flips and ground contacts, and
whether its flight failed (:mod:`corral.verdict`). The last line is the sweep's verdict
(:func:`corral.verdict.sweep_line`, on stderr as ``corral sim``'s; in the JSON too); a level
whose flight failed makes the command exit 3. A level without consensus does not: the
sweep is there to find where it stops. The ``--tolerance`` runs are not judged either:
they look for the delay that fails.

``--tolerance`` finds by bisection (on whole ticks) the largest constant delay on every edge
that still reaches consensus (spread < 5 cm, held to the end) within the run with 0
violations; it assumes one threshold (a delay that passes below one that fails).

``--plot PATH.png``: the spread over time of every level (log scale), and beside it the
shift of the consensus from the no-fault prediction: against the delay where levels vary
the delay alone (the runs, their exact theory points, and the theory's curve before flight,
:func:`corral.theory.delay.held_start_point`: the UAVs holding still for the first tau);
against the swept value for a sweep of one other parameter (loss, jitter); and no second
panel where neither applies (several parameters without delay-alone levels, or no
predicted point to shift from).
"""

from __future__ import annotations

import json
import math
import sys
from argparse import Namespace
from pathlib import Path
from typing import Any, Optional

import msgspec

from corral.exit_codes import EXIT_FLIGHT_FAILED
from corral.faults.edge import MAX_DELAY_MS, DelayFault, EdgeFault
from corral.metrics import CONSENSUS_SPREAD_M
from corral.scenario import Scenario, with_faults
from corral.sim.progress import Progress
from corral.sim.runner import run
from corral.sweeps import levels
from corral.sweeps.levels import level_name, levels_of
from corral.sweeps.table import columns, consensus_cell, contact_cell, flips_cell, number
from corral.theory.delay import held_start_point
from corral.theory.prediction import predicted_consensus_beta
from corral.verdict import LevelVerdict, contacts, level_verdict, sweep_failed, sweep_line

PARAMETERS = levels.EDGE


def faults_at(level: dict[str, float]) -> list[EdgeFault]:
    out: list[EdgeFault] = []
    for name, value in level.items():
        kind, field, _ = PARAMETERS[name]
        if value > 0.0 or kind is DelayFault:
            out.append(kind(**{field: value}))
    return out


class Row(msgspec.Struct):
    level: dict[str, float]
    final_spread_m: float
    time_to_consensus_s: Optional[float]
    shift_m: Optional[float]  # final consensus minus the no-fault prediction, m
    theory_beta_m: Optional[list[float]]  # J's point (None where the theory does not apply)
    theory_distance_m: Optional[float]
    theory_why_not: Optional[str]
    min_margin_m: Optional[float]
    violations: int
    lost_shares: int
    final_consensus_beta_m: list[float]
    wall_time_s: float
    flipped: dict[str, Optional[float]]  # UAV id -> when it flipped, s
    ground_contact: dict[str, tuple[str, float]]  # UAV id -> ("floor" or "ceiling", since when, s)
    flight_failed: bool  # a flip, a violation or a ground contact (corral.verdict)
    problems: list[str]  # what failed the flight, a phrase each (corral.verdict.problems)
    verdict: str  # the level's run's own line (corral.verdict.line)


def fly(
    scenario: Scenario, level: dict[str, float], *, plant: str, duration_s: float, seed: Optional[int], series=None
) -> Row:
    """One level: the run and its row."""
    s = run(with_faults(scenario, faults_at(level), seed), plant=plant, duration_s=duration_s, spread_series=series)
    no_fault = predicted_consensus_beta(scenario)
    final = list(s.final_consensus_beta_m)
    theory = s.fault_theory or {}
    point = theory.get("predicted_consensus_beta_m")
    return Row(
        level=level,
        final_spread_m=s.final_spread_m,
        time_to_consensus_s=s.time_to_consensus_s,
        shift_m=None if no_fault is None else math.dist(final, no_fault),
        theory_beta_m=point,
        theory_distance_m=None if point is None else math.dist(final, point),
        theory_why_not=theory.get("why_not"),
        min_margin_m=s.min_margin_m,
        violations=s.violations,
        lost_shares=s.lost_shares or 0,
        final_consensus_beta_m=final,
        wall_time_s=s.wall_time_s,
        flipped={uid: u.flipped_at_s for uid, u in s.uav.items() if u.flipped},
        ground_contact=contacts(s),
        flight_failed=bool(s.flight_failed),
        problems=list(level_verdict(level_name(level), s).problems),
        verdict=str(s.verdict),
    )


def passes(row: Row) -> bool:
    """Consensus within the run (spread under the threshold, held to the end), 0 violations."""
    return row.time_to_consensus_s is not None and row.final_spread_m < CONSENSUS_SPREAD_M and row.violations == 0


def tolerance_ms(scenario: Scenario, *, plant: str, duration_s: float, seed: Optional[int]) -> dict[str, Any]:
    """The largest constant delay on every edge (whole ticks) that passes, by bisection."""
    h_ms = 1000.0 * scenario.control_period_s
    tried: dict[int, bool] = {}

    def ok(ticks: int) -> bool:
        if ticks not in tried:
            row = fly(scenario, {"edge-delay-ms": ticks * h_ms}, plant=plant, duration_s=duration_s, seed=seed)
            tried[ticks] = passes(row)
            print(f"  tolerance: {ticks * h_ms:g} ms {'passes' if tried[ticks] else 'fails'}", file=sys.stderr)
        return tried[ticks]

    top = math.floor(MAX_DELAY_MS / h_ms)
    if not ok(0):
        return {"tolerance_ms": None, "why": "the scenario fails without delay", "tried_ms": {}}
    low, high = 0, max(1, round(100.0 / h_ms))
    while ok(high):  # double until one fails
        low = high
        if high == top:
            return {
                "tolerance_ms": high * h_ms,
                "why": "passes at the largest delay corral sets",
                "tried_ms": _ms(tried, h_ms),
            }
        high = min(2 * high, top)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (mid, high) if ok(mid) else (low, mid)
    return {"tolerance_ms": low * h_ms, "first_failing_ms": high * h_ms, "tried_ms": _ms(tried, h_ms)}


def _ms(tried: dict[int, bool], h_ms: float) -> dict[str, bool]:
    return {f"{t * h_ms:g}": v for t, v in sorted(tried.items())}


def judged_levels(rows: list[Row]) -> list[LevelVerdict]:
    return [LevelVerdict(level_name(r.level), tuple(r.problems), r.time_to_consensus_s is not None) for r in rows]


def table(rows: list[Row]) -> str:
    """The readable table of the rows."""

    head = [
        "level",
        "spread cm",
        "consensus s",
        "shift m",
        "theory point (beta m)",
        "to theory mm",
        "margin m",
        "viol.",
        "flips",
        "contact",
        "flight",
    ]
    lines = []
    for r in rows:
        point = "-" if r.theory_beta_m is None else "(" + ", ".join(f"{x:.3f}" for x in r.theory_beta_m) + ")"
        lines.append(
            [
                level_name(r.level),
                number(r.final_spread_m, 100.0),
                consensus_cell(r.time_to_consensus_s),
                number(r.shift_m),
                point,
                number(r.theory_distance_m, 1000.0, 4),
                number(r.min_margin_m),
                str(r.violations),
                flips_cell(r.flipped),
                contact_cell(r.ground_contact),
                "FAILED" if r.flight_failed else "ok",
            ]
        )
    return columns(head, lines)


AXIS_LABELS = {  # --sweep name -> the shift panel's x label
    "edge-delay-ms": "delay on every edge (ms)",
    "edge-jitter-ms": "jitter on every edge (ms)",
    "edge-loss": "probability a share is lost, every edge",
}


def figure(rows: list[Row], series: list[list[tuple[float, float]]], scenario: Scenario):
    """The sweep's figure (module docstring), a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    no_fault = predicted_consensus_beta(scenario)
    delayed = [  # the levels that vary the delay alone
        r
        for r in rows
        if "edge-delay-ms" in r.level and all(v == 0 for k, v in r.level.items() if k != "edge-delay-ms")
    ]
    names = {k for r in rows for k in r.level}
    shift_by = "edge-delay-ms" if delayed else (names.pop() if len(names) == 1 else None)
    if no_fault is None:
        shift_by = None
    fig, axes = plt.subplots(1, 2 if shift_by else 1, figsize=(12, 4.5) if shift_by else (7, 4.5), squeeze=False)
    ax1 = axes[0][0]
    for r, s in zip(rows, series):
        t, spread = np.asarray(s).T
        ax1.semilogy(t, np.maximum(spread, 1e-9), label=level_name(r.level))
    ax1.axhline(CONSENSUS_SPREAD_M, color="k", linestyle=":", linewidth=1)
    ax1.set(xlabel="t (s)", ylabel="spread of beta (m)", title=f"{scenario.name}: spread per level")
    ax1.legend(fontsize=7)
    if shift_by == "edge-delay-ms":
        ax2 = axes[0][1]
        ms = np.asarray([r.level["edge-delay-ms"] for r in delayed])
        ax2.plot(ms, [r.shift_m for r in delayed], "o", label="runs: final consensus")
        exact = [(m, math.dist(r.theory_beta_m, no_fault)) for m, r in zip(ms, delayed) if r.theory_beta_m]
        if exact:
            ax2.plot(*zip(*exact), "x", color="k", label="theory: J at onset / (1 + h sum omega k1 a d)")
        grid = np.linspace(0.0, max(ms.max(), 1.0), 200)
        curve = [held_start_point(scenario, m) for m in grid]
        ax2.plot(
            grid,
            [math.dist(c, no_fault) for c in curve],
            "-",
            color="grey",
            label="theory before flight (UAVs still for tau)",
        )
        ax2.set(
            xlabel=AXIS_LABELS[shift_by], ylabel="shift of the consensus (m)", title="consensus shift against delay"
        )
        ax2.legend(fontsize=7)
    elif shift_by is not None:  # one parameter, not the delay: no theory, the runs
        ax2 = axes[0][1]
        kind = shift_by.removeprefix("edge-").removesuffix("-ms")
        ax2.plot([r.level[shift_by] for r in rows], [r.shift_m for r in rows], "o-", label="runs: final consensus")
        ax2.set(
            xlabel=AXIS_LABELS[shift_by],
            ylabel="shift of the consensus (m)",
            title=f"consensus shift from the no-fault prediction against {kind}",
        )
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot(rows: list[Row], series: list[list[tuple[float, float]]], scenario: Scenario, path: Path) -> None:
    """Write the sweep's figure to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = figure(rows, series, scenario)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: Namespace, scenario: Scenario) -> int:
    duration_s = scenario.duration_s if args.duration is None else args.duration
    common = {"plant": args.plant, "duration_s": duration_s, "seed": args.seed}
    out: dict[str, Any] = {"scenario": scenario.name, "plant": args.plant, "duration_s": duration_s, "rows": []}
    rows, series = [], []
    levels = levels_of(args.sweep or [])
    if levels:
        bar = Progress(float(len(levels)), label=f"faults {scenario.name}")
        for k, level in enumerate(levels):
            trace: list[tuple[float, float]] = []
            rows.append(fly(scenario, level, series=trace, **common))
            series.append(trace)
            bar.update(float(k + 1))
        bar.close()
        out["rows"] = [msgspec.to_builtins(r) for r in rows]
    if args.tolerance:
        out["tolerance"] = tolerance_ms(scenario, **common)
    if args.plot is not None and rows:
        plot(rows, series, scenario, args.plot)
        out["plot"] = str(args.plot)
    levels_judged = judged_levels(rows)
    if rows:
        out["verdict"] = sweep_line(levels_judged, duration_s)
        out["flight_failed"] = sweep_failed(levels_judged)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        if rows:
            print(table(rows))
        if args.tolerance:
            t = out["tolerance"]
            found = "none" if t["tolerance_ms"] is None else f"{t['tolerance_ms']:g} ms"
            after = f" (first failing: {t['first_failing_ms']:g} ms)" if "first_failing_ms" in t else ""
            print(f"delay tolerance: {found}{after}")
        if args.plot is not None and rows:
            print(f"figure: {args.plot}")
    if not rows:
        return 0
    sys.stderr.flush()  # (the verdict is the last line, also where both streams share a pipe)
    print(out["verdict"], file=sys.stderr if args.json else sys.stdout, flush=True)  # (stdout: the table's, or JSON)
    return EXIT_FLIGHT_FAILED if out["flight_failed"] else 0

"""``corral faults SCENARIO --realtime --sweep link-delay-ms=0,20,50,100 [--tolerance] [--plot P]``:
a batch of realtime ``corral up`` runs (each its own set of processes, headless) over link
fault levels on every agent's link; tracking on the agent, held against the position loop's
delay margin (tracking onboard, the default, no loop carries the link's delay).

Every combination of the ``--sweep`` values is one level; each level flies the scenario for
``--duration`` s (default: the scenario's) with ``--link-delay-ms``, ``--link-jitter-ms`` and
``--link-loss`` on ``agent/<i>`` for every UAV (a link proxy per agent, in wall time:
docs/design.md#link-faults). Per level the table shows the final spread, the time to
consensus, the violations, the flips and ground contacts, the ticks per step of the
vehicles' watchdog (summed over the UAVs), the control latency p50 and p99, the measured
command delay and how the flight went (its ``corral up``'s verdict, :mod:`corral.verdict`).
The last line is the sweep's verdict (:func:`corral.verdict.sweep_line`, on stdout, or stderr with ``--json``; in the
JSON too): a level whose flight failed (a flip, a violation, a ground contact) makes the
command exit 3, a level whose run did not finish exit 1; a level without consensus fails
nothing (the sweep is there to find where it stops), nor do the ``--tolerance`` runs.

``--tolerance`` finds by bisection, to 10 ms, the largest delay each way on every agent's
link that still passes (consensus: spread under 5 cm held to the end; 0 violations; no
flip), between 0 and 500 ms; it assumes one threshold. ``corral check --link-delay-ms``'s
margins (:mod:`corral.theory.delay_margin`) are printed beside it where the scenario tracks on the agent.

``--plot PATH.png``: the final spread against the delay (passing levels filled) with both
margins drawn, and the ticks per watchdog step per level.

A run's processes are children of this one's ``corral up``; a level whose ``corral up``
ends with an exit status other than 0 or 3 (a failed flight, judged from its summary) did
not finish, and is reported with its stderr's last line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from argparse import Namespace
from pathlib import Path
from typing import Any, Optional

import msgspec

from corral.exit_codes import EXIT_FLIGHT_FAILED
from corral.metrics import CONSENSUS_SPREAD_M
from corral.scenario import Scenario
from corral.summary import RunSummary
from corral.sweeps import levels
from corral.sweeps.levels import level_name, levels_of
from corral.sweeps.table import columns, consensus_cell, contact_cell, flips_cell, number
from corral.theory.delay_margin import link_delay_report
from corral.verdict import LevelVerdict, contacts, problems, sweep_failed, sweep_line
from corral.watchdog import STEPS

PARAMETERS = levels.LINK
TOLERANCE_HIGH_MS = 500.0
TOLERANCE_STEP_MS = 10.0


class Row(msgspec.Struct):
    level: dict[str, float]
    exit_code: int
    final_spread_m: Optional[float]
    time_to_consensus_s: Optional[float]
    violations: Optional[int]
    flipped: dict[str, Optional[float]]  # UAV id -> when it flipped, s
    watchdog_ticks: dict[str, int]  # summed over the UAVs
    latency_p50_ms: Optional[float]
    latency_p99_ms: Optional[float]
    command_delay_s: Optional[float]  # the largest UAV's, at the end
    error: Optional[str] = None  # the run did not finish: its stderr's last line
    ground_contact: dict[str, tuple[str, float]] = {}  # UAV id -> ("floor" or "ceiling", since when, s)
    flight_failed: bool = False  # a flip, a violation or a ground contact (corral.verdict)
    problems: list[str] = []  # what failed the flight, a phrase each (corral.verdict.problems)
    verdict: Optional[str] = None  # the level's corral up's own line (corral.verdict.line)


def link_fault_flags(scenario: Scenario, level: dict[str, float]) -> list[str]:
    """``corral up``'s flags for ``level`` on every agent's link (a value of 0 adds nothing)."""
    out = []
    for name, value in level.items():
        if value > 0.0:
            for uid in scenario.ids:
                out += [f"--{name}", f"agent/{uid}={value:g}"]
    return out


def fly(scenario_path: Path, scenario: Scenario, level: dict[str, float], *, duration_s: float, folder: Path) -> Row:
    """One level: a realtime ``corral up`` and its row."""
    name = "-".join(f"{k}={v:g}" for k, v in level.items()) or "none"
    summary = folder / f"{name}.json"
    argv = [sys.executable, "-m", "corral", "up", str(scenario_path), "--headless", "--clock", "realtime"]
    argv += ["--duration", f"{duration_s:g}", "--run-dir", str(folder / name), "--summary", str(summary)]
    done = subprocess.run(argv + link_fault_flags(scenario, level), capture_output=True, text=True)
    if not summary.exists():
        last = (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or ["no summary"])[-1]
        return Row(level, done.returncode, None, None, None, {}, {}, None, None, None, error=last)
    judged = msgspec.json.decode(summary.read_bytes(), type=RunSummary)
    s = json.loads(summary.read_text())
    steps = dict.fromkeys(STEPS, 0)
    for u in s["uav"].values():
        for step, n in (u.get("watchdog_ticks") or {}).items():
            steps[step] = steps.get(step, 0) + n
    latency = s.get("control_latency_us") or {}
    delays = [u["command_delay_s"] for u in s["uav"].values() if "command_delay_s" in u]
    return Row(
        level=level,
        exit_code=done.returncode,
        final_spread_m=s["final_spread_m"],
        time_to_consensus_s=s["time_to_consensus_s"],
        violations=s["violations"],
        flipped={uid: u.flipped_at_s for uid, u in judged.uav.items() if u.flipped},
        watchdog_ticks={k: n for k, n in steps.items() if n},
        latency_p50_ms=None if latency.get("p50") is None else latency["p50"] / 1e3,
        latency_p99_ms=None if latency.get("p99") is None else latency["p99"] / 1e3,
        command_delay_s=max(delays) if delays else None,
        error=None
        if done.returncode in (0, EXIT_FLIGHT_FAILED)
        else (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or [""])[-1],
        ground_contact=contacts(judged),
        flight_failed=judged.flight_failed is True,
        problems=problems(judged),
        verdict=judged.verdict if isinstance(judged.verdict, str) else None,
    )


def passes(row: Row) -> bool:
    """Consensus within the run (spread under 5 cm, held to the end), 0 violations, no flip."""
    return (
        row.error is None
        and row.time_to_consensus_s is not None
        and row.final_spread_m is not None
        and row.final_spread_m < CONSENSUS_SPREAD_M
        and row.violations == 0
        and not row.flipped
    )


def tolerance_ms(scenario_path: Path, scenario: Scenario, *, duration_s: float, folder: Path) -> dict[str, Any]:
    """The largest delay each way on every agent's link that passes, to TOLERANCE_STEP_MS, by bisection."""
    tried: dict[float, bool] = {}

    def ok(ms: float) -> bool:
        if ms not in tried:
            tried[ms] = passes(
                fly(scenario_path, scenario, {"link-delay-ms": ms}, duration_s=duration_s, folder=folder)
            )
        return tried[ms]

    lo, hi = 0, round(TOLERANCE_HIGH_MS / TOLERANCE_STEP_MS)  # in steps
    if not ok(0.0):
        return {"tolerance_ms": None, "tried": _named(tried)}
    if ok(hi * TOLERANCE_STEP_MS):
        return {"tolerance_ms": TOLERANCE_HIGH_MS, "tried": _named(tried), "note": "passes at the highest tried"}
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if ok(mid * TOLERANCE_STEP_MS) else (lo, mid)
    return {"tolerance_ms": lo * TOLERANCE_STEP_MS, "first_failing_ms": hi * TOLERANCE_STEP_MS, "tried": _named(tried)}


def _named(tried: dict[float, bool]) -> dict[str, bool]:
    return {f"{ms:g}": v for ms, v in sorted(tried.items())}


def judged_levels(rows: list[Row]) -> list[LevelVerdict]:
    return [
        LevelVerdict(level_name(r.level), tuple(r.problems), r.time_to_consensus_s is not None, r.error) for r in rows
    ]


def flight_cell(row: Row) -> str:
    if row.error is not None:
        return f"did not finish: {row.error}"
    return "FAILED" if row.flight_failed else "ok"


def table(rows: list[Row]) -> str:
    """The readable table of the rows."""

    head = [
        "level",
        "spread cm",
        "consensus s",
        "viol.",
        "flips",
        "contact",
        "watchdog ticks",
        "p50 ms",
        "p99 ms",
        "delay s",
        "passes",
        "flight",
    ]
    lines = []
    for r in rows:
        steps = ", ".join(f"{k} {n}" for k, n in r.watchdog_ticks.items()) or "-"
        lines.append(
            [
                level_name(r.level),
                number(r.final_spread_m, 100.0),
                "-" if r.error is not None else consensus_cell(r.time_to_consensus_s),
                "-" if r.violations is None else str(r.violations),
                "-" if r.error is not None else flips_cell(r.flipped),
                "-" if r.error is not None else contact_cell(r.ground_contact),
                steps,
                number(r.latency_p50_ms, digits=1),
                number(r.latency_p99_ms, digits=1),
                number(r.command_delay_s),
                "yes" if passes(r) else "no",
                flight_cell(r),
            ]
        )
    return columns(head, lines)


def plot(rows: list[Row], margins: Optional[dict[str, float]], scenario: Scenario, path: Path) -> None:
    """The sweep's figure (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    delayed = [r for r in rows if r.final_spread_m is not None and "link-delay-ms" in r.level]
    if delayed:
        ms = [r.level["link-delay-ms"] for r in delayed]
        spread = [max(r.final_spread_m, 1e-6) for r in delayed]
        ok = [passes(r) for r in delayed]
        ax1.semilogy(ms, spread, "-", color="grey", linewidth=1)
        ax1.semilogy([m for m, o in zip(ms, ok) if o], [s for s, o in zip(spread, ok) if o], "o", label="passes")
        ax1.semilogy(
            [m for m, o in zip(ms, ok) if not o], [s for s, o in zip(spread, ok) if not o], "x", label="fails", ms=9
        )
    ax1.axhline(CONSENSUS_SPREAD_M, color="k", linestyle=":", linewidth=1, label="5 cm")
    for name, style in (("without_prediction", "--"), ("with_prediction", "-.")) if margins else ():
        ax1.axvline(margins[name], color="tab:red", linestyle=style, label=f"margin {name.replace('_', ' ')}")
    ax1.set(
        xlabel="link delay each way, every agent (ms)",
        ylabel="final spread of beta (m)",
        title=f"{scenario.name}, realtime: final spread against link delay",
    )
    ax1.legend(fontsize=7)
    names = [level_name(r.level) for r in rows]
    bottom = np.zeros(len(rows))
    for step in STEPS:
        counts = np.array([r.watchdog_ticks.get(step, 0) for r in rows], dtype=float)
        if counts.any():
            ax2.bar(range(len(rows)), counts, bottom=bottom, label=step)
            bottom += counts
    ax2.set_xticks(range(len(rows)), names, rotation=30, ha="right", fontsize=7)
    ax2.set(ylabel="ticks (all UAVs)", title="ticks per step of the vehicles' watchdog")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: Namespace, scenario: Scenario) -> int:
    duration_s = scenario.duration_s if args.duration is None else args.duration
    onboard = scenario.control.tracking == "onboard"  # (no loop carries the link's delay: no margin)
    margins = None if onboard else link_delay_report(scenario, 0.0)["margin_each_way_ms"]
    out: dict[str, Any] = {"scenario": scenario.name, "clock": "realtime", "duration_s": duration_s, "rows": []}
    out["margin_each_way_ms"] = margins
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="corral-faults-") as tmp:
        folder = Path(tmp)
        todo = levels_of(args.sweep or [])
        for k, level in enumerate(todo):
            print(
                f"corral faults: level {k + 1} of {len(todo)}: {level_name(level)}, {duration_s:g} s in real time",
                file=sys.stderr,
                flush=True,
            )
            rows.append(fly(Path(args.scenario), scenario, level, duration_s=duration_s, folder=folder))
            if rows[-1].verdict is not None:  # (what the level came to, as it comes)
                print(f"corral faults: {level_name(level)}: {rows[-1].verdict}", file=sys.stderr, flush=True)
        out["rows"] = [msgspec.to_builtins(r) for r in rows]
        if args.tolerance:
            out["tolerance"] = tolerance_ms(Path(args.scenario), scenario, duration_s=duration_s, folder=folder)
    if args.plot is not None and rows:
        plot(rows, margins, scenario, args.plot)
        out["plot"] = str(args.plot)
    levels = judged_levels(rows)
    if rows:
        out["verdict"] = sweep_line(levels, duration_s)
        out["flight_failed"] = sweep_failed(levels)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        if rows:
            print(table(rows))
        if margins is None:
            print(
                "delay margin: none to hold against (tracking onboard: each vehicle takes its own terms of (3) "
                "from its own state; only the neighbours' terms are late, by 4 times the delay)"
            )
        else:
            print(
                f"delay margin (corral check): {margins['without_prediction']:.0f} ms each way without prediction, "
                f"{margins['with_prediction']:.0f} ms with it (prediction {scenario.control.delay_prediction})"
            )
        if args.tolerance:
            t = out["tolerance"]
            found = "none" if t["tolerance_ms"] is None else f"{t['tolerance_ms']:g} ms each way"
            after = f" (first failing: {t['first_failing_ms']:g} ms)" if "first_failing_ms" in t else ""
            print(f"measured delay tolerance: {found}{after}")
        if args.plot is not None and rows:
            print(f"figure: {args.plot}")
    if not rows:
        return 0
    sys.stderr.flush()  # (the verdict is the last line, also where both streams share a pipe)
    print(out["verdict"], file=sys.stderr if args.json else sys.stdout, flush=True)  # (stdout: the table's, or JSON)
    if any(r.error is not None for r in rows):
        return 1  # a process failed, as corral up's exit status
    return EXIT_FLIGHT_FAILED if out["flight_failed"] else 0

"""``corral sim SCENARIO``: fly a scenario in one process, in lockstep
(:func:`corral.sim.runner.run`), and say on stderr how it went (one line; the summary
JSON with ``--summary``). Ctrl-C ends the run where it is: the summary and the recording
of the run so far are written, the line says it was interrupted, and the exit status is 130."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    options.add_plant(parser)
    options.add_duration(parser)
    options.add_summary(parser)
    parser.add_argument(
        "--record", type=valid.output_file, default=None, metavar="PATH.mcap", help="record every message to MCAP"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    options.add_edge_faults(parser)


def run(args: argparse.Namespace) -> int:
    from corral.exit_codes import EXIT_FLIGHT_FAILED, EXIT_INTERRUPTED
    from corral.sim.runner import run as fly
    from corral.sim.runner import write_summary

    scenario = options.load_scenario(args)
    for warning in options.resilience_warnings(scenario):
        print(f"corral sim: warning: {warning}", file=sys.stderr, flush=True)
    summary = fly(
        scenario,
        plant=args.plant,
        duration_s=args.duration,
        record=args.record,
        scenario_text=Path(args.scenario).read_text(),
        progress=not args.quiet,
        interruptible=True,
    )
    if args.summary is not None:
        write_summary(summary, args.summary)
    if args.summary is None or str(args.summary) != "-":
        s = summary
        rate = f"{s.real_time_factor:.1f}x real time" if s.real_time_factor else "–"
        stopped = f", interrupted by {s.interrupted}" if isinstance(s.interrupted, str) else ""
        print(
            f"{s.scenario} on {s.plant}: {s.sim_time_s:.1f} s simulated in {s.wall_time_s:.2f} s "
            f"({rate}){stopped}; {s.verdict}",
            flush=True,
        )  # (stdout: the run's result; warnings and progress are stderr's)
    if isinstance(summary.interrupted, str):
        return EXIT_INTERRUPTED
    return EXIT_FLIGHT_FAILED if summary.flight_failed else 0

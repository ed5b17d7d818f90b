"""``corral compare SCENARIO... --law paper --law linear [--law MODULE:CLASS] [--random N --seed S]``:
laws side by side on the same scenarios under the same faults.

Every law flies every scenario (the files given, and N random ones of the class
:mod:`corral.random_scenario` draws, seeds S, S+1, ...) in lockstep on MuJoCo with the
shipped vehicle, under the scenario's edge faults and the ``--edge-*`` flags'
(:mod:`corral.compare.flights`); with ``--link-delay-ms``, ``--link-jitter-ms`` or
``--link-loss`` (each on every agent's link) every flight is a realtime ``corral up``
instead, one at a time. It prints a line per law (:func:`corral.compare.report.table`),
with ``--plot F.png`` draws the distribution of the minimum margin per law, and ends with a
verdict line on stderr; exit 3 if any law failed any scenario (a flip, a violation, a ground
contact, a failure of the law), as ``corral faults`` does for a level.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import msgspec

from corral.exit_codes import EXIT_FLIGHT_FAILED
from corral.flags import args as valid
from corral.flags import link_faults, options
from corral.flags.args import BadInput

RANDOM_MAX = 10000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="*", type=valid.existing_file, metavar="SCENARIO", help="scenario files to fly (TOML)"
    )
    parser.add_argument(
        "--law",
        action="append",
        required=True,
        metavar="LAW",
        help="a law to fly (repeatable): paper, linear, MODULE:CLASS, PATH.py:CLASS or an entry point's name",
    )
    parser.add_argument("--random", type=valid.whole_number, default=0, metavar="N", help="N random scenarios too")
    parser.add_argument("--seed", type=valid.whole_number, default=1, metavar="S", help="the first random seed (1)")
    parser.add_argument(
        "--jobs", type=valid.whole_number, default=None, metavar="J", help="flights at once (default: the cores)"
    )
    parser.add_argument("--plot", type=valid.output_file, default=None, metavar="F.png", help="the margins' figure")
    parser.add_argument("--json", action="store_true", help="print every flight's row as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    link = parser.add_argument_group(
        "link faults on every agent's link (each flight a realtime corral up, one at a time)"
    )
    link.add_argument("--link-delay-ms", type=link_faults.delay_ms, default=None, metavar="MS", help="each way")
    link.add_argument("--link-jitter-ms", type=link_faults.delay_ms, default=None, metavar="MS", help="uniform +-MS")
    link.add_argument("--link-loss", type=link_faults.loss, default=None, metavar="P", help="per chunk (<= 0.5)")
    parser.add_argument(
        "--duration",
        type=valid.positive_number,
        default=None,
        metavar="S",
        help="simulated s per flight (default: each scenario's)",
    )
    options.add_edge_faults(parser, with_seed=False)  # (--seed is the random scenarios')


def run(args: argparse.Namespace) -> int:
    from corral.compare.flights import fly_all
    from corral.compare.report import failed_laws, plot, table, verdict

    if not args.scenario and not args.random:
        raise BadInput("SCENARIO", "give a scenario file or --random N")
    if args.random > RANDOM_MAX:
        raise BadInput("--random", f"at most {RANDOM_MAX}, got {args.random}")
    if len(set(args.law)) != len(args.law):
        raise BadInput("--law", "a law is given twice")
    from corral.scenario import resolved_law

    args.law = [resolved_law(law, Path.cwd()) for law in args.law]  # (a file named here: from this folder)
    from corral.laws.load import LawError, factory

    for law in args.law:  # (each loads before anything flies)
        try:
            factory(law)
        except LawError as exc:
            raise BadInput("--law", str(exc)) from None
    flights = _flights(args)
    jobs = 1 if _link_of(args) else args.jobs or os.cpu_count() or 1  # (realtime runs: one at a time)
    progress = None if args.quiet or not sys.stderr.isatty() else _progress
    rows = fly_all(flights, max(1, jobs), on_row=progress)
    if progress:
        print(file=sys.stderr)
    sys.stderr.flush()
    if args.json:
        print(json.dumps([msgspec.to_builtins(r) for r in rows], indent=1))
    else:
        print(table(rows))
    if args.plot is not None:
        n, how = len({r.scenario for r in rows}), "realtime, link faults" if _link_of(args) else "lockstep"
        plot(rows, f"{n} scenario{'s' if n != 1 else ''}, one flight per law each (MuJoCo, {how})", args.plot)
        print(f"corral compare: figure {args.plot}", file=sys.stderr)
    sys.stderr.flush()
    print(verdict(rows), file=sys.stderr if args.json else sys.stdout, flush=True)  # (stdout, unless JSON is)
    return EXIT_FLIGHT_FAILED if failed_laws(rows) else 0


def _link_of(args: argparse.Namespace) -> dict[str, float]:
    """The link faults of every agent's link (none: lockstep flights)."""
    given = {"link-delay-ms": args.link_delay_ms, "link-jitter-ms": args.link_jitter_ms, "link-loss": args.link_loss}
    return {k: v for k, v in given.items() if v}


def _progress(done: int, total: int) -> None:
    print(f"\rcorral compare: {done}/{total} flights", end="", file=sys.stderr, flush=True)


def _flights(args: argparse.Namespace) -> list:
    """Every (scenario, law) flight: the files first (each checked as any command checks
    one, with the ``--edge-*`` flags' faults), then the random ones."""
    from corral.compare.flights import Flight
    from corral.flags.edge_faults import faults_of
    from corral.random_scenario import duration_s, long_enough, scenario_text
    from corral.scenario import ScenarioError, decode, to_toml, with_faults

    out = []
    for path in args.scenario:
        one = argparse.Namespace(**{**vars(args), "scenario": path, "seed": None})
        scenario = options.load_scenario(one)  # (bad input names the file and the field)
        text = to_toml(scenario)
        out += [
            Flight(scenario.name, law, text, str(Path(path).parent), args.duration, link=_link_of(args))
            for law in args.law
        ]
    for seed in range(args.seed, args.seed + args.random):
        text = scenario_text(seed)
        try:
            scenario = decode(text, source=f"random-{seed}")
        except ScenarioError as exc:  # (the class is drawn to load: say so if one does not)
            raise BadInput("--random", str(exc)) from None
        faults = faults_of(args, {(e.from_, e.to) for e in scenario.edge})
        if faults:
            scenario = with_faults(scenario, faults)
            text = to_toml(scenario)
        long = long_enough(scenario)
        duration = args.duration if args.duration is not None else duration_s(scenario)
        out += [
            Flight(f"random-{seed}", law, text, str(Path.cwd()), duration, long, link=_link_of(args))
            for law in args.law
        ]
    return out

"""``corral faults SCENARIO --sweep NAME=V1,V2,... [--realtime] [--tolerance]``: a sweep of
fault levels, each flown and held to the theory. Edge faults in lockstep in this process
(:mod:`corral.sweeps.edge`), or with ``--realtime`` link faults in a realtime
``corral up`` per level (:mod:`corral.sweeps.link`); this module checks that
the flags fit the one chosen."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options
from corral.flags.args import BadInput
from corral.sweeps.levels import levels_of, sweep_spec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument(
        "--sweep",
        action="append",
        type=sweep_spec,
        metavar="NAME=V1,V2,...",
        help="edge-delay-ms, edge-jitter-ms or edge-loss on every edge; with --realtime link-delay-ms, "
        "link-jitter-ms or link-loss on every agent's link (repeatable: every combination)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="fly each level as a realtime corral up (headless) with link faults, against corral check's margins",
    )
    options.add_plant(parser)
    options.add_duration(parser, help="simulated s per level")
    parser.add_argument("--tolerance", action="store_true", help="bisect the largest delay that still passes")
    parser.add_argument("--plot", type=valid.output_file, default=None, metavar="PATH.png", help="the sweep's figure")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    options.add_edge_faults(parser)


def run(args: argparse.Namespace) -> int:
    from corral.sweeps import edge, link  # (the runner, MuJoCo: only when a sweep runs)

    scenario = options.load_scenario(args)
    if not args.sweep and not args.tolerance:
        raise BadInput("--sweep", "give at least one --sweep NAME=V1,V2,... or --tolerance")
    family = link if args.realtime else edge
    wrong = [name for name, _ in args.sweep or [] if name not in family.PARAMETERS]
    if wrong:
        kind = "link faults (link-*) with --realtime" if args.realtime else "edge faults (edge-*) without --realtime"
        raise BadInput("--sweep", f"{wrong[0]}: sweeps {kind}")
    if args.realtime and args.plant != "mujoco":
        raise BadInput("--plant", "a realtime run flies the MuJoCo plant")
    try:
        levels_of(args.sweep or [])
    except ValueError as exc:
        raise BadInput("--sweep", str(exc)) from None
    return family.main(args, scenario)

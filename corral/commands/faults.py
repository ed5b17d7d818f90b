"""``corral faults SCENARIO --sweep NAME=V1,V2,... [--realtime] [--tolerance]``: a sweep of
fault levels, each flown and held to the theory. Edge faults in lockstep in this process
(:mod:`corral.commands.edge_fault_sweep`), or with ``--realtime`` link faults in a realtime
``corral up`` per level (:mod:`corral.commands.link_fault_sweep`); this module checks that
the flags fit the one chosen."""

from __future__ import annotations

import argparse

from corral.commands import args as valid
from corral.commands import options
from corral.commands.args import BadInput


def faults_sweep_spec(text: str):
    """``--sweep``'s type, :func:`corral.commands.edge_fault_sweep.sweep_spec` (imported only when
    a ``--sweep`` is given: it loads the runner)."""
    from corral.commands.edge_fault_sweep import sweep_spec

    return sweep_spec(text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument(
        "--sweep",
        action="append",
        type=faults_sweep_spec,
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
    from corral.commands import edge_fault_sweep, link_fault_sweep

    scenario = options.load_scenario(args)
    if not args.sweep and not args.tolerance:
        raise BadInput("--sweep", "give at least one --sweep NAME=V1,V2,... or --tolerance")
    family = link_fault_sweep if args.realtime else edge_fault_sweep
    wrong = [name for name, _ in args.sweep or [] if name not in family.PARAMETERS]
    if wrong:
        kind = "link faults (link-*) with --realtime" if args.realtime else "edge faults (edge-*) without --realtime"
        raise BadInput("--sweep", f"{wrong[0]}: sweeps {kind}")
    if args.realtime and args.plant != "mujoco":
        raise BadInput("--plant", "a realtime run flies the MuJoCo plant")
    try:
        family.levels_of(args.sweep or [])
    except ValueError as exc:
        raise BadInput("--sweep", str(exc)) from None
    return family.main(args, scenario)

"""``corral new N``: write a scenario of N UAVs (:mod:`corral.new_scenario`): a graph kind, an
offset kind, the paper's clock, a box that holds them. It prints the TOML (or writes it to
``--out``, refusing to replace a file unless ``--force``), after loading it as every command
loads a scenario, so what it writes flies."""

from __future__ import annotations

import argparse
import sys

from corral.flags import args as valid
from corral.flags.args import BadInput
from corral.new_scenario import GRAPHS, OFFSETS

MAX_UAVS = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("n", type=valid.count, metavar="N", help="how many UAVs")
    parser.add_argument("--graph", choices=GRAPHS, default="ring-chords", help="the graph kind (ring-chords)")
    parser.add_argument(
        "--degree", type=valid.count, default=2, metavar="D", help="circulant: each UAV hears D on each side (2)"
    )
    parser.add_argument("--offset", choices=OFFSETS, default="circle", help="the formation offsets (circle)")
    parser.add_argument("--seed", type=valid.whole_number, default=1, metavar="S", help="random: the seed (1)")
    parser.add_argument("--name", type=valid.swarm_id, default=None, help="the scenario's name (GRAPH-N)")
    parser.add_argument("--duration", type=valid.positive_number, default=30.0, metavar="S", help="simulated s (30)")
    parser.add_argument(
        "--share-delay-ticks",
        type=valid.whole_number,
        default=0,
        metavar="D",
        help="lockstep: a share is heard D ticks after it is sent ([clock] share_delay_ticks; 0)",
    )
    parser.add_argument("--out", type=valid.output_file, default=None, metavar="FILE.toml", help="write it here")
    parser.add_argument("--force", action="store_true", help="replace --out if it exists")


def run(args: argparse.Namespace) -> int:
    from corral.new_scenario import scenario_text
    from corral.scenario import ScenarioError, decode

    if args.n > MAX_UAVS:
        raise BadInput("N", f"at most {MAX_UAVS} UAVs, got {args.n}")
    if args.out is not None and args.out.exists() and not args.force:
        raise BadInput("--out", f"{args.out} exists (--force replaces it)")
    try:
        text = scenario_text(
            args.n,
            graph=args.graph,
            offset=args.offset,
            seed=args.seed,
            degree=args.degree,
            name=args.name,
            duration_s=args.duration,
            share_delay_ticks=args.share_delay_ticks,
        )
    except ValueError as exc:
        raise BadInput("--degree" if args.graph == "circulant" else "N", str(exc)) from None
    try:
        decode(text, source=str(args.out or "corral new"))
    except ScenarioError as exc:  # (a generator's bug: never written)
        raise BadInput("N", str(exc)) from None
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"corral new: {args.n} UAVs, {args.graph}, {args.offset}: {args.out}", file=sys.stderr)
    return 0

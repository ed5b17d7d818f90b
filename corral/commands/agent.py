"""``corral agent SCENARIO --id I --swarm ID [ZENOH]``: UAV I's controller as a process
(:mod:`corral.agents.process`; ``corral up`` starts one per UAV)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options
from corral.flags.args import BadInput


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument(
        "--id", type=valid.uav_id, required=True, metavar="I", help="the UAV this agent flies (its id in the scenario)"
    )
    options.add_swarm_flags(parser)
    options.add_clock(parser)
    parser.add_argument(
        "--counts-out", default=None, type=valid.output_file, metavar="PATH", help="write message counts here at exit"
    )
    options.add_plant_silence(parser)


def run(args: argparse.Namespace) -> int:
    from corral.agents.process import main
    from corral.laws.load import make_law

    scenario = options.load_scenario(args)
    if args.id not in scenario.ids:
        raise BadInput("--id", f"UAV {args.id} is not in {args.scenario} (its UAVs: {scenario.ids})")
    conf = options.zenoh_config_of(args, loop=True, login=("agent", args.id))
    return main(
        conf,
        str(args.scenario),
        uav_id=args.id,
        swarm=args.swarm,
        clock=args.clock,
        counts_out=args.counts_out,
        plant_silence_s=args.plant_silence_s,
        make_law=make_law,
    )

"""``corral record SCENARIO --swarm ID [ZENOH] --out FILE.mcap``: every message of a swarm
into an MCAP file, as a process (:mod:`corral.recording.process`; ``corral up --record``
starts it)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    options.add_swarm_flags(parser)
    parser.add_argument(
        "--out", type=valid.output_file, required=True, metavar="FILE.mcap", help="the MCAP file to write"
    )
    options.add_plant_silence(parser)


def run(args: argparse.Namespace) -> int:
    from corral.recording.process import main

    options.load_scenario(args)
    conf = options.zenoh_config_of(args, loop=False, login=("recorder", 0))
    return main(conf, str(args.scenario), swarm=args.swarm, out=str(args.out), plant_silence_s=args.plant_silence_s)

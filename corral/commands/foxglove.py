"""``corral foxglove SCENARIO --swarm ID [ZENOH] [--host H] [--port P]``: a running swarm
streamed to the Foxglove app, as a process (:mod:`corral.foxglove.process`;
``corral up --foxglove`` starts it)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    options.add_swarm_flags(parser)
    options.add_bind(parser, options.FOXGLOVE_PORT)
    parser.add_argument(
        "--rate-hz",
        type=valid.positive_number,
        default=30.0,
        metavar="HZ",
        help="plant/states queries per second of wall time while a client watches the states (default 30)",
    )
    options.add_plant_silence(parser)


def run(args: argparse.Namespace) -> int:
    from corral.foxglove.process import main

    options.load_scenario(args)
    conf, a = options.zenoh_config_of(args, loop=False, login=None), args
    serve = {"host": a.host, "port": a.port, "rate_hz": a.rate_hz}
    return main(conf, str(a.scenario), swarm=a.swarm, **serve, plant_silence_s=a.plant_silence_s)

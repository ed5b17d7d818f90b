"""``corral dashboard SCENARIO --swarm ID [ZENOH] [--host H] [--port P] [--token T | --no-token]``:
the browser dashboard of a running swarm, as a process (:mod:`corral.dashboard.process`;
``corral up`` starts it unless ``--headless``). Its page needs a token: ``--token``, else
``CORRAL_DASHBOARD_TOKEN`` (how ``corral up`` hands it its run's), else a new one; it is in
the URL the process prints. ``--no-token``: none, on loopback only."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    options.add_swarm_flags(parser)
    options.add_bind(parser, options.DASHBOARD_PORT)
    options.add_dashboard_token(parser)
    options.add_clock(parser, "unknown", choices=(*options.CLOCKS, "unknown"), help="the run's clock, for display")
    parser.add_argument(
        "--draw-hz",
        type=valid.positive_number,
        default=30.0,
        metavar="HZ",
        help="scene updates per second of wall time (default 30)",
    )
    options.add_plant_silence(parser)


def run(args: argparse.Namespace) -> int:
    from corral.dashboard.process import main

    options.load_scenario(args)
    conf, a = options.zenoh_config_of(args, loop=False, login=("dashboard", 0)), args
    token = options.dashboard_token_of(a, a.host, prog="corral dashboard")
    view = {"host": a.host, "port": a.port, "clock": a.clock, "draw_hz": a.draw_hz, "token": token}
    return main(conf, str(a.scenario), swarm=a.swarm, **view, plant_silence_s=a.plant_silence_s)

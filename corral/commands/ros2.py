"""``corral ros2 SCENARIO --swarm ID [ZENOH] [--domain N] [--rate-hz HZ] [--no-edits]``: a
running swarm published on ROS 2 topics in rmw_zenoh's wire format, with services that edit
it, as a process (:mod:`corral.ros2.process`; ``corral up --ros2`` starts it). In secure
mode it logs in as ``ros2-0`` (``--credentials``)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from corral.ros2.keys import DEFAULT_DOMAIN, RATE_HZ

    options.add_scenario(parser)
    options.add_swarm_flags(parser)
    parser.add_argument(
        "--domain",
        type=valid.ros_domain,
        default=DEFAULT_DOMAIN,
        metavar="N",
        help=f"the ROS_DOMAIN_ID the ROS 2 machines use (default {DEFAULT_DOMAIN})",
    )
    parser.add_argument(
        "--rate-hz",
        type=valid.positive_number,
        default=RATE_HZ,
        metavar="HZ",
        help=f"plant/states queries per second of wall time while a subscriber watches, each a message on "
        f"every watched topic (default {RATE_HZ:g}: about 2 %% of a core while every topic is watched; 5: 1 %%)",
    )
    parser.add_argument(
        "--no-edits",
        action="store_true",
        help="answer every request of its services (/corral/edit, /corral/pause, /corral/resume, /corral/reset) "
        "refused, sending nothing to the supervisor (corral up --secure --ros2 gives it without --ros2-edits)",
    )
    options.add_plant_silence(parser)


def run(args: argparse.Namespace) -> int:
    from corral.ros2.process import main

    options.load_scenario(args)
    conf = options.zenoh_config_of(args, loop=False, login=("ros2", "0"))
    return main(
        conf,
        str(args.scenario),
        swarm=args.swarm,
        domain=args.domain,
        rate_hz=args.rate_hz,
        plant_silence_s=args.plant_silence_s,
        edits=not args.no_edits,
    )

"""``corral ros2 SCENARIO --swarm ID [ZENOH] [--domain N] [--rate-hz HZ] [--rmw zenoh|dds]
[--no-edits]``: a running swarm published on ROS 2 topics, with services that edit it, as a
process: in rmw_zenoh's wire format on the swarm's Zenoh network (``--rmw zenoh``, the
default: :mod:`corral.ros2.process`), or as a native ROS 2 node through rclpy on DDS
(``--rmw dds``: :mod:`corral.ros2.dds`, needs the ``ros2`` extra). ``corral up --ros2
[--ros2-rmw dds]`` starts it. In secure mode it logs in to the swarm's router as ``ros2-0``
(``--credentials``)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options
from corral.flags.args import BadInput

RMWS = ("zenoh", "dds")
EXTRA = "pip install 'corral[ros2]'"
DDS_PACKAGES = (
    "rclpy",
    "builtin_interfaces",
    "geometry_msgs",
    "nav_msgs",
    "std_msgs",
    "std_srvs",
    "visualization_msgs",
)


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
        "--rmw",
        choices=RMWS,
        default="zenoh",
        help="zenoh (default): rmw_zenoh's wire on the swarm's router, for ROS 2 machines connected to it; "
        f"dds: a native ROS 2 node through rclpy (Fast DDS, Jazzy's default), needs {EXTRA}",
    )
    parser.add_argument(
        "--no-edits",
        action="store_true",
        help="answer every request of its services (/corral/edit, /corral/pause, /corral/resume, /corral/reset) "
        "refused, sending nothing to the supervisor (corral up gives it in a --secure run or with --ros2-rmw dds, "
        "unless --ros2-edits)",
    )
    options.add_plant_silence(parser)


def require_dds(flag: str = "--rmw") -> None:
    """BadInput (exit 2) naming the extra to install, unless ROS 2's client library and the
    message packages import."""
    import importlib

    for package in DDS_PACKAGES:
        try:
            importlib.import_module(package)
        except ImportError as exc:
            raise BadInput(flag, f"dds needs ROS 2 Jazzy's rclpy and message packages ({exc}): {EXTRA}") from None


def run(args: argparse.Namespace) -> int:
    options.load_scenario(args)
    if args.rmw == "dds":
        require_dds()
        from corral.ros2.dds import main
    else:
        from corral.ros2.process import main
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

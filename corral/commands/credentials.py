"""``corral credentials SCENARIO --swarm ID --out DIR``: the credentials, router users and
ACL of a secure swarm started by hand (:func:`corral.net.secure.write_secrets`;
docs/security.md); prints DIR."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument(
        "--swarm", required=True, type=valid.swarm_id, help="swarm id: the key prefix corral/<swarm>/ of the ACL"
    )
    parser.add_argument(
        "--out",
        type=valid.output_dir,
        required=True,
        metavar="DIR",
        help="folder for every process's credential file, the router's users and its ACL",
    )
    parser.add_argument(
        "--ros2",
        type=valid.ros_domain,
        default=None,
        metavar="DOMAIN",
        help="also the ROS 2 bridge's user ros2-0 (corral ros2 --domain DOMAIN) and ros2-node-0, the ROS 2 "
        "machines' login, in that ROS domain",
    )
    parser.add_argument(
        "--ros2-edits", action="store_true", help="with --ros2: the bridge may send edits on to the supervisor"
    )


def run(args: argparse.Namespace) -> int:
    from corral.acl import Ros2Access
    from corral.flags.args import BadInput
    from corral.net.secure import write_secrets

    if args.ros2_edits and args.ros2 is None:
        raise BadInput("--ros2-edits", "needs --ros2 DOMAIN (the bridge it grants edits)")
    ros2 = None if args.ros2 is None else Ros2Access(args.ros2, edits=args.ros2_edits)
    write_secrets(args.out, args.swarm, options.load_scenario(args).ids, ros2)
    print(args.out)
    return 0

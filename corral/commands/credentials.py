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


def run(args: argparse.Namespace) -> int:
    from corral.net.secure import write_secrets

    write_secrets(args.out, args.swarm, options.load_scenario(args).ids)
    print(args.out)
    return 0

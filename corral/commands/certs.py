"""``corral certs --out DIR [--host H ...]``: a CA and a router certificate for Zenoh's
``tls/`` links (secure mode between machines; docs/security.md), made by
:func:`corral.net.certs.make_certs`."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.net.certs import make_certs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=valid.output_dir,
        required=True,
        metavar="DIR",
        help="folder for the CA and the router's certificate and key",
    )
    parser.add_argument(
        "--host",
        action="append",
        type=valid.host,
        metavar="HOST",
        help="an address the clients reach the router at (repeatable; localhost and 127.0.0.1 always)",
    )
    parser.add_argument("--days", type=valid.positive_number, default=30.0, metavar="D", help="validity (default 30)")


def run(args: argparse.Namespace) -> int:
    """Make the files and print their paths."""
    for path in make_certs(args.out, args.host or (), days=args.days).values():
        print(path)
    return 0

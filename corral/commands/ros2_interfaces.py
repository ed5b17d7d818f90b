"""``corral ros2-interfaces [--prefix P] [--force]``: the ROS 2 interface packages PyPI lacks,
``tf2_msgs`` (``/tf``'s TFMessage) and ``corral_msgs`` (the ``/corral/edit`` service), built
with Jazzy's rosidl generators, gcc and g++ and installed into this Python's prefix, the venv
(:mod:`corral.ros2.interfaces`; ``make setup`` runs it). Quick when they are installed already.
Exit 1, one line naming what is missing (a compiler, a header, a generator), nothing installed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from corral.exit_codes import EXIT_FAILURE
from corral.flags import args as valid


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--prefix",
        type=valid.output_dir,
        default=None,
        metavar="P",
        help="the Python prefix to install into (default: this Python's sys.prefix, the venv); another one needs "
        "its lib/ on LD_LIBRARY_PATH and its site-packages on PYTHONPATH",
    )
    parser.add_argument(
        "--force", action="store_true", help="build and install again even when the installed ones are the same"
    )


def run(args: argparse.Namespace) -> int:
    """Build both packages (or find them installed) and print a line for each."""
    from corral.ros2.interfaces.build import build_all
    from corral.ros2.interfaces.generate import InterfaceBuildError

    def report(done) -> None:
        top = next(iter(sorted(done.hashes.items())), ("", ""))
        how = f"built and installed in {done.seconds:.1f} s" if done.built else "installed already, the same"
        print(f"{done.package}: {how} ({done.prefix}; {top[0]} {top[1]})", flush=True)

    try:
        build_all(args.prefix, force=args.force, report=report)
    except InterfaceBuildError as exc:
        print(f"corral ros2-interfaces: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    if args.prefix is not None and Path(args.prefix).resolve() != Path(sys.prefix).resolve():
        print(f"(outside this Python's prefix: put {Path(args.prefix).resolve() / 'lib'} on LD_LIBRARY_PATH)")
    return 0

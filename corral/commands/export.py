"""``corral export RUN.mcap --foxglove OUT.mcap``: a recording as Foxglove opens it
(:mod:`corral.foxglove.export`), or ``--ros2 OUT`` as a rosbag2 bag (:mod:`corral.ros2.bag`)."""

from __future__ import annotations

import argparse
import sys

from corral.flags import args as valid
from corral.flags.args import BadInput
from corral.scenario import ScenarioError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "recording", type=valid.mcap_file, metavar="RUN.mcap", help="a recording of corral sim or corral up (--record)"
    )
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument(
        "--foxglove", type=valid.output_file, metavar="OUT.mcap", help="the MCAP file to write, for the Foxglove app"
    )
    out.add_argument(
        "--ros2",
        type=valid.output_dir,
        metavar="OUT",
        help="the rosbag2 bag directory to write (MCAP storage, CDR; a bag there is replaced), for ros2 bag and RViz2",
    )


def run(args: argparse.Namespace) -> int:
    """Export, and say on stderr what was written."""
    flag, target = ("--foxglove", args.foxglove) if args.foxglove is not None else ("--ros2", args.ros2)
    if target.resolve() == args.recording.resolve() or args.recording.resolve().is_relative_to(target.resolve()):
        raise BadInput(flag, f"is or holds the recording itself: {str(target)!r}")
    try:
        if args.foxglove is not None:
            from corral.foxglove.export import export

            result = export(args.recording, args.foxglove)
        else:
            from corral.ros2.bag import export_bag, replaceable

            if not replaceable(args.ros2):
                raise BadInput("--ros2", f"is a directory that is neither empty nor a bag: {str(args.ros2)!r}")
            result = export_bag(args.recording, args.ros2)
    except ScenarioError as exc:
        raise BadInput("RUN.mcap", str(exc)) from None
    rejected = f"; left out as invalid: {result.rejected}" if result.rejected else ""
    what = "channels" if args.foxglove is not None else "topics"
    print(
        f"{target}: {result.messages} messages on {len(result.by_topic)} {what} "
        f"from {args.recording} in {result.wall_s:.2f} s{rejected}",
        file=sys.stderr,
    )
    return 0

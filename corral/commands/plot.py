"""``corral plot RECORDING.mcap --out DIR``: the paper's figures from a recording, drawn by
:mod:`corral.recording.figures` (which lists them) with matplotlib."""

from __future__ import annotations

import argparse
from pathlib import Path

from corral.flags import args as valid
from corral.flags.args import BadInput
from corral.scenario import ScenarioError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "recording",
        type=valid.mcap_file,
        metavar="RECORDING.mcap",
        help="a recording of corral sim or corral up (--record)",
    )
    parser.add_argument(
        "--out",
        type=valid.output_dir,
        default=Path("plots"),
        metavar="DIR",
        help="folder for the PNG files (default: plots)",
    )


def run(args: argparse.Namespace) -> int:
    """Write the figures and print their paths; a recording that does not read, or a folder
    that cannot be written, is bad input naming it."""
    from corral.recording.figures import plot  # (numpy and matplotlib: only when it draws)

    try:
        paths = plot(args.recording, args.out)
    except (ScenarioError, OSError) as exc:
        at_out = isinstance(exc, OSError) and str(exc.filename or "").startswith(str(args.out))
        raise BadInput("--out" if at_out else "RECORDING.mcap", str(exc)) from None
    for path in paths:
        print(path)
    return 0

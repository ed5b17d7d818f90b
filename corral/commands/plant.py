"""``corral plant SCENARIO --swarm ID [ZENOH]``: the MuJoCo plant as a process
(:mod:`corral.plant.process`; ``corral up`` starts it)."""

from __future__ import annotations

import argparse

from corral.flags import args as valid
from corral.flags import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    options.add_swarm_flags(parser)
    options.add_clock(parser)
    options.add_duration(parser)
    parser.add_argument(
        "--summary-out",
        default=None,
        type=valid.output_file,
        metavar="PATH",
        help="write the plant's summary here at the end",
    )
    parser.add_argument(
        "--shard",
        type=valid.whole_number,
        default=0,
        metavar="K",
        help="fly shard K of --shards (0, the lead, keeps the clock and the metrics; lockstep)",
    )
    parser.add_argument(
        "--shards", type=valid.count, default=1, metavar="N", help="the plant's shards in all (default 1)"
    )
    parser.add_argument(
        "--await-recorder",
        action="store_true",
        help="tick 0 waits for the recorder's liveliness token too, as for every agent's, so the recording holds"
        " the run from its first tick (corral up passes it with --record)",
    )


def run(args: argparse.Namespace) -> int:
    from corral.plant.process import main
    from corral.sim.runner import trackers_of

    scenario = options.load_scenario(args)
    if not 0 <= args.shard < args.shards <= len(scenario.uav):
        raise valid.BadInput(
            "--shard", f"shard {args.shard} of {args.shards}: needs 0 <= K < N <= {len(scenario.uav)} UAVs"
        )
    if args.shards > 1 and args.clock != "lockstep":
        raise valid.BadInput("--shards", "plant shards fly lockstep only (realtime shards are not built)")
    conf, out = options.zenoh_config_of(args, loop=True, login=("plant", 0)), args.summary_out
    return main(
        conf,
        str(args.scenario),
        swarm=args.swarm,
        clock=args.clock,
        duration_s=args.duration,
        summary_out=out,
        await_recorder=args.await_recorder,
        trackers=trackers_of,  # the paper's loops onboard, where the scenario tracks there (MuJoCo: a rigid body)
        shard=args.shard,
        shards=args.shards,
    )

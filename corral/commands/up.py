"""``corral up SCENARIO``: the whole swarm as processes (router, plant, agents, recorder,
dashboard, Foxglove and ROS 2 bridges, link-fault proxies), started and watched by
:func:`corral.up.process.main`. This module checks the flags that do not go
together, warns before a dashboard binds anything but loopback, picks the swarm id and the
dashboard's token."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from corral.flags import args as valid
from corral.flags import options
from corral.flags.args import BadInput

WATCHED_S = 24 * 3600.0  # --foxglove or --ros2 without --duration: a day, Ctrl-C ends it sooner


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    options.add_scenario(p)
    options.add_edge_faults(p)
    p.add_argument("--headless", action="store_true", help="no dashboard")
    options.add_duration(p)
    options.add_clock(p)
    options.add_summary(p)
    p.add_argument(
        "--record", type=valid.output_file, default=None, metavar="PATH.mcap", help="record every message to MCAP"
    )
    p.add_argument(
        "--run-dir",
        type=valid.output_dir,
        default=None,
        metavar="DIR",
        help="run.json, logs and counts (default: a new runs/up-<time>); one corral up at a time "
        "(a run dir in use is refused)",
    )
    p.add_argument(
        "--router",
        default=None,
        type=valid.endpoint,
        metavar="ENDPOINT",
        help="use this running router instead of starting one",
    )
    p.add_argument(
        "--swarm", default=None, type=valid.swarm_id, help="swarm id (default: scenario name + random suffix)"
    )
    options.add_bind(p, options.DASHBOARD_PORT, server="dashboard")
    options.add_dashboard_token(p, server="dashboard")
    p.add_argument(
        "--links",
        choices=("auto", "peer", "routed"),
        default="auto",
        help="plant and agents link directly as Zenoh peers, or all through the router (auto: peers up to 4 UAVs)",
    )
    p.add_argument(
        "--plant-shards",
        type=valid.count,
        default=1,
        metavar="K",
        help="fly the UAVs in K plant processes, each a contiguous range of them (lockstep; default 1)",
    )
    p.add_argument(
        "--restart",
        choices=("on-failure", "never"),
        default="on-failure",
        help="start a child that dies again, after 0.5 s doubling to 8 s, at most 5 times (never the plant); "
        "default on-failure",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="user/password on every link, an ACL from the scenario, every process a client of the router "
        "(credentials per run in DIR/credentials; docs/security.md)",
    )
    p.add_argument(
        "--tls", action="store_true", help="with --secure: tls/ links on loopback (a CA and certificate in DIR/certs)"
    )
    options.add_link_faults(p)
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=options.FOXGLOVE_PORT,
        default=None,
        type=valid.port,
        metavar="PORT",
        help="also stream the swarm to the Foxglove app over its WebSocket protocol, on 127.0.0.1:PORT "
        f"(default {options.FOXGLOVE_PORT}; the next free one if busy)",
    )
    p.add_argument(
        "--ros2",
        nargs="?",
        const=0,
        default=None,
        type=valid.ros_domain,
        metavar="DOMAIN",
        help="also publish the swarm on ROS 2 topics in rmw_zenoh's format, in ROS_DOMAIN_ID DOMAIN "
        "(default 0), for ROS 2 machines connected to the run's router, with services that edit it (docs/ros2.md)",
    )
    p.add_argument(
        "--ros2-edits",
        action="store_true",
        help="with --ros2 and --secure or --ros2-rmw dds: grant the ROS 2 bridge edits (its services send them "
        "on to the supervisor; without this flag they answer refused: DDS has no access control of its own)",
    )
    p.add_argument(
        "--ros2-rmw",
        choices=("zenoh", "dds"),
        default=None,
        help="--ros2's middleware: zenoh (default, rmw_zenoh's wire on the run's router) or dds "
        "(a native ROS 2 node through rclpy, on DDS: pip install 'corral[ros2]')",
    )


def run(args: argparse.Namespace) -> int:
    from corral.dashboard.exposure import exposure_warning
    from corral.up.process import UpOptions, main

    scenario = options.load_scenario(args)
    for warning in options.resilience_warnings(scenario):
        print(f"corral up: warning: {warning}", file=sys.stderr, flush=True)
    token = None
    if not args.headless:  # (its own, or none: a loopback dashboard only)
        token = options.dashboard_token_of(args, args.dashboard_host, prog="corral up", server="dashboard")
    if not args.headless and (warning := exposure_warning(args.dashboard_host, prog="corral up")) is not None:
        print(warning, file=sys.stderr, flush=True)
    if args.tls and not args.secure:
        raise BadInput("--tls", "needs --secure (TLS links carry the secure swarm's credentials)")
    if args.secure and args.router is not None:
        raise BadInput("--secure", "starts its own router (for a router of your own, see corral credentials)")
    link_faults = _link_faults(args, scenario.ids)
    if args.plant_shards > len(scenario.uav):
        raise BadInput(
            "--plant-shards", f"{args.plant_shards} shards for {len(scenario.uav)} UAVs: at most one per UAV"
        )
    if args.plant_shards > 1 and args.clock != "lockstep":
        raise BadInput("--plant-shards", "plant shards fly lockstep only (realtime shards are not built)")
    if args.plant_shards > 1 and args.secure:
        raise BadInput("--plant-shards", "is not built for --secure (the shards have no users in the ACL)")
    if args.foxglove is not None and args.secure:
        raise BadInput("--foxglove", "is not built for --secure (the Foxglove bridge has no user in its ACL)")
    if args.ros2_edits and (args.ros2 is None or not (args.secure or args.ros2_rmw == "dds")):
        raise BadInput(
            "--ros2-edits",
            "grants the ROS 2 bridge edits where they are off: give it with --ros2 and --secure or --ros2-rmw dds "
            "(otherwise the bridge's services edit already, as any client of the run's router may)",
        )
    if args.ros2_rmw is not None and args.ros2 is None:
        raise BadInput("--ros2-rmw", "needs --ros2")
    if args.ros2_rmw == "dds":
        from corral.commands.ros2 import require_dds

        require_dds("--ros2-rmw")
    duration_s = args.duration
    if duration_s is None and (args.foxglove is not None or args.ros2 is not None):
        duration_s = WATCHED_S  # (time to connect the Foxglove app or RViz2: until Ctrl-C)
        what = "--foxglove" if args.foxglove is not None else "--ros2"
        print(
            f"corral up: {what} without --duration: flies until Ctrl-C (at most {WATCHED_S / 3600:g} h)",
            file=sys.stderr,
        )
    up = UpOptions(
        scenario_path=Path(args.scenario),
        run_dir=args.run_dir or default_run_dir(),
        swarm=args.swarm or default_swarm(scenario.name),
        clock=args.clock,
        duration_s=duration_s,
        router=args.router,
        record=args.record,
        summary=args.summary,
        headless=args.headless,
        dashboard_host=args.dashboard_host,
        dashboard_port=args.dashboard_port,
        dashboard_token=token,
        links=args.links,
        secure=args.secure,
        tls=args.tls,
        link_faults=link_faults,
        restart=args.restart,
        plant_shards=args.plant_shards,
        foxglove_port=args.foxglove,
        ros2_domain=args.ros2,
        ros2_edits=args.ros2_edits,
        ros2_rmw=args.ros2_rmw or "zenoh",
        changed_scenario=_has_edge_flags(args) or args.seed is not None,
    )
    return main(up, scenario)


def default_run_dir(parent: Path = Path("runs")) -> Path:
    """``runs/up-<time>``, or ``-2``, ``-3`` ... after it if that one is there: a run dir the
    user did not name is a new one (one they named and another run holds is refused:
    :mod:`corral.up.run_lock`)."""
    stem = time.strftime("up-%Y%m%d-%H%M%S")
    path, n = parent / stem, 1
    while path.exists():
        n += 1
        path = parent / f"{stem}-{n}"
    return path


def default_swarm(scenario_name: str) -> str:
    """The swarm id when none is given: the scenario's name and a random suffix, cut to a
    length every child accepts (:func:`corral.flags.args.swarm_id_of`)."""
    import secrets  # (here: it loads OpenSSL, 4.5 MB that every agent, plant and tool would carry)

    return valid.swarm_id_of(scenario_name, secrets.token_hex(3))


def _has_edge_flags(args: argparse.Namespace) -> bool:
    from corral.flags.edge_faults import FLAGS

    return any(getattr(args, valid.dest(f)) for f in FLAGS)


def _link_faults(args: argparse.Namespace, uav_ids: list[int]) -> dict:
    """``corral up``'s ``--link-*`` flags: faulted target -> its link's settings."""
    from corral.flags.link_faults import UP_FLAGS, settings_of

    faults = settings_of(args, uav_ids, headless=args.headless, record=args.record is not None)
    if faults and args.secure:
        flag = next(f for f in UP_FLAGS if getattr(args, valid.dest(f)))
        raise BadInput(flag, "link faults are not built for --secure (the proxies have no user in its ACL)")
    return faults

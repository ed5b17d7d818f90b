"""``corral compose SCENARIO [--out FILE]``: a scenario's swarm as a docker-compose file.

One container per process, as ``corral up`` starts them, minus the supervisor: the router,
the plant, one agent per UAV, the recorder and the dashboard (its page published on the
host's loopback, port 8080; its URL with its token, new at each start, in its log). The
top-level ``docker-compose.yml`` is this module's output for ``topologies/paper-sim.toml``
(a test keeps the two equal). :func:`corral.up.compose.swarm_commands` writes every corral
process's command line, for the compose file and for processes started by hand on several
machines alike.

**The router is the official ``eclipse/zenoh`` image (zenohd)** at the version of the
installed eclipse-zenoh Python package, which also pins the package in corral's image
(the build argument ``ZENOH_VERSION``): one Zenoh release on both ends of every link.
zenohd's defaults are not corral's (:mod:`corral.net.session`), so its flags set corral's:
``--listen tcp/0.0.0.0:7447`` (every container's interface, IPv4: zenohd's default
``tcp/[::]:7447`` needs IPv6, which Docker networks often lack),
``--no-multicast-scouting`` (corral's sessions never scout; everything meets at the
router's name), ``--rest-http-port none`` (no REST API: nothing uses it, and it would be
one more open port), ``--cfg transport/link/tx/lease:1000`` (the lease of every corral
session, so that the clients' view of a frozen router also expires within a second).
``corral router`` is the same Zenoh runtime in a Python session; outside containers it
needs no image.

**Links.** As ``corral up --links auto``: up to 4 UAVs the plant and the agents are
Zenoh peers, each with ``--listen tcp/0.0.0.0:0`` (Zenoh advertises the container's
address on the compose network, so the other peers can open direct links after meeting
at the router), which saves the router's hop; above 4 (or ``--links routed``) they are
clients of the router, as the tools always are. A peer retries its router until it is up;
a client exits at once if the router is not listening yet, so every corral container but
the plant restarts on failure (a restarted agent joins the flight under way, as with
``corral up --restart on-failure``). The plant is never restarted: a new plant would start
the flight again from tick 0. When the plant ends its run the others leave with exit 0 and
stay down; if it dies they leave after ``--plant-silence-s`` with exit 1, and are started
again to wait (60 s each time) for a plant that is not coming (:mod:`corral.plant_presence`).
The loop's network is ``internal`` (no route off the host's compose network); the
dashboard alone is also on a second network, for its published port.

There is no supervisor: the swarm flies the scenario's graph and offsets (configuration
version 0), and edits from the dashboard are not answered. Paths in the file are relative
to the file's folder (the current one on stdout): the build context is corral's source
tree, the scenario's folder is mounted read-only at ``/scenarios`` (trace files next to
it come along), and the recording and the plant's summary go to the ``runs`` volume.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from corral.flags import args as valid
from corral.flags import options
from corral.up.compose import main


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument("--out", type=valid.output_file, default=None, metavar="FILE", help="default: stdout")
    parser.add_argument(
        "--swarm", default=None, type=valid.swarm_id, help="swarm id (default: scenario name + -compose)"
    )
    options.add_clock(parser, "realtime", help="lockstep or realtime (default realtime; lockstep with --hosts)")
    parser.set_defaults(clock=None)  # (resolved in run: it depends on --hosts)
    options.add_duration(parser, help="the plant's (default: the scenario's)")
    parser.add_argument(
        "--links", choices=("auto", "peer", "routed"), default="auto", help="as corral up's (auto: peers up to 4 UAVs)"
    )
    parser.add_argument(
        "--hosts",
        type=valid.hosts,
        default=None,
        metavar="ADDR,ADDR,...",
        help="a swarm over these hosts instead: a bash script each (its router, plant shard, agents; lockstep)",
    )
    parser.add_argument("--out-dir", type=Path, default=Path("."), metavar="DIR", help="--hosts: where (default .)")
    parser.add_argument("--runs-dir", default="runs", metavar="DIR", help="--hosts: the plants' summaries (runs)")


def run(args: argparse.Namespace) -> int:
    scenario = options.load_scenario(args)
    swarm = args.swarm or valid.swarm_id_of(scenario.name, "compose")
    if args.hosts is not None:
        return _hosts(args, scenario, swarm)
    opts = {"swarm": swarm, "clock": args.clock or "realtime", "duration_s": args.duration, "links": args.links}
    return main(scenario, args.scenario, out=args.out, **opts)


def _hosts(args: argparse.Namespace, scenario, swarm: str) -> int:
    """``--hosts``: ``host-<k>.sh`` for each host in ``--out-dir`` (corral/up/hosts.py)."""
    import shlex

    from corral.up.hosts import host_commands, host_script

    if args.clock == "realtime":
        raise valid.BadInput("--clock", "a swarm over hosts flies plant shards, which fly lockstep only")
    if args.out is not None:
        raise valid.BadInput("--out", "with --hosts the scripts go to --out-dir")
    try:
        parts = host_commands(
            scenario,
            str(args.scenario),
            args.hosts,
            swarm=swarm,
            duration_s=args.duration if args.duration is not None else scenario.duration_s,
            runs_dir=args.runs_dir,
        )
    except ValueError as exc:
        raise valid.BadInput("--hosts", str(exc)) from None
    made_by = shlex.join(["corral", "compose", str(args.scenario), "--hosts", ",".join(args.hosts)])
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for part in parts:
        path = args.out_dir / f"host-{part.index}.sh"
        path.write_text(host_script(part, len(parts), made_by=made_by))
        path.chmod(0o755)
        print(f"{path}: host {part.index} ({part.address}), UAVs {part.uav_ids[0]} to {part.uav_ids[-1]}")
    return 0

"""``corral edit --run-dir DIR ...``: send one edit request to a running swarm's supervisor.

Reads ``DIR/run.json`` for the router and the swarm id, sends the edit as JSON to the
``config/edit`` queryable and prints the reply. Exit 0 accepted, 1 refused; a directory
without a readable ``run.json``, a router that cannot be reached or a supervisor that does
not answer is a :class:`corral.flags.args.BadInput` of ``--run-dir`` (one line, exit 2).
"""

from __future__ import annotations

import argparse
from typing import Optional

import zenoh

from corral.flags import args as valid
from corral.flags import options
from corral.flags.args import BadInput
from corral.messages import AddEdge, Edit, EditReply, Pause, RemoveEdge, Reset, SetFaults, SetOffset, SetWeight
from corral.net.edits import TIMEOUT_S, request_edit
from corral.net.session import client_config
from corral.offsets import CircleOffset, ConstantOffset
from corral.up.run_dir import answer, read_run


def edit_of(args: argparse.Namespace) -> Edit:
    if args.edit == "add-edge":
        return AddEdge(args.from_id, args.to_id, args.weight, force=args.force)
    if args.edit == "remove-edge":
        return RemoveEdge(args.from_id, args.to_id, force=args.force)
    if args.edit == "set-weight":
        return SetWeight(args.from_id, args.to_id, args.weight, force=args.force)
    if args.edit in ("pause", "resume"):
        return Pause(args.edit == "pause")
    if args.edit == "reset":
        return Reset(transition_s=args.transition)
    if args.edit == "fault":
        from corral.flags.edge_faults import FLAGS, faults_of

        faults = faults_of(args, None)  # (the supervisor checks the edges against the graph in force)
        if not faults and not args.clear:
            raise BadInput("fault", f"give the faults ({', '.join(FLAGS)}) or --clear")
        if faults and args.clear:
            raise BadInput("--clear", "clears every fault: give it alone")
        return SetFaults(tuple(faults))
    if args.constant is not None:
        offset = ConstantOffset(value=tuple(args.constant))
    elif args.circle is not None:
        if args.circle[0] < 0.0:
            raise BadInput("--circle", f"RADIUS must be >= 0, got {args.circle[0]:g}")
        offset = CircleOffset(radius=args.circle[0], rate=args.circle[1], phase=args.circle[2])
    else:
        offset = None
    return SetOffset({args.uav_id: offset}, transition_s=args.transition, force=args.force)


def send(
    router: str,
    swarm: str,
    edit: Edit,
    *,
    timeout_s: float = TIMEOUT_S,
    credentials: Optional[str] = None,
    tls_ca: Optional[str] = None,
) -> EditReply | None:
    """Send ``edit`` from a session of its own and return the supervisor's reply (None if
    nobody answered); a secure swarm's ``credentials`` file and CA (docs/security.md)."""
    with zenoh.open(client_config(router, credentials=credentials, tls_ca=tls_ca)) as session:
        return request_edit(session, swarm, edit, timeout_s=timeout_s)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument("--run-dir", type=valid.existing_dir, required=True, metavar="DIR", help="the run dir of corral up")
    p.add_argument("--force", action="store_true", help="apply even if the graph loses its spanning tree")
    what = p.add_subparsers(dest="edit", required=True, metavar="EDIT")
    e = what.add_parser("add-edge", help="FROM TO [--weight W]: TO starts hearing FROM")
    _edge(e)
    e.add_argument("--weight", type=valid.positive_number, default=1.0, metavar="W", help="its weight a_ij (default 1)")
    e = what.add_parser("remove-edge", help="FROM TO: TO stops hearing FROM")
    _edge(e)
    e = what.add_parser("set-weight", help="FROM TO W: the edge's new weight")
    _edge(e)
    e.add_argument("weight", type=valid.positive_number, metavar="W", help="the weight a_ij, a finite number > 0")
    e = what.add_parser("offset", help="ID (--constant X Y Z | --circle RADIUS RATE PHASE | --none)")
    e.add_argument("uav_id", type=valid.uav_id, metavar="ID", help="the UAV whose formation offset changes")
    g = e.add_mutually_exclusive_group(required=True)
    g.add_argument("--constant", type=valid.finite_number, nargs=3, metavar=("X", "Y", "Z"), help="a fixed offset, m")
    g.add_argument(
        "--circle",
        type=valid.finite_number,
        nargs=3,
        metavar=("RADIUS", "RATE", "PHASE"),
        help="a turning circle: radius m, rate rad/s, phase rad",
    )
    g.add_argument("--none", action="store_true", help="no offset")
    e.add_argument(
        "--transition", type=valid.positive_number, default=2.0, metavar="S", help="blend time (default 2 s)"
    )
    what.add_parser("pause", help="hold the simulation clock (lockstep or realtime)")
    what.add_parser("resume", help="let the simulation clock go again")
    e = what.add_parser("reset", help="back to the scenario file's graph and offsets")
    e.add_argument(
        "--transition",
        type=valid.positive_number,
        default=2.0,
        metavar="S",
        help="blend time of the offsets (default 2 s)",
    )
    e = what.add_parser(
        "fault", help="replace the edge faults in force: --edge-delay-ms [J-I=]MS ... (as corral up), or --clear"
    )
    options.add_edge_faults(e, with_seed=False)
    e.add_argument("--clear", action="store_true", help="remove every edge fault")


def _edge(parser: argparse.ArgumentParser) -> None:
    """The edge FROM -> TO: TO hears FROM's shares."""
    parser.add_argument("from_id", type=valid.uav_id, metavar="FROM", help="the UAV whose shares are heard")
    parser.add_argument("to_id", type=valid.uav_id, metavar="TO", help="the UAV that hears them")


def check_ids(args: argparse.Namespace, scenario_path: Optional[str]) -> None:
    """The UAV ids of the edit against the run's scenario (``run.json`` names its path): an unknown
    one is bad input naming its argument. Where the scenario cannot be read, the supervisor
    refuses the edit instead."""
    named = [
        (meta, getattr(args, dest, None)) for dest, meta in (("from_id", "FROM"), ("to_id", "TO"), ("uav_id", "ID"))
    ]
    named = [(meta, uid) for meta, uid in named if uid is not None]
    if not named or scenario_path is None:
        return
    from corral.scenario import ScenarioError, load

    try:
        ids = load(scenario_path).ids
    except (OSError, ScenarioError):
        return
    for meta, uid in named:
        if uid not in ids:
            raise BadInput(meta, f"unknown UAV id {uid} (the run's UAVs: {', '.join(map(str, ids))})")


def run(args: argparse.Namespace) -> int:
    edit = edit_of(args)
    run = read_run(args.run_dir)
    check_ids(args, run.scenario)
    return answer(run, "--run-dir", lambda session: request_edit(session, run.swarm, edit))

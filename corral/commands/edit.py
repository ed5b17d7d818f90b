"""``corral edit --run-dir DIR ...``: send one edit request to a running swarm's supervisor.

Reads ``DIR/run.json`` for the router and the swarm id, sends the edit as JSON to the
``config/edit`` queryable and prints the reply. Exit 0 accepted, 1 refused; a directory
without a readable ``run.json``, a router that cannot be reached or a supervisor that does
not answer is a :class:`corral.commands.args.BadInput` of ``--run-dir`` (one line, exit 2).
"""

from __future__ import annotations

import argparse
from typing import Optional

import zenoh

from corral.commands.args import BadInput
from corral.commands.run_dir import answer, read_run
from corral.messages import AddEdge, Edit, EditReply, Pause, RemoveEdge, Reset, SetFaults, SetOffset, SetWeight
from corral.net.edits import TIMEOUT_S, request_edit
from corral.net.session import client_config
from corral.offsets import CircleOffset, ConstantOffset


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
        from corral.commands.fault_flags import FLAGS, faults_of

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


def main(args: argparse.Namespace) -> int:
    edit = edit_of(args)
    router, swarm = read_run(args.run_dir)
    return answer(args.run_dir, "--run-dir", router, swarm, lambda session: request_edit(session, swarm, edit))

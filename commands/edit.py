"""``corral edit --run-dir DIR ...``: send one edit request to a running swarm's supervisor.

Reads ``DIR/run.json`` for the router and the swarm id, sends the edit as JSON to the
``config/edit`` queryable and prints the reply. Exit 0 accepted, 1 refused, 2 no answer.
"""

from __future__ import annotations

import argparse
import json
import sys

import zenoh

from corral.messages import AddEdge, Edit, EditReply, Pause, RemoveEdge, Reset, SetOffset, SetWeight
from corral.offsets import CircleOffset, ConstantOffset
from net.edits import TIMEOUT_S, request_edit
from net.session import client_config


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
    if args.constant is not None:
        offset = ConstantOffset(value=tuple(args.constant))
    elif args.circle is not None:
        offset = CircleOffset(radius=args.circle[0], rate=args.circle[1], phase=args.circle[2])
    else:
        offset = None
    return SetOffset({args.uav_id: offset}, transition_s=args.transition, force=args.force)


def send(router: str, swarm: str, edit: Edit, *, timeout_s: float = TIMEOUT_S) -> EditReply | None:
    """Send ``edit`` from a session of its own and return the supervisor's reply (None if
    nobody answered)."""
    with zenoh.open(client_config(router)) as session:
        return request_edit(session, swarm, edit, timeout_s=timeout_s)


def main(args: argparse.Namespace) -> int:
    run = json.loads((args.run_dir / "run.json").read_text())
    reply = send(run["router"], run["swarm"], edit_of(args))
    if reply is None:
        print(f"error: no answer from the supervisor of swarm {run['swarm']} on {run['router']}", file=sys.stderr)
        return 2
    print(("accepted: " if reply.accepted else "refused: ") + reply.reason)
    return 0 if reply.accepted else 1

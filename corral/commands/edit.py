"""``corral edit --run-dir DIR ...``: send one edit request to a running swarm's supervisor.

Reads ``DIR/run.json`` for the router and the swarm id, sends the edit as JSON to the
``config/edit`` queryable and prints the reply. Exit 0 accepted, 1 refused; a directory
without a readable ``run.json``, a router that cannot be reached or a supervisor that does
not answer is a :class:`corral.commands.args.BadInput` of ``--run-dir`` (one line, exit 2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Optional

import zenoh

from corral.commands.args import BadInput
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


def read_run(run_dir: Path) -> tuple[str, str]:
    """The router and the swarm id of the run ``corral up`` wrote in ``run_dir``."""
    path = run_dir / "run.json"
    try:
        run = json.loads(path.read_text())
        router, swarm = run["router"], run["swarm"]
    except FileNotFoundError:
        raise BadInput("--run-dir", f"no run in {str(run_dir)!r}: it has no run.json (corral up writes one)") from None
    except (OSError, ValueError, TypeError, KeyError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise BadInput("--run-dir", f"{str(path)!r} is not corral up's run.json ({why})") from None
    if not (isinstance(router, str) and isinstance(swarm, str)):
        raise BadInput("--run-dir", f"{str(path)!r} is not corral up's run.json (router, swarm not strings)")
    return router, swarm


def secure_files(run_dir: Path) -> dict[str, Optional[str]]:
    """A secure run's credential file for ``corral edit`` and its CA (run.json says where;
    none for a run that is not secure)."""
    try:
        run = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return {}
    return {"credentials": run.get("edit_credentials"), "tls_ca": run.get("tls_ca")} if run.get("secure") else {}


def answer(run_dir: Path, argument: str, router: str, swarm: str, ask) -> int:
    """Open a session to the run's router (its edit credentials in a secure run), ``ask``
    it (a function of the session returning the supervisor's reply or None), print
    "accepted: ..." or "refused: ..." and return the exit code; nobody answering is a
    :class:`BadInput` of ``argument``."""
    try:
        with zenoh.open(client_config(router, **secure_files(run_dir))) as session:
            reply = ask(session)
    except zenoh.ZError as exc:
        first = str(exc).split("  at ", 1)[0].strip()
        raise BadInput(argument, f"no supervisor answered: swarm {swarm}'s router {router}: {first}") from None
    if reply is None:
        raise BadInput(argument, f"no supervisor answered: swarm {swarm} on {router} (has the run ended?)")
    print(("accepted: " if reply.accepted else "refused: ") + reply.reason)
    return 0 if reply.accepted else 1


def main(args: argparse.Namespace) -> int:
    edit = edit_of(args)
    router, swarm = read_run(args.run_dir)
    return answer(args.run_dir, "--run-dir", router, swarm, lambda session: request_edit(session, swarm, edit))

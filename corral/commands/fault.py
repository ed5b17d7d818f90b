"""``corral fault RUN-DIR kill|stop|cont|restart TARGET [--for S]``: inject a process fault.

Reads ``RUN-DIR/run.json`` for the router, the swarm id and the run's processes, sends one
:class:`corral.messages.ProcessFault` to the supervisor's ``fault/process`` queryable
(:func:`corral.net.process_faults.request_fault`; in a secure run with the run's edit
credentials, as ``corral edit``) and prints the reply: ``accepted: killed agent/3 (pid
4242); ...`` (exit 0) or ``refused: <reason>`` (exit 1). The supervisor sends the signal:
it owns the children and so knows the death was injected. A target the run does not have,
a run directory without a run, or a supervisor that does not answer is bad input (one
line naming RUN-DIR or TARGET, exit 2).
"""

from __future__ import annotations

import argparse
import json

from corral.commands import args as valid
from corral.commands.args import BadInput
from corral.commands.run_dir import answer, read_run
from corral.messages import ProcessFault
from corral.net.process_faults import request_fault
from corral.process_faults import parse_target


def _run_processes(run_dir) -> set[str]:
    try:
        processes = json.loads((run_dir / "run.json").read_text()).get("processes", [])
        return {f"{p['role']}/{p['id']}" for p in processes}
    except (OSError, ValueError, TypeError, KeyError):
        return set()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=valid.existing_dir, metavar="RUN-DIR", help="the run dir of corral up")
    parser.add_argument(
        "action", choices=("kill", "stop", "cont", "restart"), metavar="ACTION", help="kill|stop|cont|restart"
    )
    parser.add_argument(
        "target",
        type=valid.process_target,
        metavar="TARGET",
        help="agent/<i> (or agent-<i>), plant, router, recorder or dashboard",
    )
    parser.add_argument(
        "--for",
        dest="for_s",
        type=valid.positive_number,
        default=None,
        metavar="S",
        help="stop only: the supervisor continues the process after S seconds (needed to stop the router)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        router, swarm = read_run(args.run_dir)
    except BadInput as exc:
        raise BadInput("RUN-DIR", exc.message) from None
    target = str(parse_target(args.target))
    processes = _run_processes(args.run_dir)
    if processes and target not in processes:
        raise BadInput(
            "TARGET", f"no process {target} in the run in {str(args.run_dir)!r} (it has {', '.join(sorted(processes))})"
        )
    if args.for_s is not None and args.action != "stop":
        raise BadInput("--for", f"goes with stop only, not {args.action}")
    fault = ProcessFault(args.action, target, args.for_s)
    return answer(args.run_dir, "RUN-DIR", router, swarm, lambda session: request_fault(session, swarm, fault))

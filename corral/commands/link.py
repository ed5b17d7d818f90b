"""``corral link RUN-DIR TARGET [--delay-ms MS] [--jitter-ms MS] [--loss P] [--stall-s S] [--clear]``:
change a process's link faults live, or (with no option) show them and its proxy's counts.

Reads ``RUN-DIR/run.json`` for the router, the swarm id and the run's processes, sends one
:class:`corral.faults.link.LinkFault` to the supervisor's ``fault/link`` queryable
(:func:`corral.net.link_faults.request_link_fault`) and prints its reply on one line
(``--json``: the reply as JSON). The supervisor forwards it to the target's proxy; an agent
without one (no ``--link-*`` for it at the start) is given one and restarted behind it, the
first time a request changes its link (:mod:`corral.up.link_faults`). Exit 0 accepted, 1
refused (the reason printed: the plant without a proxy of the start, a secure run, values out
of range ...); a target the run does not have, or a supervisor that does not answer, is a
:class:`corral.flags.args.BadInput` (one line, exit 2).
"""

from __future__ import annotations

import argparse

import msgspec
import zenoh

from corral.faults.link import LinkFault, LinkReply, LinkRequest
from corral.flags import args as valid
from corral.flags import link_faults as flags
from corral.flags.args import BadInput
from corral.net.connect import zenoh_message
from corral.net.link_faults import request_link_fault
from corral.net.session import client_config
from corral.up.run_dir import read_run, secure_files


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument("run_dir", type=valid.existing_dir, metavar="RUN-DIR", help="the run dir of corral up")
    p.add_argument("target", type=flags.target, metavar="TARGET", help="agent/<id>, plant, recorder, dashboard")
    p.add_argument("--delay-ms", type=flags.delay_ms, default=None, metavar="MS", help="latency each way")
    p.add_argument("--jitter-ms", type=flags.delay_ms, default=None, metavar="MS", help="uniform +-MS")
    p.add_argument("--loss", type=flags.loss, default=None, metavar="P", help="per chunk (<= 0.5)")
    p.add_argument("--stall-s", type=flags.stall_s, default=None, metavar="S", help="stall for S s from now")
    p.add_argument("--clear", action="store_true", help="first back to a clean link (scheduled stalls too)")
    p.add_argument("--json", action="store_true", help="print the proxy's reply as JSON")


def run(args: argparse.Namespace) -> int:
    try:
        run = read_run(args.run_dir)
    except BadInput as exc:  # (corral edit's --run-dir is this command's RUN-DIR)
        raise BadInput("RUN-DIR", exc.message) from None
    processes = {f"{p.role}/{p.id}" for p in run.processes}
    if processes and process_of(args.target) not in processes:
        raise BadInput(
            "TARGET",
            f"no process {args.target} in the run in {str(args.run_dir)!r} (it has {', '.join(sorted(processes))})",
        )
    request = LinkRequest(
        delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss, stall_s=args.stall_s, clear=args.clear
    )
    reply = ask(run, LinkFault(args.target, request))
    if args.json:
        print(msgspec.json.encode(reply).decode())
    else:
        print(reply.reason if reply.accepted else f"refused: {reply.reason}")
    return 0 if reply.accepted else 1


def process_of(target: str) -> str:
    """The run.json name of a link-fault target: ``agent/3`` as it is, ``plant`` -> ``plant/0``."""
    return target if "/" in target else f"{target}/0"


def ask(run, fault: LinkFault) -> LinkReply:
    """The supervisor's reply to ``fault``; nobody answering is bad input of RUN-DIR."""
    try:
        with zenoh.open(client_config(run.router, **secure_files(run))) as session:
            reply = request_link_fault(session, run.swarm, fault)
    except zenoh.ZError as exc:
        raise BadInput(
            "RUN-DIR", f"no supervisor answered: swarm {run.swarm}'s router {run.router}: {zenoh_message(exc)}"
        ) from None
    if reply is None:
        raise BadInput("RUN-DIR", f"no supervisor answered for {fault.target} on {run.router} (has the run ended?)")
    return reply

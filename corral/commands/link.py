"""``corral link RUN-DIR TARGET [--delay-ms MS] [--jitter-ms MS] [--loss P] [--stall-s S] [--clear]``:
change a running link-fault proxy's settings, or (with no option) show them and its counts.

Reads ``RUN-DIR/run.json`` for the router, the swarm id and the faulted targets, asks the
target's proxy on ``link/<target>`` (JSON :class:`corral.faults.link.LinkRequest`) and prints
its reply on one line (``--json``: the reply as JSON). Exit 0 accepted, 1 refused; a run
without a proxy for TARGET (it was not started with ``--link-*`` for it), or whose proxy
does not answer, is a :class:`corral.flags.args.BadInput` (one line, exit 2).
"""

from __future__ import annotations

import argparse

import msgspec
import zenoh

from corral import keys
from corral.codec import encode_json, json_decoder
from corral.faults.link import LinkReply, LinkRequest
from corral.flags import args as valid
from corral.flags import link_faults as flags
from corral.flags.args import BadInput
from corral.net.receive import get
from corral.net.session import client_config
from corral.up.run_dir import read_run

TIMEOUT_S = 5.0
_DECODE = json_decoder(LinkReply)


def request_link(router: str, swarm: str, target: str, request: LinkRequest, *, timeout_s: float = TIMEOUT_S):
    """Send ``request`` to ``target``'s proxy from a session of its own; its reply, or None."""
    with zenoh.open(client_config(router)) as session:
        for reply in get(session, keys.link(swarm, target), _DECODE, timeout_s=timeout_s, payload=encode_json(request)):
            return reply
    return None


def describe(reply: LinkReply) -> str:
    """One line: the settings in force and the counts."""
    s, c = reply.settings, reply.counts
    stalls = ", ".join(f"{x.at_s:.1f} s for {x.for_s:g} s" for x in s.stalls) or "none"
    clock = "not known yet" if reply.run_clock_s is None else f"{reply.run_clock_s:.1f} s"
    return (
        f"{reply.target}: delay {s.delay_ms:g} ms, jitter {s.jitter_ms:g} ms, loss {s.loss:g}, stalls {stalls}; "
        f"run clock {clock}; up {c.get('up_chunks', 0)} chunks ({c.get('up_stalled_chunks', 0)} stalled, "
        f"{c.get('up_lost', 0)} lost), down {c.get('down_chunks', 0)} ({c.get('down_stalled_chunks', 0)} stalled, "
        f"{c.get('down_lost', 0)} lost), {c.get('connections', 0)} connections"
    )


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
    faulted = run.link_faults
    if args.target not in faulted:
        known = ", ".join(sorted(faulted)) or "none (start corral up with --link-* flags)"
        raise BadInput("TARGET", f"the run has no link proxy for {args.target} (its faulted links: {known})")
    request = LinkRequest(
        delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss, stall_s=args.stall_s, clear=args.clear
    )
    try:
        reply = request_link(run.router, run.swarm, args.target, request)
    except zenoh.ZError as exc:
        first = str(exc).split("  at ", 1)[0].strip()
        raise BadInput("RUN-DIR", f"no link proxy answered: swarm {run.swarm}'s router {run.router}: {first}") from None
    if reply is None:
        raise BadInput("RUN-DIR", f"no link proxy answered for {args.target} on {run.router} (has the run ended?)")
    if args.json:
        print(msgspec.json.encode(reply).decode())
    else:
        print(describe(reply) if reply.accepted else f"refused: {reply.reason}")
    return 0 if reply.accepted else 1

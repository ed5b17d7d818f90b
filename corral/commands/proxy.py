"""``corral proxy``: one link-fault proxy as a process (``corral up --link-*`` starts one per
faulted target; docs/design.md#link-faults).

Listens on ``--listen`` (default an ephemeral port of 127.0.0.1), forwards every
connection to ``--upstream`` (the router) through :class:`corral.net.link_proxy.LinkProxy`, and
prints ``corral proxy listening on tcp/HOST:PORT`` as its first line once it accepts.

With ``--swarm`` and ``--target`` it also opens a Zenoh client session of its own,
directly to the upstream router (its own traffic is not faulted), that

- answers ``link/<target>`` (a queryable; JSON :class:`corral.faults.link.LinkRequest` in,
  :class:`corral.faults.link.LinkReply` out): ``corral link`` changes the settings live;
- listens to the plant's ``status/plant/0`` (about 1 Hz) for the run's clock: the plant's
  first status goes out with tick 0, so its arrival time minus its ``t_s`` is when the run's
  clock read 0 (late by the plant's own link delay, if the plant is the target). A scheduled
  stall (``--stall AT:FOR``) starts at AT on that clock; without ``--swarm`` at AT seconds
  after the proxy started.

Runs until SIGINT or SIGTERM; then writes its counts (``--counts-out``, JSON) and exits 0.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Optional

from corral import keys
from corral.codec import decoder, encode_json, json_decoder
from corral.faults.link import LinkReply, LinkRequest, LinkSettings
from corral.flags import args as valid
from corral.flags import link_faults as flags
from corral.flags.args import BadInput
from corral.messages import Status
from corral.net.link_proxy import LinkProxy


def host_port(endpoint: str) -> tuple[str, int]:
    """(host, port) of ``tcp/HOST:PORT`` (an IPv6 host in brackets)."""
    host, _, port = endpoint.partition("/")[2].rpartition(":")
    return host.strip("[]"), int(port)


def main(
    *,
    listen: str,
    upstream: str,
    settings: LinkSettings,
    swarm: Optional[str] = None,
    target: str = "",
    seed: Optional[int] = None,
    counts_out: Optional[Path] = None,
    ready_stream=sys.stdout,
) -> int:
    proxy = LinkProxy(host_port(listen), host_port(upstream), settings, target=target, seed=seed)

    async def run() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        await proxy.start()
        session = None
        if swarm is not None:
            session = await loop.run_in_executor(None, _control_session, proxy, upstream, swarm, target)
        else:
            proxy.anchor(time.monotonic())  # no plant to tell the run's clock: the proxy's start
        host = listen.partition("/")[2].rpartition(":")[0]
        print(f"corral proxy listening on tcp/{host}:{proxy.port}", file=ready_stream, flush=True)
        await stop.wait()
        await proxy.close()
        if session is not None:
            await loop.run_in_executor(None, session.close)

    asyncio.run(run())
    if counts_out is not None:
        Path(counts_out).write_text(json.dumps(proxy.snapshot_counts()))
    return 0


def _control_session(proxy: LinkProxy, router: str, swarm: str, target: str):
    """The proxy's own client session: the live-control queryable and the run's clock."""
    import zenoh

    from corral.net.session import client_config

    session = zenoh.open(client_config(router))
    decode_request, decode_status = json_decoder(LinkRequest), decoder(Status)

    def on_request(query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b"{}"
        request = decode_request(payload or b"{}")
        if isinstance(request, LinkRequest):
            reply = proxy.request(request)
        else:
            reply = proxy.request(LinkRequest())
            reply = LinkReply(False, f"malformed request: {request.reason}", *_rest(reply))
        query.reply(keys.link(swarm, target), encode_json(reply))

    def on_status(sample: zenoh.Sample) -> None:
        arrived = time.monotonic()
        status = decode_status(sample.payload.to_bytes())
        if isinstance(status, Status) and status.role == "plant" and math.isfinite(status.t_s) and status.t_s >= 0.0:
            proxy.anchor(arrived - status.t_s)

    session.declare_queryable(keys.link(swarm, target), on_request)
    session.declare_subscriber(keys.status(swarm, "plant", 0), on_status)
    return session


def _rest(reply: LinkReply) -> tuple:
    return reply.target, reply.settings, reply.run_clock_s, reply.counts


def add_arguments(parser: argparse.ArgumentParser) -> None:
    p = parser
    p.add_argument(
        "--listen", default="tcp/127.0.0.1:0", type=flags.tcp_listen_endpoint, metavar="ENDPOINT", help="tcp/H:P"
    )
    p.add_argument("--upstream", required=True, type=flags.tcp_endpoint, metavar="ENDPOINT", help="the router")
    p.add_argument("--swarm", default=None, type=valid.swarm_id, help="with --target: live control and the run's clock")
    p.add_argument("--target", default=None, type=flags.target, metavar="TARGET", help="agent/<id>, plant, ...")
    p.add_argument("--delay-ms", type=flags.delay_ms, default=0.0, metavar="MS", help="each way (default 0)")
    p.add_argument("--jitter-ms", type=flags.delay_ms, default=0.0, metavar="MS", help="uniform +-MS (default 0)")
    p.add_argument("--loss", type=flags.loss, default=0.0, metavar="P", help="per chunk, as TCP retransmissions")
    p.add_argument(
        "--stall", action="append", type=flags.stall, metavar="AT:FOR", help="nothing passes for FOR s from AT s"
    )
    p.add_argument("--seed", type=flags.seed, default=None, metavar="N", help="the jitter's and losses' draws")
    p.add_argument("--counts-out", default=None, type=valid.output_file, metavar="PATH", help="counts at exit, JSON")


def run(args: argparse.Namespace) -> int:
    if (args.swarm is None) != (args.target is None):
        raise BadInput("--target" if args.swarm is not None else "--swarm", "--swarm and --target go together")
    settings = LinkSettings(args.delay_ms, args.jitter_ms, args.loss, tuple(args.stall or ()))
    return main(
        listen=args.listen,
        upstream=args.upstream,
        settings=settings,
        swarm=args.swarm,
        target=args.target or "",
        seed=args.seed,
        counts_out=args.counts_out,
    )

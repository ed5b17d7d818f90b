"""One place that turns corral's command-line flags into a ``zenoh.Config``.

Every corral process takes the same Zenoh flags (:class:`ZenohOptions`, declared by
:mod:`corral.flags.options`): ``--zenoh-config FILE`` (a Zenoh JSON5 config file, taken as the
base), ``--connect EP`` (repeatable; the router, or any peer), ``--listen EP``
(repeatable; where a peer or router accepts links: give ``tcp/<this host's address>:0``
or a fixed port to be reachable from other machines) and ``--mode peer|client``. Flags
given override the file's fields; without a file, corral's defaults below apply.
:func:`zenoh_config` turns them into the ``zenoh.Config`` that each process's ``main``
receives and opens with ``with zenoh.open(conf) as session``.

Without a file, every corral session has multicast scouting off (unreliable in
containers and CI; peers are found through the router): a router listens on its
endpoint, everything else connects to it. The link lease is short
(1 s) so a frozen process's liveliness tokens vanish within about a second. A session whose
router went away tries to connect again every 100 ms, up to every 500 ms (:data:`RETRY`),
and its declarations (subscribers, queryables, tokens) come back with the link. Zenoh's
shared-memory transport is off (it put a 16 MB pool into every agent of 32 and more UAVs).

The processes in the control loop (plant, agents) of a small swarm are *peers*: they connect
to the router, learn about each other through its gossip, and then talk over direct
links, which saves the router's hop (ping-pong of a share on loopback, bench/transport.py on
an idle machine: 159 us p50 peer-to-peer against 327 us through corral's router). Peers link all to all, N^2
links, each with its keep-alives (four a second each way): a paused agent of 16 peers
burns 12.8 ms of CPU a second, a client of the router 1.1 ms; in lockstep peers win only
at 4 UAVs (6.7x against 6.4x real time; at 16 1.28x against 1.31x, 2026-12-24). So
``corral up`` makes them clients of the router (``--mode client``) above 4 UAVs. Tools off
the loop (supervisor, recorder, dashboard, ``corral edit``) are clients.

The router, the plant and the agents run Zenoh's Rust runtime on two threads
(:data:`LOOP_RUNTIME`, set by :func:`use_loop_runtime` unless ``ZENOH_RUNTIME`` is set):
reception and callbacks on one, transmission on the other. On two cores with a process
per UAV, Zenoh's default pools cost thread hand-offs on every message; this runtime made
lockstep ``corral up`` 1.14x faster at 4 UAVs and 1.12x at 16 (median of 4 interleaved
runs each against ``ZENOH_RUNTIME=()``, the defaults).
Everything on a single thread was faster still at 4 UAVs but deadlocked a routed swarm of
16 (a blocking put waits for the thread that would drain it), so transmission keeps its own.
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import zenoh

from corral.net.secure import with_credentials, with_tls_ca

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 1000
# How often a session tries its connect endpoints again once a link is gone (a router
# killed and restarted): 100 ms, doubling, at most every 500 ms (Zenoh's default, 1 s
# doubling to 4 s, left a client 1.4 s behind a router that was back; measured 8 ms with these)
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}
LOOP_RUNTIME = (
    "(rx: (handover: app), acc: (handover: app), net: (handover: app), "
    "app: (worker_threads: 1), tx: (worker_threads: 1))"
)


# --links auto: peers up to this many UAVs, routed above (see the module docstring: peer
# links cost each agent keep-alives in proportion to the swarm, even while it waits)
PEER_MAX_UAVS = 4


def routed(links: str, n_uav: int) -> bool:
    """Whether the plant and the agents are clients of the router (``--links`` of corral up
    and corral compose): ``routed``, or ``auto`` with more than :data:`PEER_MAX_UAVS` UAVs."""
    return links == "routed" or (links == "auto" and n_uav > PEER_MAX_UAVS)


def session_config(
    *,
    mode: Literal["router", "client", "peer"] = "client",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    lease_ms: Optional[int] = LEASE_MS,
) -> zenoh.Config:
    """A zenoh.Config for a corral process (see the module docstring)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        conf.insert_json5("connect/retry", json.dumps(RETRY))
    if lease_ms is not None:
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    # No shared-memory transport: corral's messages are a few hundred bytes; Zenoh would copy
    # any above 3 KB (a 32-UAV config) into a 16 MB pool that every receiver then maps.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    return conf


def client_config(
    router: str, *, credentials: Optional[str | Path] = None, tls_ca: Optional[str | Path] = None
) -> zenoh.Config:
    """A client session that reaches everything through ``router`` (an endpoint string);
    in secure mode with the user of credential file ``credentials`` and, on a ``tls/``
    endpoint, trusting the CA certificate ``tls_ca`` (:mod:`corral.net.secure`)."""
    conf = session_config(mode="client", connect=[router])
    return with_tls_ca(with_credentials(conf, credentials), tls_ca)


Mode = Literal["peer", "client"]


@dataclass(frozen=True)
class ZenohOptions:
    """The Zenoh flags every corral process takes (see the module docstring)."""

    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)  # endpoints to connect to (the router first)
    listen: tuple[str, ...] = ()  # endpoints to listen on (a peer: default, an ephemeral port)
    mode: Optional[Mode] = None  # None: the process's own default (loop: peer, tools: client)
    config_file: Optional[str] = None  # a Zenoh JSON5 config file to start from
    credentials: Optional[str] = None  # secure mode: a credential file {"user", "password"}
    tls_ca: Optional[str] = None  # the CA certificate (PEM) that signed the router's, for tls/ links
    lease_ms: Optional[int] = None  # the link lease (None: LEASE_MS, or the config file's)


def zenoh_config(options: ZenohOptions, *, default_mode: Mode = "client") -> zenoh.Config:
    """The ``zenoh.Config`` of ``options``; ``default_mode`` where ``--mode`` was not given.

    A peer without ``--listen`` listens on an ephemeral port of its first connect
    endpoint's host, so peers on one machine link over loopback. With ``credentials``
    (secure mode) the default is a client: a listening peer would take links that the
    router's access control never sees (docs/security.md)."""
    conf = _zenoh_config(options, default_mode="client" if options.credentials else default_mode)
    return with_tls_ca(with_credentials(conf, options.credentials), options.tls_ca)


def _zenoh_config(options: ZenohOptions, *, default_mode: Mode) -> zenoh.Config:
    mode = options.mode or default_mode
    if options.config_file is None:
        if mode == "peer":
            return _peer_config(options.connect, options.listen, options.lease_ms or LEASE_MS)
        return session_config(
            mode=mode, connect=options.connect, listen=options.listen, lease_ms=options.lease_ms or LEASE_MS
        )
    conf = zenoh.Config.from_file(options.config_file)
    if options.lease_ms is not None:
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(options.lease_ms)))
    if options.mode is not None:
        conf.insert_json5("mode", json.dumps(options.mode))
    if options.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
    if options.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
    return conf


def _peer_config(connect: Sequence[str], listen: Sequence[str], lease_ms: int) -> zenoh.Config:
    if not listen:
        host = (connect[0] if connect else DEFAULT_ENDPOINT).split("/", 1)[-1].rsplit(":", 1)[0]
        listen = (f"tcp/{host}:0",)
    return session_config(mode="peer", connect=connect, listen=listen, lease_ms=lease_ms)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that was free a moment ago (the OS picks it)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def hot_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher of the per-tick path (states, shares, commands, a shard's ticks and states):
    congestion control BLOCK (nothing of a tick may be dropped) and *not* express, so that
    Zenoh puts the messages a link has queued in one batch (one write, one wake-up at the
    other end: the plant's N states to the router go in a few). Measured side by side in
    ``bench/floor.py`` (lockstep, 2 cores): at 64 UAVs the CPU per UAV-tick fell from 499 to
    380 us and the real-time factor rose from 0.60 to 0.79; at 4 it was unchanged (311 and
    325 us): a lone message is not held back for company."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=False)


def use_loop_runtime() -> None:
    """Give this process's Zenoh runtime :data:`LOOP_RUNTIME` (a ``ZENOH_RUNTIME`` already in
    the environment wins). Call it before the process opens its first session."""
    os.environ.setdefault("ZENOH_RUNTIME", LOOP_RUNTIME)

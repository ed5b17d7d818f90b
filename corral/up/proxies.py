"""The link-fault proxies of one ``corral up`` run (``--link-*``; docs/design.md#link-faults).

For every faulted target the supervisor starts a ``corral proxy`` child (role ``proxy``,
id ``agent-3``) in front of its router, waits for its ready line, and starts the target
with ``--connect`` the proxy and ``--mode client``: a client links only to the endpoint it
connects to and listens on none, so every byte the target sends or receives, whoever the
other end is, goes through the proxy, and no peer can open a direct link to it. The other
processes keep their mode and links.

A target can also be given a proxy during the run (:meth:`Proxies.start_live`, on a
``fault/link`` request: :mod:`corral.up.link_faults`): nothing runs for a link nobody
faulted, and the target is restarted behind its new proxy with the same rule.

A target whose link is slow or lossy gets a longer link lease (``--lease-ms``, :func:`lease_ms_of`):
Zenoh drops a link that it hears nothing from within the lease, and the first keep-alive
of a newly opened link arrives a round trip and a quarter lease after the link opened.
With the 1 s lease, every link through a 500 ms proxy was dropped within its first
second, again and again: two agents of four never received a state.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Optional

from corral.faults.link import LinkSettings, file_name
from corral.up.child_output import first_line
from corral.up.run_dir import RunLink

START_TIMEOUT_S = 30.0
LEASE_PER_DELAY = 4  # a slow link's lease: this many one-way delays (with the jitter), at least LEASE_MS
LOSSY_LEASE_FACTOR = 3  # a lossy link's: three times that
READY = b"corral proxy listening on "


class Proxies:
    """The proxies of ``settings`` (target -> what its link does) of swarm ``swarm``."""

    def __init__(self, settings: dict[str, LinkSettings], *, swarm: str, run_dir: Path) -> None:
        self.settings = dict(settings)
        self.swarm, self.run_dir = swarm, Path(run_dir)
        self.router = ""
        self.endpoints: dict[str, str] = {}  # target -> the proxy's listening endpoint
        self.live: set[str] = set()  # targets whose proxy was started during the run (fault/link)

    def start(self, start: Callable[..., Any], router: str) -> None:
        """Start every proxy in front of ``router`` with ``start(role, ident, *corral_args)``
        (the supervisor's ``_start``, which returns a child with ``proc``) and wait until
        each listens."""
        self.router = router
        started = [(target, self._launch(start, target, s)) for target, s in self.settings.items()]
        for target, child in started:
            self._ready(target, child)

    def start_live(self, start: Callable[..., Any], target: str, settings: LinkSettings) -> None:
        """Start a proxy for ``target`` during the run (``fault/link``, :mod:`corral.up.link_faults`)
        and wait until it listens; the caller restarts the target behind it (:meth:`net_args`)."""
        child = self._launch(start, target, settings)
        self._ready(target, child)
        self.settings[target] = settings
        self.live.add(target)

    def _launch(self, start: Callable[..., Any], target: str, s: LinkSettings):
        args = ["--listen", "tcp/127.0.0.1:0", "--upstream", self.router, "--swarm", self.swarm]
        args += ["--target", target, "--delay-ms", repr(s.delay_ms), "--jitter-ms", repr(s.jitter_ms)]
        args += ["--loss", repr(s.loss), "--counts-out", str(self.counts_path(target))]
        for stall in s.stalls:
            args += ["--stall", f"{stall.at_s!r}:{stall.for_s!r}"]
        return start("proxy", file_name(target), "proxy", *args)

    def _ready(self, target: str, child) -> None:
        line = _first_line(child.proc.stdout, START_TIMEOUT_S)
        if not line.startswith(READY):
            raise RuntimeError(f"the link proxy of {target} did not start: {line!r} (see its log)")
        self.endpoints[target] = line[len(READY) :].decode().strip()

    def counts_path(self, target: str) -> Path:
        return self.run_dir / f"proxy-{file_name(target)}.json"

    def net_args(self, target: str, args: list[str]) -> list[str]:
        """A child's Zenoh flags ``args`` (``--connect ROUTER`` among them), for ``target``:
        unchanged if its link is not faulted, else connecting to its proxy as a client."""
        proxy = self.endpoints.get(target)
        if proxy is None:
            return list(args)
        out = [proxy if a == self.router and i > 0 and args[i - 1] == "--connect" else a for i, a in enumerate(args)]
        if "--mode" in out:
            out[out.index("--mode") + 1] = "client"
        else:
            out += ["--mode", "client"]
        lease = lease_ms_of(self.settings[target])
        if lease is not None and "--lease-ms" not in out:
            out += ["--lease-ms", str(lease)]
        return out

    def run_links(self) -> dict[str, RunLink]:
        """What ``run.json`` says of them: target -> proxy endpoint, settings at the start, counts file."""
        return {t: RunLink(self.endpoints.get(t), s, str(self.counts_path(t))) for t, s in self.settings.items()}

    def counts(self) -> dict[str, Optional[dict[str, int]]]:
        """Each proxy's counts at its end (None where it wrote none), for the summary."""
        out: dict[str, Optional[dict[str, int]]] = {}
        for target in self.settings:
            path = self.counts_path(target)
            out[f"proxy-{file_name(target)}"] = json.loads(path.read_text()) if path.exists() else None
        return out


def lease_ms_of(settings: LinkSettings) -> Optional[int]:
    """The link lease of a target behind a link with ``settings``: ``LEASE_PER_DELAY`` times
    its one-way delay with the jitter, at least corral's ``LEASE_MS``; with loss,
    ``LOSSY_LEASE_FACTOR`` times that (None: the default lease holds). A loss holds the line
    (it keeps order) a round trip or more, a lost retransmission as long again, each at
    least Linux's 200 ms floors: at 100 +- 30 ms with 2 % loss two in a row came in a 30 s
    run and the 1 s lease dropped the link twice, 3 s without the plant's states."""
    from corral.net.session import LEASE_MS

    lease = max(LEASE_MS, math.ceil(LEASE_PER_DELAY * (settings.delay_ms + settings.jitter_ms)))
    if settings.loss > 0.0:
        lease *= LOSSY_LEASE_FACTOR
    return lease if lease > LEASE_MS else None


def _first_line(stream, timeout_s: float) -> bytes:
    line = first_line(stream, timeout_s)
    if line is None:
        print(f"corral up: a link proxy said nothing within {timeout_s:g} s", file=sys.stderr, flush=True)
        return b""
    return line

"""Link faults in wall time: what the link-fault proxy (:mod:`corral.net.link_proxy`) does to the
bytes of one process's TCP links, as pure functions of the settings, a clock and a random
stream. No I/O; the proxy calls these with its event loop's monotonic time in seconds.

A **target** is the process whose every link goes through a proxy: ``agent/<id>``,
``plant``, ``recorder`` or ``dashboard`` (:func:`parse_target`).

The proxy forwards each direction as a FIFO delay line (:class:`DelayLine`): a chunk of
bytes read at time t leaves at

    max(the previous chunk's departure, t + d),   d = max(0, delay + U(-jitter, +jitter))

so order within a direction is kept (TCP's), and jitter is uniform on
[delay - jitter, delay + jitter] ms, floored at 0; behind a late chunk the next ones wait,
which skews the realised delays late when chunks come faster than the jitter's width.

**Loss** is modelled as TCP turns it into latency, never as missing bytes: with
probability ``loss`` a chunk is "lost", its retransmission leaves when the loss is found
plus one way, and everything behind it in that direction waits (head-of-line blocking).
As Linux finds a loss (RACK, tail loss probes; ``bench/tcp_loss.py`` measures the kernel
against this model):

* the next chunk that gets through finds it: its acknowledgement is back one way after it
  arrives; then RACK waits a quarter of a round trip (:data:`RACK_WINDOW`), or less: the
  acknowledgement of the :data:`DUPTHRESH`-th chunk after the loss ends the wait, and the
  model takes the next ones to follow at the same pace. On a busy line (a control stream at
  100 Hz) a loss costs a round trip and a little more;
* else the tail loss probe, two round trips (+ 200 ms for the peer's delayed ACK when the
  chunk was alone in flight), or the retransmission timeout, RTO = :data:`RTO_MIN_S` + the
  round trip, whichever comes first;
* a retransmission lost too is found the same way a round trip later on a busy line (in
  recovery RACK does not wait its window), or by the doubled timeout on an idle one.

The proxy learns that a later chunk found a loss from :attr:`DelayLine.revised_s` and moves
the lost chunks' departures earlier. Dropping whole Zenoh batches instead keeps a session
alive but loses declarations for good (measured, docs/design.md#link-faults).

A **stall** stops both directions: nothing leaves between its start and its end; what
arrived meanwhile leaves after it, in order (:class:`Stalls`). A stall is set either on
the run's clock (``at_s`` seconds after the plant's tick 0, which the proxy learns from
the plant's first status) or from now (live control).
"""

from __future__ import annotations

import math
import random
from typing import Optional

import msgspec

RTO_MIN_S = 0.2  # Linux's TCP_RTO_MIN (and TCP_DELACK_MAX, the same 200 ms)
TIMEOUT_MIN_S = 0.002  # Linux's TCP_TIMEOUT_MIN, 2 jiffies at HZ=1000
RACK_WINDOW = 0.25  # RACK's reordering window, in round trips (Linux: min_rtt / 4)
DUPTHRESH = 3  # chunks acknowledged after a lost one that find it at once (Linux: tcp_reordering)
AGENT = "agent"
ROLES = ("plant", "recorder", "dashboard")  # the targets without an id (agents have one)
LOSS_MAX = 0.5  # above, exponential backoff makes delays of many seconds: no longer a link that works


class Stall(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Nothing passes either way for ``for_s`` seconds from ``at_s`` on the run's clock."""

    at_s: float
    for_s: float


class LinkSettings(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What a proxy does to every chunk it forwards (module docstring)."""

    delay_ms: float = 0.0  # each way
    jitter_ms: float = 0.0  # uniform +- around delay_ms, each way
    loss: float = 0.0  # probability per chunk of one TCP retransmission timeout
    stalls: tuple[Stall, ...] = ()  # scheduled on the run's clock


class LinkRequest(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A live change of one proxy's settings (``corral link``), JSON; every field left out
    stays as it is, and an empty request only asks for the settings and counts."""

    delay_ms: Optional[float] = None
    jitter_ms: Optional[float] = None
    loss: Optional[float] = None
    stall_s: Optional[float] = None  # stall from now for this long
    clear: bool = False  # first back to a clean link: no delay, jitter, loss or stall (scheduled ones too)


class LinkReply(msgspec.Struct, frozen=True):
    """A proxy's answer: whether the request was taken (else why not), the settings in force
    (stalls on the run's clock, null where it is not known yet), and its counts."""

    accepted: bool
    reason: str
    target: str
    settings: LinkSettings
    run_clock_s: Optional[float]  # the run's clock now (null before the plant's tick 0 was seen)
    counts: dict[str, int]


class LinkFault(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A live link fault on ``target``'s link, to the supervisor (``fault/link``: ``corral
    link`` and the dashboard's Faults tab): ``request`` as the target's proxy takes it. A
    target without a proxy gets one (an agent only: it is restarted behind it)."""

    target: str
    request: LinkRequest = LinkRequest()


def is_change(request: LinkRequest) -> bool:
    """Whether ``request`` changes anything (else it only asks for the settings and counts)."""
    return request.clear or any(getattr(request, k) is not None for k in ("delay_ms", "jitter_ms", "loss", "stall_s"))


def why_no_live_proxy(target: str, *, secure: bool, running: set[str]) -> Optional[str]:
    """Why ``target``, which has no proxy, cannot be given one now (None: it can). A proxy
    started during a run carries the target's new links only: the target is restarted behind
    it, which an agent survives (it rejoins) and the plant never is (its death ends the run)."""
    if secure:
        return "link faults are not built for --secure (the proxies have no user in its ACL)"
    if target_uav(target) is None:
        return (
            f"{target} has no link proxy, and only an agent's can be started during a run (it is restarted "
            f"behind it); give {target} one at the start: corral up --link-delay-ms {target}=MS"
        )
    if target not in running:
        return f"no process {target} in this run (it has {', '.join(sorted(running)) or 'none'})"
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


def parse_target(text: str) -> str:
    """``agent/<id>`` (id an integer >= 0), ``plant``, ``recorder`` or ``dashboard``, as
    written; ValueError saying what a target may be."""
    role, slash, ident = text.partition("/")
    if role == AGENT and slash and ident.isdigit() and ident.isascii():
        return f"{AGENT}/{int(ident)}"
    if role in ROLES and not slash:
        return text
    raise ValueError(f"a target is agent/<id>, {', '.join(ROLES[:-1])} or {ROLES[-1]}, got {text!r}")


def target_uav(target: str) -> Optional[int]:
    """The UAV id of an ``agent/<id>`` target, else None."""
    role, _, ident = target.partition("/")
    return int(ident) if role == AGENT else None


def file_name(target: str) -> str:
    """The target as one path component: ``agent/3`` -> ``agent-3``."""
    return target.replace("/", "-")


def _finite_at_least_0(value: Optional[float]) -> bool:
    return value is None or (math.isfinite(value) and value >= 0.0)


def check_settings(settings: LinkSettings) -> Optional[str]:
    """None if ``settings`` can be flown, else why not."""
    if not (_finite_at_least_0(settings.delay_ms) and _finite_at_least_0(settings.jitter_ms)):
        return "delay_ms and jitter_ms must be finite numbers >= 0"
    if not (math.isfinite(settings.loss) and 0.0 <= settings.loss <= LOSS_MAX):
        return f"loss must be a probability 0..{LOSS_MAX}"
    for stall in settings.stalls:
        if not (_finite_at_least_0(stall.at_s) and math.isfinite(stall.for_s) and stall.for_s > 0.0):
            return "a stall's at_s must be a finite number >= 0 and its for_s > 0"
    return None


def apply_request(settings: LinkSettings, request: LinkRequest) -> LinkSettings:
    """The settings after ``request`` (its ``stall_s`` is the caller's: it needs the clock);
    raises ValueError with the reason if the result cannot be flown."""
    out = LinkSettings() if request.clear else settings
    changes = {k: getattr(request, k) for k in ("delay_ms", "jitter_ms", "loss") if getattr(request, k) is not None}
    out = msgspec.structs.replace(out, **changes)
    if request.stall_s is not None and not (math.isfinite(request.stall_s) and request.stall_s > 0.0):
        raise ValueError("stall_s must be a finite number > 0")
    reason = check_settings(out)
    if reason is not None:
        raise ValueError(reason)
    return out


def retransmission_timeout_s(settings: LinkSettings) -> float:
    """The first retransmission timeout of a lost chunk: 200 ms + the round trip."""
    return RTO_MIN_S + 2.0 * settings.delay_ms / 1e3


def probe_timeout_s(settings: LinkSettings, alone: bool) -> float:
    """Linux's tail loss probe timeout: two round trips, + 200 ms (the peer's delayed ACK)
    when the lost chunk is ``alone`` in flight (no chunk before it within a round trip)."""
    return 2.0 * 2.0 * settings.delay_ms / 1e3 + (RTO_MIN_S if alone else TIMEOUT_MIN_S)


class _Lost(msgspec.Struct):
    """A lost chunk not yet found lost: when its timers find it if no later chunk does
    sooner, and what its retransmission takes after it is found."""

    found_s: float
    after_found_s: float  # the retransmission's one way, and the recoveries of its own losses


class DelayLine:
    """One direction's departure times (module docstring); ``rng`` draws the jitter and
    losses. After each :meth:`due`, :attr:`revised_s` holds the new departures of the
    chunks just before it, oldest first, when this one found their loss sooner than their
    timers would (empty otherwise): the caller moves those chunks' departures earlier."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.last_due_s = -math.inf
        self.last_read_s = -math.inf
        self.lost = 0  # chunks that waited for at least one retransmission
        self.before_pending_s = -math.inf  # the line's last departure before the pending losses
        self.pending: list[_Lost] = []  # the newest chunks, lost and not yet found
        self.revised_s: list[float] = []

    def _one_way_s(self, settings: LinkSettings) -> float:
        wait_s = settings.delay_ms / 1e3
        if settings.jitter_ms > 0.0:
            wait_s = max(0.0, wait_s + self.rng.uniform(-settings.jitter_ms, settings.jitter_ms) / 1e3)
        return wait_s

    def _recovery_s(self, settings: LinkSettings, gap_s: float) -> float:
        """A lost chunk's retransmission's way, and the recoveries of its own losses."""
        after_s = self._one_way_s(settings)
        rto_s = retransmission_timeout_s(settings)
        while self.rng.random() < settings.loss:  # the retransmission lost too
            if gap_s < RTO_MIN_S:  # a busy line: the next chunk's acknowledgement finds it
                after_s += gap_s + 2.0 * settings.delay_ms / 1e3
            else:  # found by the timeout, which backs off
                rto_s *= 2.0
                after_s += rto_s
        return after_s

    def _find(self, found_s: float) -> None:
        """A chunk acknowledged at ``found_s`` shows the pending ones lost: each leaves after
        its retransmission, or sooner if its timers found it first."""
        due = self.before_pending_s
        for lost in self.pending:
            due = max(due, min(found_s, lost.found_s) + lost.after_found_s)
            self.revised_s.append(due)
        self.last_due_s = due
        self.pending = []

    def due(self, arrival_s: float, settings: LinkSettings) -> float:
        """When the chunk read at ``arrival_s`` leaves (before any stall)."""
        one_way_s = self._one_way_s(settings)
        round_trip_s = 2.0 * settings.delay_ms / 1e3
        gap_s, self.last_read_s = arrival_s - self.last_read_s, arrival_s
        self.revised_s = []
        while self.pending and self.pending[0].found_s <= arrival_s:  # found by its timers by now
            lost = self.pending.pop(0)
            self.before_pending_s = max(self.before_pending_s, lost.found_s + lost.after_found_s)
        if settings.loss > 0.0 and self.rng.random() < settings.loss:
            self.lost += 1
            if not self.pending:
                self.before_pending_s = self.last_due_s
            alone = gap_s > round_trip_s and not self.pending
            timers_s = min(probe_timeout_s(settings, alone), retransmission_timeout_s(settings))
            lost = _Lost(arrival_s + timers_s, self._recovery_s(settings, gap_s))
            self.pending.append(lost)
            due = max(self.last_due_s, lost.found_s + lost.after_found_s)
        else:
            if self.pending:  # its acknowledgement comes back one way after it arrives
                acked_s = arrival_s + one_way_s + self._one_way_s(settings)
                self._find(acked_s + min(RACK_WINDOW * round_trip_s, (DUPTHRESH - 1) * gap_s))
            due = max(self.last_due_s, arrival_s + one_way_s)
        self.last_due_s = due
        return due


class Stalls:
    """The stall windows of a proxy on its monotonic clock: scheduled ones wait until the
    run's clock is known (:meth:`anchor`), live ones start now (:meth:`now`)."""

    def __init__(self, scheduled: tuple[Stall, ...] = ()) -> None:
        self.zero_s: Optional[float] = None  # the monotonic time of the run's clock 0
        self.scheduled = tuple(scheduled)
        self.windows: list[tuple[float, float]] = []  # live stalls, monotonic (start, end)

    def anchor(self, zero_s: float) -> None:
        """The run's clock 0 is at monotonic ``zero_s`` (kept from the first call on)."""
        if self.zero_s is None:
            self.zero_s = zero_s

    def schedule(self, stalls: tuple[Stall, ...]) -> None:
        self.scheduled = tuple(stalls)

    def now(self, now_s: float, for_s: float) -> None:
        """A stall from ``now_s`` for ``for_s`` seconds."""
        self.windows.append((now_s, now_s + for_s))

    def clear(self) -> None:
        self.scheduled, self.windows = (), []

    def all_windows(self) -> list[tuple[float, float]]:
        out = list(self.windows)
        if self.zero_s is not None:
            out += [(self.zero_s + s.at_s, self.zero_s + s.at_s + s.for_s) for s in self.scheduled]
        return out

    def held_until(self, now_s: float) -> Optional[float]:
        """If ``now_s`` is inside a stall, when it (and any stall it runs into) ends; else None."""
        windows = self.all_windows()
        end: Optional[float] = None
        t = now_s
        moved = True
        while moved:
            moved = False
            for start, stop in windows:
                if start <= t < stop:
                    end = t = stop
                    moved = True
        return end

    def next_start(self, now_s: float) -> Optional[float]:
        """The start of the next stall after ``now_s`` (None if none is known)."""
        starts = [start for start, _ in self.all_windows() if start > now_s]
        return min(starts) if starts else None

    def on_run_clock(self, now_s: float) -> tuple[Stall, ...]:
        """Every stall not yet over, on the run's clock (live ones too, once it is known)."""
        if self.zero_s is None:
            return self.scheduled
        return tuple(
            Stall(start - self.zero_s, stop - start) for start, stop in sorted(self.all_windows()) if stop > now_s
        )

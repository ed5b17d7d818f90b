"""Link faults in wall time: what the link-fault proxy (:mod:`net.link_proxy`) does to the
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
probability ``loss`` a chunk is "lost" and arrives one retransmission timeout later,
RTO = :data:`RTO_MIN_S` + the round trip (2 x delay), doubling at every further loss of
the same chunk (Linux: srtt + max(4 rttvar, 200 ms), backing off exponentially), and
everything behind it in that direction waits (head-of-line blocking). Dropping whole
Zenoh batches instead keeps a session alive but loses declarations for good (measured,
docs/design.md#link-faults).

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

RTO_MIN_S = 0.2  # Linux's TCP_RTO_MIN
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


class DelayLine:
    """One direction's departure times (module docstring); ``rng`` draws the jitter and losses."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.last_due_s = -math.inf
        self.lost = 0  # chunks that waited for at least one retransmission

    def due(self, arrival_s: float, settings: LinkSettings) -> float:
        """When the chunk read at ``arrival_s`` leaves (before any stall)."""
        wait_s = settings.delay_ms / 1e3
        if settings.jitter_ms > 0.0:
            wait_s = max(0.0, wait_s + self.rng.uniform(-settings.jitter_ms, settings.jitter_ms) / 1e3)
        if settings.loss > 0.0 and self.rng.random() < settings.loss:
            self.lost += 1
            rto_s = retransmission_timeout_s(settings)
            wait_s += rto_s
            while self.rng.random() < settings.loss:  # the retransmission lost too: back off
                rto_s *= 2.0
                wait_s += rto_s
        due = max(self.last_due_s, arrival_s + wait_s)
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

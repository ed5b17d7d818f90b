"""The link-fault flags: ``corral up --link-*``, ``corral proxy`` and ``corral link``.

``corral up`` takes, each repeatable, ``TARGET=VALUE`` with a target of
:func:`corral.faults.link.parse_target` (``agent/<id>``, ``plant``, ``recorder``,
``dashboard``)::

    --link-delay-ms agent/3=50      (each way)
    --link-jitter-ms agent/3=10     (uniform in [-10, +10] ms around the delay)
    --link-loss agent/3=0.05        (per chunk, as TCP turns it into latency: one retransmission timeout)
    --link-stall agent/3=10:2       (at 10 s on the run's clock, for 2 s; repeatable per target)

Every value is checked as an argparse type (one line, exit 2); a target the run does not
have (a UAV not in the scenario, ``recorder`` without ``--record``, ``dashboard`` with
``--headless``) or a value given twice for one target is a :class:`corral.flags.args.BadInput`.
"""

from __future__ import annotations

import argparse
import math
from argparse import ArgumentTypeError
from collections.abc import Callable

from corral.faults.link import LOSS_MAX, LinkSettings, Stall, parse_target, target_uav
from corral.flags import args as valid
from corral.flags.args import BadInput, dest

MAX_DELAY_MS = 60_000.0  # a minute each way: beyond, no Zenoh link stays up (its lease is 1 s)


def _number(text: str, low: float, high: float, what: str, *, low_open: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
    if not (math.isfinite(value) and (value > low if low_open else value >= low) and value <= high):
        bracket = "(" if low_open else "["
        raise ArgumentTypeError(f"{what} must be in {bracket}{low:g}, {high:g}], got {text!r}")
    return value


def target(text: str) -> str:
    """A link-fault target: ``agent/<id>``, ``plant``, ``recorder`` or ``dashboard``."""
    try:
        return parse_target(text)
    except ValueError as exc:
        raise ArgumentTypeError(str(exc)) from None


def seed(text: str) -> int:
    """A seed of the jitter's and losses' draws: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def _tcp(check: Callable[[str], str]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if not text.startswith("tcp/"):
            raise ArgumentTypeError(f"must be tcp/HOST:PORT (the proxy forwards TCP), got {text!r}")
        return check(text)

    parse.__name__ = f"tcp_{check.__name__}"
    return parse


tcp_endpoint = _tcp(valid.endpoint)
tcp_listen_endpoint = _tcp(valid.listen_endpoint)


def delay_ms(text: str) -> float:
    """A delay or jitter in ms, each way: 0..60000."""
    return _number(text, 0.0, MAX_DELAY_MS, "the delay (ms)")


def loss(text: str) -> float:
    """A loss probability per chunk, 0..0.5."""
    return _number(text, 0.0, LOSS_MAX, "the loss probability")


def stall_s(text: str) -> float:
    """How long a stall lasts, s: > 0, at most an hour."""
    return _number(text, 0.0, 3600.0, "the stall (s)", low_open=True)


def stall(text: str) -> Stall:
    """``AT:FOR``: a stall at AT s on the run's clock (>= 0), for FOR s (> 0)."""
    at, colon, length = text.partition(":")
    if not colon:
        raise ArgumentTypeError(f"a stall is AT:FOR (seconds on the run's clock, then how long), got {text!r}")
    return Stall(_number(at, 0.0, 1e6, "the stall's start (s)"), stall_s(length))


def _targeted(value: Callable[[str], object]) -> Callable[[str], tuple[str, object]]:
    def parse(text: str) -> tuple[str, object]:
        where, eq, rest = text.partition("=")
        if not eq:
            raise ArgumentTypeError(f"must be TARGET=VALUE (agent/3=50), got {text!r}")
        return target(where), value(rest)

    parse.__name__ = f"targeted_{value.__name__}"
    return parse


targeted_delay_ms = _targeted(delay_ms)
targeted_loss = _targeted(loss)
targeted_stall = _targeted(stall)

UP_FLAGS = {  # flag -> (settings field, type, help)
    "--link-delay-ms": ("delay_ms", targeted_delay_ms, "TARGET=MS: added latency each way (agent/3=50)"),
    "--link-jitter-ms": ("jitter_ms", targeted_delay_ms, "TARGET=MS: uniform +-MS around the delay"),
    "--link-loss": ("loss", targeted_loss, "TARGET=P: loss per chunk, as TCP's retransmission delay (<= 0.5)"),
    "--link-stall": ("stalls", targeted_stall, "TARGET=AT:FOR: nothing passes for FOR s from AT s (10:2)"),
}


def add_up_flags(parser: argparse.ArgumentParser) -> None:
    """``corral up``'s ``--link-*`` flags (module docstring)."""
    group = parser.add_argument_group("link faults (wall time; each target's links through a proxy)")
    for flag, (_, kind, text) in UP_FLAGS.items():
        group.add_argument(flag, action="append", type=kind, default=None, metavar="TARGET=V", help=text)


def settings_of(
    args: argparse.Namespace, uav_ids: list[int], *, headless: bool, record: bool
) -> dict[str, LinkSettings]:
    """Each faulted target's settings from ``corral up``'s flags (empty: no link faults)."""
    fields: dict[str, dict[str, object]] = {}
    for flag, (name, _, _) in UP_FLAGS.items():
        for where, value in getattr(args, dest(flag)) or ():
            _check_target(flag, where, uav_ids, headless=headless, record=record)
            mine = fields.setdefault(where, {})
            if name == "stalls":
                mine["stalls"] = (*mine.get("stalls", ()), value)
            elif name in mine:
                raise BadInput(flag, f"{where} is given twice")
            else:
                mine[name] = value
    return {where: LinkSettings(**values) for where, values in fields.items()}  # type: ignore[arg-type]


def _check_target(flag: str, where: str, uav_ids: list[int], *, headless: bool, record: bool) -> None:
    uav = target_uav(where)
    if uav is not None and uav not in uav_ids:
        raise BadInput(flag, f"UAV {uav} is not in the scenario (its UAVs: {uav_ids})")
    if where == "recorder" and not record:
        raise BadInput(flag, "the recorder runs only with --record")
    if where == "dashboard" and headless:
        raise BadInput(flag, "there is no dashboard with --headless")

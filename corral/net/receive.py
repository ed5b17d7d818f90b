"""Receiving on Zenoh the one way every corral process does: decode, count, drop the bad.

:func:`subscribe` declares a subscriber whose callback decodes each sample with a
:mod:`corral.codec` decoder, counts it in a :class:`Counts`, drops (and counts as
malformed) what does not decode, and hands the message to the handler; :func:`get`
does the same for the replies of a query. A malformed message never reaches a handler
and never raises in a Zenoh callback.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Optional, TypeVar

import zenoh

from corral import keys
from corral.codec import Decode, Rejected
from corral.validate import MALFORMED, Rejections

T = TypeVar("T")


@dataclass
class Counts:
    """A process's message counts (what its ``status/<role>/<id>`` reports); ``rejections``
    holds the malformed ones per key (relative to the swarm) under ``"malformed"``."""

    sent: int = 0
    received: int = 0
    malformed: int = 0
    last_rejection: str = ""  # the reason of the newest malformed message
    rejections: Rejections = field(default_factory=Rejections)

    def rejected(self, rejection: Rejected, key: str = "") -> None:
        self.malformed += 1
        self.last_rejection = rejection.reason
        parts = keys.split(key)
        self.rejections.add(parts[1] if parts is not None else key, MALFORMED)


def subscribe(
    session: zenoh.Session, key: str, decode: Decode[T], handler: Callable[[T], Any], counts: Counts, **options: Any
) -> zenoh.Subscriber:
    """A subscriber on ``key`` that gives ``handler`` every sample that decodes."""

    def on_sample(sample: zenoh.Sample) -> None:
        counts.received += 1
        message = decode(sample.payload.to_bytes())
        if type(message) is Rejected:
            counts.rejected(message, str(sample.key_expr))
            return
        handler(message)

    return session.declare_subscriber(key, on_sample, **options)


def get(
    session: zenoh.Session,
    key: str,
    decode: Decode[T],
    *,
    timeout_s: float,
    counts: Optional[Counts] = None,
    payload: Optional[bytes] = None,
) -> Iterator[T]:
    """The decoded replies to one query of ``key`` (malformed ones counted and skipped)."""
    for reply in session.get(key, payload=payload, timeout=timeout_s):
        if reply.ok is None:
            continue
        message = decode(reply.ok.payload.to_bytes())
        if type(message) is Rejected:
            if counts is not None:
                counts.rejected(message, key)
            continue
        yield message

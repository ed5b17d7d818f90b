"""The one codec of corral's wire: msgpack for the loop's messages, JSON for edit requests.

Every receiver decodes through a decoder made here: it returns the message, or a
:class:`Rejected` with the reason, and never raises, so that a malformed message is
counted and dropped and nothing else happens (the receivers in :mod:`corral.net.receive` do the
counting). Encoders and decoders are built once per process, as msgspec recommends.
Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, TypeVar, Union

import msgspec

T = TypeVar("T")


class Rejected(NamedTuple):
    """What a decoder returns for a payload that is not a valid message of its type."""

    reason: str


Decode = Callable[[bytes], Union[T, Rejected]]

_ERRORS = (msgspec.DecodeError, msgspec.ValidationError)


def decoder(message_type: type[T]) -> Decode[T]:
    """``decode(payload) -> message | Rejected`` for msgpack payloads of ``message_type``."""
    return _rejecting(msgspec.msgpack.Decoder(message_type).decode, message_type)


def json_decoder(message_type: type[T]) -> Decode[T]:
    """The same for JSON payloads (edit requests and their replies)."""
    return _rejecting(msgspec.json.Decoder(message_type).decode, message_type)


def _rejecting(decode: Callable[[bytes], T], message_type: type) -> Decode[T]:
    name = getattr(message_type, "__name__", str(message_type))

    def decode_or_reject(payload: bytes) -> Union[T, Rejected]:
        try:
            return decode(payload)
        except _ERRORS as exc:
            return Rejected(f"not a {name}: {exc}")

    return decode_or_reject


encode = msgspec.msgpack.Encoder().encode  # message -> msgpack bytes
encode_json = msgspec.json.Encoder().encode  # message -> JSON bytes

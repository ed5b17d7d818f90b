"""ROS 2's own serializer as the judge of corral's CDR: rclpy (ROS 2 Jazzy's client library,
from PyPI: ``corral[ros2]``) deserializes a payload into its generated message class and
serializes it again; the two byte strings must be equal but for CDR's alignment padding.

Fast CDR, under ``rclpy.serialization.serialize_message``, leaves the padding bytes as
whatever was in memory (CDR does not say what they hold); corral's serializer writes
zeros. Where the padding lies is found here from the message's own layout as rclpy's
generated class describes it (``get_fields_and_field_types``: the field types as ROS 2's
IDL names them), walked with the decoded values for the lengths of strings and
sequences: classic CDR (XCDR1, what ROS 2 Jazzy sends), each primitive aligned to its size
counted from the end of the 4-byte encapsulation header. Nothing of corral's is used.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from pathlib import Path

HEADER = 4  # the encapsulation header: the representation id and options
SIZES = {
    "boolean": 1,
    "octet": 1,
    "byte": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "int64": 8,
    "uint64": 8,
    "double": 8,
}
_SEQUENCE = re.compile(r"^sequence<([^,>]+)(?:, ?\d+)?>$")
_ARRAY = re.compile(r"^(.+)\[(\d+)\]$")
_STRING = re.compile(r"^w?string(?:<\d+>)?$")


def message_class(msgtype: str):
    """``geometry_msgs/msg/PoseStamped`` -> ROS 2's generated class (rclpy's message package)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def padding(message, payload_size: int) -> set[int]:
    """The offsets, in a payload of ``message`` (header included), of CDR's alignment padding."""
    pad: set[int] = set()
    end = _walk(message, HEADER, pad)
    pad.update(range(end, payload_size))  # (a serializer may round the whole up: trailing bytes)
    return pad


def _align(at: int, size: int, pad: set[int]) -> int:
    aligned = HEADER + -(-(at - HEADER) // size) * size
    pad.update(range(at, aligned))
    return aligned


def _walk(message, at: int, pad: set[int]) -> int:
    for field, kind in message.get_fields_and_field_types().items():
        at = _value(kind, getattr(message, field), at, pad)
    return at


def _value(kind: str, value, at: int, pad: set[int]) -> int:
    if kind in SIZES:
        return _align(at, SIZES[kind], pad) + SIZES[kind]
    if _STRING.match(kind):
        encoded = value.encode("utf-8") if kind.startswith("string") else value.encode("utf-16-le")
        return _align(at, 4, pad) + 4 + len(encoded) + (1 if kind.startswith("string") else 0)
    sequence, array = _SEQUENCE.match(kind), _ARRAY.match(kind)
    if sequence:
        at = _align(at, 4, pad) + 4
        element = sequence.group(1)
    elif array:
        element = array.group(1)
    else:
        return _walk(value, at, pad)  # a nested message
    for item in value:
        at = _value(element, item, at, pad)
    return at


def round_trip(payload: bytes, msgtype: str):
    """Deserialize ``payload`` with ROS 2's own deserializer into ``msgtype``'s class, serialize
    the result again with ROS 2's own serializer; the message, and the offsets where the two
    byte strings differ outside the padding (empty: equal but for padding)."""
    from rclpy.serialization import deserialize_message, serialize_message

    message = deserialize_message(payload, message_class(msgtype))
    again = serialize_message(message)
    pad = padding(message, max(len(payload), len(again)))
    if len(again) != len(payload):
        return message, {-1}
    return message, {k for k, (a, b) in enumerate(zip(payload, again)) if a != b and k not in pad}


def installed_hash(msgtype: str) -> str:
    """The RIHS01 hash in the installed package's type description
    (``share/<package>/<kind>/<Name>.json``, as the ROS 2 wheels and colcon install it)."""
    package, kind, name = msgtype.split("/")
    description = json.loads((Path(sys.prefix) / "share" / package / kind / f"{name}.json").read_text())
    (entry,) = [h for h in description["type_hashes"] if h["type_name"] == msgtype]
    return entry["hash_string"]

"""The attachment rmw_zenoh puts with every message it publishes: pure bytes.

From ros2/rmw_zenoh ``docs/design.md`` ("Publishers") and
``rmw_zenoh_cpp/src/detail/attachment_helpers.cpp`` (``AttachmentData::serialize_to_zbytes``,
zenoh-ext's serializer): the sequence number (int64, little-endian, from 1 per
publisher), the source timestamp (int64 ns since the UNIX epoch, little-endian), then the
publisher's GID as zenoh-ext serializes a 16-byte array: its length as one LEB128 byte
(16) and the 16 bytes, 33 bytes in all (PX4-Autopilot's ``src/modules/zenoh/rmw_attachment.h``
has the same layout, packed). ``tests/test_ros2.py`` checks both directions against
zenoh-ext's own ``z_serialize`` / ``z_deserialize``.

The GID is rmw_zenoh's (:func:`gid_of`, ``liveliness_utils.cpp``, ``Entity::Entity``): the
XXH3-128 hash of the publisher's liveliness token (``simplified_xxhash3.cpp``: xxHash's
XXH3_128bits, default secret, no seed), its low 64 bits then its high 64 bits, each
little-endian (a ``memcpy`` of the two ``uint64_t`` on a little-endian machine), so that
a subscriber that looks a message's publisher up in its graph by GID finds it.
"""

from __future__ import annotations

import struct
from typing import Optional

import msgspec
import xxhash

GID_BYTES = 16
SIZE = 8 + 8 + 1 + GID_BYTES
_LAYOUT = struct.Struct(f"<qqB{GID_BYTES}s")
_LOW64 = (1 << 64) - 1


class Attachment(msgspec.Struct, frozen=True):
    sequence_number: int
    source_timestamp_ns: int
    source_gid: bytes  # 16 bytes


def encode(attachment: Attachment) -> bytes:
    """The 33 bytes of an attachment."""
    a = attachment
    return _LAYOUT.pack(a.sequence_number, a.source_timestamp_ns, GID_BYTES, a.source_gid)


def decode(data: bytes) -> Optional[Attachment]:
    """The attachment of ``data``, or None if it is not one (wrong size or GID length)."""
    if len(data) != SIZE:
        return None
    seq, stamp, n, gid = _LAYOUT.unpack(data)
    return Attachment(seq, stamp, gid) if n == GID_BYTES else None


def gid_of(token: str) -> bytes:
    """A publisher's 16-byte GID, from its liveliness token, as rmw_zenoh makes it."""
    value = xxhash.xxh3_128_intdigest(token.encode())
    return (value & _LOW64).to_bytes(8, "little") + (value >> 64).to_bytes(8, "little")

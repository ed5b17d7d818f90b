"""The IDL types of bench/transport.py's Cyclone DDS row (imported only when cyclonedds is
installed; no ``from __future__ import annotations``: cyclonedds.idl reads the annotations)."""

from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int64, sequence, uint8

BLOB_BYTES = 120  # room for an encoded Share (87 bytes)


@dataclass
class Blob(IdlStruct, typename="corral_bench::Blob"):
    """The encoded corral Share in a fixed array of octets, its length first: the fastest
    bytes in cyclonedds.idl (an array of uint8 is Python bytes; a sequence<octet> is a list of
    ints, and costs about 8 us more to write and 2 us more to read)."""

    size: uint8
    data: array[uint8, BLOB_BYTES]


@dataclass
class BlobSequence(IdlStruct, typename="corral_bench::BlobSequence"):
    """The encoded Share as ``sequence<octet>`` (a ROS 2 ``uint8[] data``)."""

    data: sequence[uint8]


@dataclass
class ShareIdl(IdlStruct, typename="corral_bench::Share"):
    """corral's Share as a ROS 2 user would write its .msg: its fields, in CDR."""

    tick: int64
    t_s: float64
    pbar: array[float64, 3]
    pbar_dot: array[float64, 3]
    yaw_rad: float64
    yaw_rate_rad_s: float64

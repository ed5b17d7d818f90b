"""MCAP recordings of corral messages: one channel per key, msgpack payloads.

Each channel's topic is the message's Zenoh key (``corral/<swarm>/uav/<i>/state`` ...,
``corral/<swarm>/config``); its message encoding is ``msgpack``, and a ``uav/<i>/<kind>``
channel carries the message Struct's JSON schema (encoding ``jsonschema``), so any MCAP
tool can list and decode it. Times are nanoseconds; log time is the simulation time of
the message for ``corral sim`` (the in-process runner), and the wall-clock time of its
arrival at the recorder for a live recording (``corral record``, ``corral up``). Publish
time equals log time. A metadata record ``corral`` holds the scenario text and the run's
parameters (``swarm`` among them).

:func:`read` decodes the states, shares and commands, and the swarm's configuration
versions (``config``: every accepted edit of a live run), so that a recording can be
replayed with the edits in force (see :mod:`corral.commands.plot`).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import msgspec
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from corral import keys
from corral.codec import Decode, Rejected, decoder
from corral.messages import MESSAGE_TYPES, Config, json_schema
from corral.scenario import Scenario, ScenarioError, decode

ENCODING = "msgpack"
SCHEMA_NAMES = {"state": "corral.State", "share": "corral.Share", "cmd": "corral.Command"}


class McapRecorder:
    """Write corral messages to ``path`` (a context manager; ``close`` finishes the file)."""

    def __init__(self, path: str | Path, *, metadata: dict[str, str] | None = None, chunk_size: int = 1 << 20) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115  (closed by close(), or the context manager)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="corral")
        self._schemas = {
            kind: self._writer.register_schema(name=SCHEMA_NAMES[kind], encoding="jsonschema", data=json_schema(kind))
            for kind in MESSAGE_TYPES
        }
        self._channels: dict[str, int] = {}
        self.count = 0
        if metadata:
            self._writer.add_metadata("corral", metadata)

    def write(self, topic: str, data: bytes, *, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Record one encoded message under its key ``topic``."""
        channel = self._channels.get(topic)
        if channel is None:
            parsed = keys.parse_uav_key(topic)
            kind = parsed[2] if parsed else None
            schema = self._schemas.get(kind, 0) if kind else 0
            channel = self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=ENCODING, schema_id=schema
            )
        self._writer.add_message(
            channel,
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=self.count,
        )
        self.count += 1

    def flush(self) -> None:
        """Finish the chunk in progress and push it to the file (a crash keeps it)."""
        self._writer.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Record(NamedTuple):
    topic: str
    kind: str  # "state", "share", "cmd", "config" (or "": a key corral does not decode, or malformed)
    uav_id: int  # -1 for a key that is not a UAV's
    log_time_ns: int
    message: Any  # the decoded Struct, or the raw bytes (unknown kind, malformed)


def _raw_messages(f) -> Iterator[tuple[str, Any]]:
    """(topic, message record) of a finished file in log-time order; of a file cut off by
    a crash (no summary, maybe a torn last record), every complete message in file order."""
    try:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            yield channel.topic, message
        return
    except (McapError, EndOfFile, struct.error, ValueError):
        f.seek(0)
    topics: dict[int, str] = {}
    try:
        for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                yield topics.get(record.channel_id, ""), record
    except (McapError, EndOfFile, struct.error, ValueError):
        return  # the torn tail of a killed recorder


def read(path: str | Path) -> Iterator[Record]:
    """Every message of a recording, decoded into its Struct (log-time order); a message
    that does not decode comes as raw bytes with kind ``""``."""
    decoders: dict[str, Decode] = {kind: decoder(cls) for kind, cls in MESSAGE_TYPES.items()}
    decode_config = decoder(Config)
    with open(path, "rb") as f:
        for topic, message in _raw_messages(f):
            parsed = keys.parse_uav_key(topic)
            if parsed and parsed[2] in decoders:
                yield _record(topic, parsed[2], parsed[1], message, decoders[parsed[2]])
            elif (split := keys.split(topic)) is not None and topic == keys.config(split[0]):
                yield _record(topic, "config", -1, message, decode_config)
            else:
                yield Record(topic, "", -1, message.log_time, message.data)


def _record(topic: str, kind: str, uav_id: int, message: Message, decode: Decode) -> Record:
    decoded = decode(message.data)
    if type(decoded) is Rejected:
        return Record(topic, "", uav_id, message.log_time, message.data)
    return Record(topic, kind, uav_id, message.log_time, decoded)


def metadata(path: str | Path) -> dict[str, str]:
    """The ``corral`` metadata record of a recording (empty if there is none)."""
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Metadata) and record.name == "corral":
                    return dict(record.metadata)
        except (McapError, EndOfFile, struct.error, ValueError):
            pass
    return {}


class ExportResult(msgspec.Struct, frozen=True):
    """What an export wrote (:mod:`corral.foxglove.export`, :mod:`corral.ros2.bag`)."""

    messages: int  # written
    by_topic: dict[str, int]
    rejected: dict[str, dict[str, int]]  # key -> reason -> count (corral.validate)
    wall_s: float


def scenario_of(path: str | Path) -> tuple[Scenario, dict[str, str]]:
    """The scenario kept in a recording's metadata, and the metadata; ScenarioError if none."""
    meta = metadata(path)
    if not meta.get("scenario"):
        raise ScenarioError(str(path), "metadata.scenario", "the recording carries no scenario")
    return decode(meta["scenario"], source=f"{path} (metadata)"), meta

"""``corral export RUN.mcap --foxglove OUT.mcap``: a recording as Foxglove opens it
(``--ros2 OUT``: as a rosbag2 bag, :mod:`corral.commands.ros2_bag`).

A corral recording holds msgpack arrays, which Foxglove cannot decode. The export reads
one (:func:`corral.commands.recording.read`: states, shares, commands, configurations; the
agents' statuses) with the scenario in its metadata, and writes an MCAP file of
well-known encodings with foxglove-sdk's writer:

- ``/uav/<i>/transform``  ``foxglove.FrameTransform`` (protobuf), world -> ``uav<i>``,
  one per state; ``/scene``  ``foxglove.SceneUpdate`` (protobuf), one per tick whose
  states all came, and ``/scene/static`` with what does not move, with the first and
  then once a second of log time (:mod:`corral.commands.foxglove_scene`);
- the JSON channels of :mod:`corral.commands.foxglove_model` with named fields:
  ``/uav/<i>/state``, ``/uav/<i>/share``, ``/uav/<i>/cmd``, ``/uav/<i>/status``,
  ``/swarm``, ``/config`` (version 0 from the scenario, at the first message's time).

Every message keeps its source's log time (simulation time for a ``corral sim``
recording, the recorder's wall clock for a live one); timestamps inside the messages are
the same. What validation refuses is left out and counted (:class:`ExportResult`); a
state of a tick already exported (a lockstep re-send) is left out. The metadata record
``corral`` is copied, with ``exported_from`` added.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import foxglove
import msgspec
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from corral import keys
from corral.codec import Rejected, decoder
from corral.commands import args as valid
from corral.commands import recording
from corral.commands.args import BadInput
from corral.commands.foxglove_model import (
    CONFIG,
    SCENE,
    STATIC,
    STATIC_EVERY_NS,
    SWARM,
    Telemetry,
    topic_schemas,
    uav_topic,
)
from corral.commands.foxglove_scene import Scene, frame_transform
from corral.messages import Status
from corral.scenario import Scenario, ScenarioError, decode
from corral.validate import MALFORMED

_encode = msgspec.json.Encoder().encode


class ExportResult(msgspec.Struct, frozen=True):
    messages: int  # written
    by_topic: dict[str, int]
    rejected: dict[str, dict[str, int]]  # key -> reason -> count (corral.validate)
    wall_s: float


def scenario_of(path: str | Path) -> tuple[Scenario, dict[str, str]]:
    """The scenario kept in a recording's metadata, and the metadata; ScenarioError if none."""
    meta = recording.metadata(path)
    if not meta.get("scenario"):
        raise ScenarioError(str(path), "metadata.scenario", "the recording carries no scenario")
    return decode(meta["scenario"], source=f"{path} (metadata)"), meta


class _Writer:
    """The output's channels, made on first use, on a context of their own."""

    def __init__(self, context: foxglove.Context, schemas: dict[str, dict[str, Any]]) -> None:
        self.context, self.schemas = context, schemas
        self.channels: dict[str, Any] = {}
        self.count: dict[str, int] = {}

    def json(self, topic: str, value: dict[str, Any], t_ns: int) -> None:
        channel = self.channels.get(topic)
        if channel is None:
            schema = self.schemas[topic]
            channel = self.channels[topic] = foxglove.Channel(topic, schema=schema, context=self.context)
        channel.log(_encode(value), log_time=t_ns)
        self.count[topic] = self.count.get(topic, 0) + 1

    def typed(self, topic: str, make: type, message: Any, t_ns: int) -> None:
        channel = self.channels.get(topic)
        if channel is None:
            channel = self.channels[topic] = make(topic, context=self.context)
        channel.log(message, log_time=t_ns)
        self.count[topic] = self.count.get(topic, 0) + 1


def export(source: str | Path, out: str | Path) -> ExportResult:
    """Write the Foxglove export of recording ``source`` to ``out`` (replacing it)."""
    wall0 = time.perf_counter()
    scenario, meta = scenario_of(source)
    model = Telemetry(scenario)
    scene = Scene(scenario.ids, scenario.box.bounds)
    decode_status = decoder(Status)
    context = foxglove.Context()
    options = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="")
    writer = foxglove.open_mcap(str(out), allow_overwrite=True, context=context, writer_options=options)
    w = _Writer(context, topic_schemas(scenario.ids))
    try:
        writer.write_metadata("corral", meta | {"exported_from": str(source)})
        first, next_static_ns = True, None
        for r in recording.read(source):
            t = r.log_time_ns
            if first:
                w.json(CONFIG, model.initial(), t)
                first = False
            if r.kind == "state":
                value = model.state(r.uav_id, r.message)
                if value is None:
                    continue
                w.typed(
                    uav_topic(r.uav_id, "transform"), FrameTransformChannel, frame_transform(r.uav_id, r.message, t), t
                )
                w.json(uav_topic(r.uav_id, "state"), value, t)
                tick = model.complete_tick()
                if tick is not None:
                    if next_static_ns is None or t >= next_static_ns:
                        w.typed(STATIC, SceneUpdateChannel, scene.static(t), t)
                        next_static_ns = t + STATIC_EVERY_NS
                    w.typed(SCENE, SceneUpdateChannel, scene.update(tick, t), t)
                    w.json(SWARM, model.swarm(tick), t)
            elif r.kind == "share" and r.uav_id in model.ids:
                if (value := model.share(r.uav_id, r.message)) is not None:
                    w.json(uav_topic(r.uav_id, "share"), value, t)
            elif r.kind == "cmd" and r.uav_id in model.ids:
                if (value := model.command(r.uav_id, r.message)) is not None:
                    w.json(uav_topic(r.uav_id, "cmd"), value, t)
            elif r.kind == "config":
                if (value := model.config(r.message)) is not None:
                    w.json(CONFIG, value, t)
            elif (name := _agent_status(r.topic)) is not None:
                status = decode_status(r.message)
                if type(status) is Rejected:
                    model.rejected.add(name, MALFORMED)
                elif (got := model.status(status)) is not None:
                    w.json(uav_topic(got[0], "status"), got[1], t)
            elif r.kind == "" and r.uav_id >= 0:  # a UAV's message that does not decode
                model.rejected.add(keys.relative(keys.split(r.topic)[0], r.topic), MALFORMED)  # type: ignore[index]
    finally:
        writer.close()
    return ExportResult(
        sum(w.count.values()), dict(sorted(w.count.items())), model.rejected.by_key, time.perf_counter() - wall0
    )


def _agent_status(topic: str) -> str | None:
    """``status/agent/<i>`` of an agent's status key, else None."""
    parts = keys.split(topic)
    return parts[1] if parts is not None and parts[1].startswith("status/agent/") else None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "recording", type=valid.mcap_file, metavar="RUN.mcap", help="a recording of corral sim or corral up (--record)"
    )
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument(
        "--foxglove", type=valid.output_file, metavar="OUT.mcap", help="the MCAP file to write, for the Foxglove app"
    )
    out.add_argument(
        "--ros2",
        type=valid.output_dir,
        metavar="OUT",
        help="the rosbag2 bag directory to write (MCAP storage, CDR; a bag there is replaced), for ros2 bag and RViz2",
    )


def run(args: argparse.Namespace) -> int:
    """Export, and say on stderr what was written."""
    flag, target = ("--foxglove", args.foxglove) if args.foxglove is not None else ("--ros2", args.ros2)
    if target.resolve() == args.recording.resolve() or args.recording.resolve().is_relative_to(target.resolve()):
        raise BadInput(flag, f"is or holds the recording itself: {str(target)!r}")
    try:
        if args.foxglove is not None:
            result = export(args.recording, args.foxglove)
        else:
            from corral.commands.ros2_bag import export_bag, replaceable

            if not replaceable(args.ros2):
                raise BadInput("--ros2", f"is a directory that is neither empty nor a bag: {str(args.ros2)!r}")
            result = export_bag(args.recording, args.ros2)
    except ScenarioError as exc:
        raise BadInput("RUN.mcap", str(exc)) from None
    rejected = f"; left out as invalid: {result.rejected}" if result.rejected else ""
    what = "channels" if args.foxglove is not None else "topics"
    print(
        f"{target}: {result.messages} messages on {len(result.by_topic)} {what} "
        f"from {args.recording} in {result.wall_s:.2f} s{rejected}",
        file=sys.stderr,
    )
    return 0

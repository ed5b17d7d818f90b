"""A recording as Foxglove opens it: ``corral export RUN.mcap --foxglove OUT.mcap``
(``--ros2 OUT``: as a rosbag2 bag, :mod:`corral.ros2.bag`).

A corral recording holds msgpack arrays, which Foxglove cannot decode. The export reads
one (:func:`corral.recording.mcap_file.read`: states, shares, commands, configurations; the
agents' statuses) with the scenario in its metadata, and writes an MCAP file of
well-known encodings with foxglove-sdk's writer:

- ``/uav/<i>/transform``  ``foxglove.FrameTransform`` (protobuf), world -> ``uav<i>``,
  one per state; ``/scene``  ``foxglove.SceneUpdate`` (protobuf), one per tick whose
  states all came, and ``/scene/static`` with what does not move, with the first and
  then once a second of log time (:mod:`corral.foxglove.scene`);
- the JSON channels of :mod:`corral.foxglove.model` with named fields:
  ``/uav/<i>/state``, ``/uav/<i>/share``, ``/uav/<i>/cmd``, ``/uav/<i>/status``,
  ``/swarm``, ``/config`` (version 0 from the scenario, at the first message's time).

Every message keeps its source's log time (simulation time for a ``corral sim``
recording, the recorder's wall clock for a live one); timestamps inside the messages are
the same. What validation refuses is left out and counted (:class:`corral.recording.mcap_file.ExportResult`); a
state of a tick already exported (a lockstep re-send) is left out. The metadata record
``corral`` is copied, with ``exported_from`` added.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import foxglove
import msgspec
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from corral import keys
from corral.codec import Rejected, decoder
from corral.foxglove.model import CONFIG, SCENE, STATIC, STATIC_EVERY_NS, SWARM, topic_schemas, uav_topic
from corral.foxglove.scene import Scene, frame_transform
from corral.messages import Status
from corral.recording import mcap_file
from corral.recording.mcap_file import ExportResult, scenario_of
from corral.telemetry import Telemetry
from corral.validate import MALFORMED

_encode = msgspec.json.Encoder().encode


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
        for r in mcap_file.read(source):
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

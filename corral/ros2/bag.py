"""``corral export RUN.mcap --ros2 OUT``: a recording as a rosbag2 bag, which ``ros2 bag
info`` and ``ros2 bag play`` read.

Reads a corral recording (:func:`corral.recording.mcap_file.read`, the scenario in its
metadata, :func:`corral.recording.mcap_file.scenario_of`) and writes, with rosbags' writer, a
rosbag2 bag directory ``OUT`` (``metadata.yaml`` and one MCAP file, storage ``mcap``,
bag version 9, serialization ``cdr``) of the topics of :mod:`corral.ros2.model`:
``/tf``, ``/corral/uav_<i>/pose``, ``/corral/uav_<i>/odom``, ``/corral/markers``,
``/corral/swarm``; each connection carries its type's definition and RIHS01 hash (rosbags
computes both from ROS 2 Jazzy's definitions). Every message is stamped, inside and as
the bag's timestamp, with its source's log time (simulation time from 0 for ``corral
sim``, the recorder's wall clock for ``corral up --record``): ``ros2 bag play --clock``
then drives ``/clock``, for an RViz2 with ``use_sim_time``. What validation refuses is left
out and counted, as in the Foxglove export; so is a lockstep re-send.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer

from corral import keys
from corral.recording import mcap_file
from corral.recording.mcap_file import ExportResult, scenario_of
from corral.ros2.model import Ros2Model, topics
from corral.validate import MALFORMED

BAG_VERSION = 9  # rosbag2's metadata version of Jazzy


def replaceable(out: Path) -> bool:
    """Whether ``out`` may be written: absent, an empty directory, or a bag (it has
    ``metadata.yaml``), which is replaced; anything else is left alone."""
    return not out.exists() or (out.is_dir() and (not any(out.iterdir()) or (out / "metadata.yaml").is_file()))


def export_bag(source: str | Path, out: str | Path) -> ExportResult:
    """Write the rosbag2 bag of recording ``source`` to the directory ``out`` (replacing a
    bag there; :func:`replaceable` must hold)."""
    wall0 = time.perf_counter()
    scenario, _ = scenario_of(source)
    model = Ros2Model(scenario)
    types = topics(scenario.ids)
    out = Path(out)
    if not replaceable(out):
        raise ValueError(f"{out} is neither empty nor a bag")
    if out.exists():
        shutil.rmtree(out)
    count: dict[str, int] = {}
    with Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=model.store) for topic, msgtype in types.items()
        }

        def write(pairs, t_ns: int) -> None:
            for topic, message in pairs:
                writer.write(connections[topic], t_ns, model.serialize(message, types[topic]))
                count[topic] = count.get(topic, 0) + 1

        for r in mcap_file.read(source):
            t = r.log_time_ns
            if r.kind == "state":
                write(model.state(r.uav_id, r.message, t), t)
                write(model.tick(t), t)
            elif r.kind == "config":
                model.telemetry.config(r.message)
            elif r.kind == "" and r.uav_id >= 0:  # a UAV's message that does not decode
                model.telemetry.rejected.add(keys.relative(keys.split(r.topic)[0], r.topic), MALFORMED)  # type: ignore[index]
    rejected = model.telemetry.rejected.by_key
    return ExportResult(sum(count.values()), dict(sorted(count.items())), rejected, time.perf_counter() - wall0)

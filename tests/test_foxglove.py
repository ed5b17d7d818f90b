"""Foxglove: ``corral export RUN.mcap --foxglove OUT.mcap`` and ``corral up --foxglove PORT``.

The export of a real ``corral sim --record`` run of paper-sim is read back with the
``mcap`` reader: every channel's schema name and encodings are checked, the protobuf
messages (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``) are decoded with the
schemas the file carries (Google's protobuf, not foxglove-sdk), the JSON ones validated
against theirs, and the values compared with the source recording's: transforms and
positions equal the states, beta equals p - Delta of the scenario's offsets, p-bar the
agents' shares, thrust their commands, log times the source's. A recording with broken
messages exports without them, counted. A real lockstep ``corral up --foxglove`` is then
watched by a WebSocket client that speaks Foxglove's protocol (subscribe to the
advertised channels) and receives scenes and transforms, and commands on demand.
Only 127.0.0.1; no sleeps (queues and socket reads with timeouts).
"""

from __future__ import annotations

import base64
import json
import math
import queue
import struct
import subprocess
import sys
import threading

import jsonschema
import msgspec
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from websockets.sync.client import connect

from corral import keys
from corral.codec import encode
from corral.faults.edge import DelayFault, LossFault
from corral.foxglove.export import export
from corral.foxglove.model import SCHEMAS
from corral.messages import Config, EdgeWeight, OffsetTransition, State, Status
from corral.offsets import ConstantOffset, offset_at
from corral.recording import mcap_file
from corral.recording.mcap_file import McapRecorder
from corral.scenario import load
from corral.telemetry import Telemetry

from conftest import PAPER, ROOT, process_fixture
from procs import free_port, stop_up

DURATION_S = 2.0
IDS = (1, 2, 3, 4)
TIMEOUT_S = 60.0
PROTOBUF = {
    "/scene": "foxglove.SceneUpdate",
    "/scene/static": "foxglove.SceneUpdate",
    **{f"/uav/{i}/transform": "foxglove.FrameTransform" for i in IDS},
}
JSON = {
    "/config": "corral.Config",
    "/swarm": "corral.Swarm",
    **{f"/uav/{i}/{k}": n for i in IDS for k, n in (("state", "corral.UavState"), ("share", "corral.Share"))},
    **{f"/uav/{i}/cmd": "corral.Command" for i in IDS},
}


def _corral(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "corral", *args], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S
    )


def _protobuf_class(name: str, data: bytes):
    """The message class of a protobuf schema as MCAP and Foxglove carry it (a FileDescriptorSet)."""
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


@pytest.fixture(scope="module")
@process_fixture
def exported(tmp_path_factory):
    """(source recording, export, stderr of corral export) of a short paper-sim run."""
    d = tmp_path_factory.mktemp("foxglove")
    src, out = d / "run.mcap", d / "run.foxglove.mcap"
    done = _corral("sim", str(PAPER), "--duration", str(DURATION_S), "--record", str(src), "--quiet")
    assert done.returncode == 0, done.stderr
    done = _corral("export", str(src), "--foxglove", str(out))
    assert done.returncode == 0, done.stderr
    return src, out, done.stderr


@pytest.fixture(scope="module")
def decoded(exported):
    """topic -> [(log time ns, publish time ns, decoded message)] of the export, and
    topic -> (schema name, schema encoding, message encoding)."""
    _, out, _ = exported
    messages: dict[str, list] = {}
    kinds = {}
    classes, validators = {}, {}
    with open(out, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=True):
            kinds[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            if channel.message_encoding == "protobuf":
                cls = classes.get(schema.id) or classes.setdefault(schema.id, _protobuf_class(schema.name, schema.data))
                value = cls.FromString(m.data)
            else:
                value = json.loads(m.data)
                if schema.id not in validators:
                    validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
                validators[schema.id].validate(value)
            messages.setdefault(channel.topic, []).append((m.log_time, m.publish_time, value))
    return messages, kinds


@pytest.mark.process
def test_every_channel_has_a_foxglove_schema_and_a_well_known_encoding(exported, decoded):
    _, kinds = decoded
    assert set(kinds) == set(PROTOBUF) | set(JSON)  # (no agent status in a corral sim recording)
    for topic, name in PROTOBUF.items():
        assert kinds[topic] == (name, "protobuf", "protobuf"), topic
    for topic, name in JSON.items():
        assert kinds[topic] == (name, "jsonschema", "json"), topic
    assert "messages on 20 channels" in exported[2]


def test_transforms_and_states_are_the_recorded_states_at_their_log_times(exported, decoded):
    src, _, _ = exported
    messages, _ = decoded
    scenario = load(PAPER)
    offsets = {u.id: u.offset for u in scenario.uav}
    (zlo, zhi) = scenario.box.z
    states = {i: [] for i in IDS}
    for r in mcap_file.read(src):
        if r.kind == "state":
            states[r.uav_id].append((r.log_time_ns, r.message))
    assert len(states[1]) == round(DURATION_S * scenario.clock.control_rate_hz)
    for i in IDS:
        transforms, values = messages[f"/uav/{i}/transform"], messages[f"/uav/{i}/state"]
        assert len(transforms) == len(values) == len(states[i])
        for (t_ns, s), (tt, tp, tf), (vt, _, v) in zip(states[i], transforms, values):
            assert tt == tp == vt == t_ns  # log time = publish time = the source's (simulation time)
            assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == t_ns
            assert (tf.parent_frame_id, tf.child_frame_id) == ("world", f"uav{i}")
            assert (tf.translation.x, tf.translation.y, tf.translation.z) == s.pos_world_m
            assert (tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z) == s.quat_wxyz
            assert (v["tick"], v["t_s"]) == (s.tick, s.t_s)
            assert tuple(v["position_m"].values()) == s.pos_world_m
            delta = offset_at(offsets[i], s.t_s).value  # (no edits in corral sim: version 0 throughout)
            beta = [s.pos_world_m[k] - delta[k] for k in range(3)]
            assert list(v["beta_m"].values()) == pytest.approx(beta, abs=1e-12)
            assert v["margin_m"] == pytest.approx(min(beta[2] - zlo, zhi - beta[2], *(3.5 - abs(b) for b in beta[:2])))
            tilt = math.degrees(math.acos(1.0 - 2.0 * (s.quat_wxyz[1] ** 2 + s.quat_wxyz[2] ** 2)))
            assert v["tilt_deg"] == pytest.approx(tilt, abs=1e-6)


def test_shares_and_commands_are_the_agents_and_pbar_of_the_state_is_the_shares(exported, decoded):
    src, _, _ = exported
    messages, _ = decoded
    shares, commands = {}, {}
    for r in mcap_file.read(src):
        if r.kind == "share":
            shares[(r.uav_id, r.message.tick)] = (r.log_time_ns, r.message)
        elif r.kind == "cmd":
            commands[(r.uav_id, r.message.tick)] = (r.log_time_ns, r.message)
    for i in IDS:
        got = {v["tick"]: (t, v) for t, _, v in messages[f"/uav/{i}/share"]}
        assert len(got) == len([k for k in shares if k[0] == i])
        for tick, (t, v) in got.items():
            t_src, share = shares[(i, tick)]
            assert t == t_src
            assert tuple(v["pbar"].values()) == share.pbar and tuple(v["pbar_dot"].values()) == share.pbar_dot
            assert (v["yaw_rad"], v["yaw_rate_rad_s"]) == (share.yaw_rad, share.yaw_rate_rad_s)
        for t, _, v in messages[f"/uav/{i}/cmd"]:  # (tracking onboard, the default: the sums of (3))
            t_src, command = commands[(i, v["tick"])]
            assert t == t_src and v["mode"] == "reference" and tuple(v["diff"].values()) == command.diff
            assert tuple(v["weight"].values()) == command.weight == (1.0, 1.0, 1.0)  # the ring: one neighbour
            assert v["yaw_diff_rad"] == command.yaw_diff_rad
        for _, _, v in messages[f"/uav/{i}/state"]:  # p-bar computed from the state, as the agent does
            share = shares[(i, v["tick"])][1]
            assert list(v["pbar"].values()) == pytest.approx(share.pbar, abs=1e-9)
            assert list(v["pbar_dot"].values()) == pytest.approx(share.pbar_dot, abs=1e-9)


def test_one_scene_a_tick_with_betas_and_the_rings_edges_and_the_box_and_uavs_each_second(decoded):
    messages, _ = decoded
    scenes, states = messages["/scene"], {i: messages[f"/uav/{i}/state"] for i in IDS}
    assert len(scenes) == len(states[1])
    swarm = messages["/swarm"]
    assert [t for t, _, _ in swarm] == [t for t, _, _ in scenes]
    for k, (t, _, scene) in enumerate(scenes):
        entities = {e.id: e for e in scene.entities}
        assert set(entities) == {"edges", "mean_beta"} | {f"beta{i}" for i in IDS}
        betas = []
        for i in IDS:
            assert states[i][k][0] == t
            beta = states[i][k][2]["beta_m"]
            betas.append(list(beta.values()))
            sphere = entities[f"beta{i}"].spheres[0].pose.position
            assert (sphere.x, sphere.y, sphere.z) == (beta["x"], beta["y"], beta["z"])
        mean = entities["mean_beta"].spheres[0].pose.position
        assert [mean.x, mean.y, mean.z] == pytest.approx([sum(c) / 4 for c in zip(*betas)], abs=1e-12)
        assert len(entities["edges"].arrows) == 4  # the directed ring 1 -> 2 -> 3 -> 4 -> 1
        assert swarm[k][2]["spread_m"] == pytest.approx(
            max(math.dist(b, [sum(c) / 4 for c in zip(*betas)]) for b in betas), abs=1e-12
        )
    statics = messages["/scene/static"]
    assert [t for t, _, _ in statics] == [0, 10**9]  # the first tick, then once a second
    for _, _, scene in statics:
        entities = {e.id: e for e in scene.entities}
        assert set(entities) == {"box"} | {f"uav{i}" for i in IDS}
        for i in IDS:
            assert entities[f"uav{i}"].frame_id == f"uav{i}" and entities[f"uav{i}"].frame_locked
            assert entities[f"uav{i}"].texts[0].text == f"UAV {i}"
        corners = {(p.x, p.y, p.z) for p in entities["box"].lines[0].points}
        assert corners == {(x, y, z) for x in (-3.5, 3.5) for y in (-3.5, 3.5) for z in (0.0, 4.0)}
    first = {e.id: e for e in scenes[0][2].entities}  # the arrow 1 -> 2 starts at UAV 1, its +x towards UAV 2
    p1, p2 = states[1][0][2]["position_m"], states[2][0][2]["position_m"]
    arrow = next(
        a for a in first["edges"].arrows if math.hypot(a.pose.position.x - p1["x"], a.pose.position.y - p1["y"]) < 0.3
    )
    q = arrow.pose.orientation
    x_axis = (1 - 2 * (q.y**2 + q.z**2), 2 * (q.x * q.y + q.w * q.z), 2 * (q.x * q.z - q.w * q.y))
    d = [p2[c] - p1[c] for c in "xyz"]
    n = math.sqrt(sum(c * c for c in d))
    assert list(x_axis) == pytest.approx([c / n for c in d], abs=1e-9)


def test_the_scenarios_configuration_is_version_0(decoded):
    messages, _ = decoded
    ((t, _, config),) = messages["/config"]
    assert t == 0 and config["version"] == 0 and config["source"] == "scenario"
    assert [(e["from_id"], e["to_id"]) for e in config["edges"]] == [(1, 2), (2, 3), (3, 4), (4, 1)]
    assert [(o["uav_id"], o["kind"]) for o in config["offsets"]] == [(i, "circle") for i in IDS]
    assert config["offsets"][1]["phase_rad"] == -math.pi / 2 and config["offsets"][1]["radius_m"] == 1.2


def _foxglove_parses(schema: dict, where: str = "") -> None:
    """The rules of the Foxglove app's JSON-schema reader, which turns a channel's schema into
    the fields its panels offer: an object has properties, every field one type (a list of
    types, or ``null``, fails the whole channel), an array's items one type."""
    assert schema.get("type") == "object" and isinstance(schema.get("properties"), dict), where
    for name, field in schema["properties"].items():
        kind = field.get("type")
        assert kind in ("boolean", "string", "number", "integer", "object", "array"), (where, name, kind)
        if kind == "object":
            _foxglove_parses(field, f"{where}.{name}")
        elif kind == "array":
            item = field["items"]
            assert item.get("type") in ("boolean", "string", "number", "integer", "object"), (where, name)
            if item["type"] == "object":
                _foxglove_parses(item, f"{where}.{name}[]")


def test_every_json_schema_is_one_foxglove_reads():
    for kind, schema in SCHEMAS.items():
        _foxglove_parses(schema, kind)
        assert schema["title"].startswith("corral.")


def test_a_live_configuration_with_a_transition_and_faults_is_flat_named_fields():
    scenario = load(PAPER)
    model = Telemetry(scenario)
    edges = tuple(EdgeWeight(e.from_, e.to, e.weight) for e in scenario.edge)
    offsets = {i: scenario.uav[k].offset for k, i in enumerate(IDS)}
    offsets[2] = OffsetTransition(offsets[2], ConstantOffset(value=(0.5, 0.0, 1.0)), 2.0)
    faults = (DelayFault(edge=(1, 2), delay_ms=200.0, start_s=1.0, end_s=5.0), LossFault(probability=0.2))
    value = model.config(Config(1, edges, offsets, faults=faults, fault_seed=7))
    jsonschema.Draft202012Validator(SCHEMAS["config"]).validate(value)
    assert value["source"] == "supervisor" and value["fault_seed"] == 7
    transition = value["offsets"][1]
    assert (transition["kind"], transition["duration_s"]) == ("transition", 2.0)
    assert transition["old"]["kind"] == "circle" and transition["new"]["value_m"] == {"x": 0.5, "y": 0.0, "z": 1.0}
    assert value["faults"] == [
        {
            "kind": "delay",
            "every_edge": False,
            "from_id": 1,
            "to_id": 2,
            "start_s": 1.0,
            "end_s": 5.0,
            "delay_ms": 200.0,
        },
        {"kind": "loss", "every_edge": True, "start_s": 0.0, "probability": 0.2},
    ]
    assert model.config(Config(1, edges, offsets)) is None  # not newer: refused and counted
    assert model.rejected.by_key == {"config": {"old-version": 1}}


def test_broken_messages_are_left_out_and_counted(tmp_path):
    scenario_text = PAPER.read_text()
    good = State(0, 0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    src = tmp_path / "broken.mcap"
    with McapRecorder(src, metadata={"scenario": scenario_text, "runner": "test", "swarm": "s"}) as rec:
        rec.write(keys.state("s", 1), encode(good), log_time_ns=0)
        nan = State(1, 0.01, (math.nan, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        rec.write(keys.state("s", 1), encode(nan), log_time_ns=10_000_000)
        rec.write(keys.state("s", 2), b"\x93not a state", log_time_ns=10_000_000)
        rec.write(keys.state("s", 1), encode(good), log_time_ns=20_000_000)  # a re-send of tick 0: left out
        later = msgspec.structs.replace(good, tick=3, t_s=0.03)
        rec.write(keys.state("s", 1), encode(later), log_time_ns=30_000_000)
        rec.write(keys.state("s", 1), encode(msgspec.structs.replace(good, tick=2, t_s=0.02)), log_time_ns=40_000_000)
        status = Status("agent", 2, 10, 11, 0, t_s=0.5, governor_active_s=0.25, share_age_s={1: 0.2})
        rec.write(keys.status("s", "agent", 2), encode(status), log_time_ns=50_000_000)
        stale = msgspec.structs.replace(status, share_age_s={1: -1.0})
        rec.write(keys.status("s", "agent", 2), encode(stale), log_time_ns=60_000_000)
    out = tmp_path / "out.mcap"
    result = export(src, out)
    assert result.rejected == {
        "uav/1/state": {"non-finite": 1, "out-of-order": 1},
        "uav/2/state": {"malformed": 1},
        "status/agent/2": {"implausible": 1},
    }
    assert result.by_topic == {"/config": 1, "/uav/1/state": 2, "/uav/1/transform": 2, "/uav/2/status": 1}
    with open(out, "rb") as f:
        ((_, _, m),) = make_reader(f).iter_messages(topics=["/uav/2/status"])
    assert m.log_time == 50_000_000
    assert json.loads(m.data) == {
        "t_s": 0.5, "config_version": 0, "share_age_s": [{"from_id": 1, "age_s": 0.2}], "max_share_age_s": 0.2,
        "governor_active_s": 0.25, "saturated_ticks": 0, "sent": 10, "received": 11, "malformed": 0,
    }  # fmt: skip


@pytest.mark.process
def test_a_recording_without_a_scenario_is_refused_naming_it(tmp_path):
    src = tmp_path / "bare.mcap"
    with McapRecorder(src) as rec:
        rec.write(keys.state("s", 1), b"", log_time_ns=0)
    done = _corral("export", str(src), "--foxglove", str(tmp_path / "out.mcap"))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"corral export: error: argument RUN.mcap: {src}: metadata.scenario: the recording carries no scenario"
    )
    assert not (tmp_path / "out.mcap").exists()


# -- live: corral up --foxglove -----------------------------------------------------------


class FoxgloveClient:
    """A WebSocket client of Foxglove's protocol: the advertised channels, subscriptions,
    and each message data frame as (topic, log time ns, decoded message)."""

    def __init__(self, url: str) -> None:
        self.ws = connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=TIMEOUT_S, max_size=None)
        assert self.ws.subprotocol == "foxglove.sdk.v1"
        self.channels: dict[int, dict] = {}
        self.by_subscription: dict[int, dict] = {}
        self.classes: dict[str, type] = {}
        while not self.channels:
            message = json.loads(self.ws.recv(timeout=TIMEOUT_S))
            if message["op"] == "advertise":
                self.channels = {c["id"]: c for c in message["channels"]}

    def topics(self) -> dict[str, dict]:
        return {c["topic"]: c for c in self.channels.values()}

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            channel = self.topics()[topic]
            sid = len(self.by_subscription) + 1
            self.by_subscription[sid] = channel
            subs.append({"id": sid, "channelId": channel["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def next(self) -> tuple[str, int, object]:
        while True:
            frame = self.ws.recv(timeout=TIMEOUT_S)
            if isinstance(frame, bytes) and frame[0] == 0x01:  # message data
                sid, t_ns = struct.unpack_from("<IQ", frame, 1)
                channel, payload = self.by_subscription[sid], frame[13:]
                if channel["encoding"] == "json":
                    return channel["topic"], t_ns, json.loads(payload)
                name = channel["schemaName"]
                if name not in self.classes:
                    self.classes[name] = _protobuf_class(name, base64.b64decode(channel["schema"]))
                return channel["topic"], t_ns, self.classes[name].FromString(payload)

    def close(self) -> None:
        self.ws.close()


class UpFoxglove:
    """A lockstep ``corral up --headless --foxglove PORT`` of the paper's scenario, started
    by hand and stopped as Ctrl-C stops it; its summary once stopped."""

    def __init__(self, tmp_path) -> None:
        self.port, self.run_dir, self.summary = free_port(), tmp_path / "run", tmp_path / "summary.json"
        argv = ["up", str(PAPER), "--headless", "--foxglove", str(self.port), "--duration", "600"]
        argv += ["--run-dir", str(self.run_dir), "--summary", str(self.summary)]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "corral", *argv], cwd=ROOT, stderr=subprocess.PIPE, text=True
        )
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(line) for line in self.proc.stderr], daemon=True).start()
        self.client = None
        try:
            line = lines.get(timeout=TIMEOUT_S)
            while not line.startswith("foxglove: "):
                line = lines.get(timeout=TIMEOUT_S)
            assert line.strip() == f"foxglove: ws://127.0.0.1:{self.port}"
            self.client = FoxgloveClient(f"ws://127.0.0.1:{self.port}")
        except BaseException:
            self.stop()
            raise

    def stop(self) -> dict:
        """The run stopped (SIGINT, as Ctrl-C: exit 130), and its summary."""
        if self.client is not None:
            self.client.close()
        code = stop_up(self.proc, self.run_dir)
        assert code == 130
        assert "foxglove" in {p["role"] for p in json.loads((self.run_dir / "run.json").read_text())["processes"]}
        return json.loads(self.summary.read_text())


def plant_asked(summary: dict) -> int:
    """The plant/states queries the plant answered over the run."""
    return summary["processes"]["plant"]["states_queries"]


@pytest.mark.process
def test_corral_up_foxglove_streams_scenes_transforms_and_commands_on_demand(tmp_path):
    from websockets.exceptions import InvalidStatus

    up = UpFoxglove(tmp_path)
    try:
        client = up.client
        with pytest.raises(InvalidStatus) as refused:  # (docs/foxglove.md: the subprotocol to offer)
            connect(f"ws://127.0.0.1:{up.port}", subprotocols=["foxglove.websocket.v1"], open_timeout=TIMEOUT_S)
        assert refused.value.response.status_code == 400
        topics = client.topics()
        assert topics["/scene"]["schemaName"] == "foxglove.SceneUpdate"
        assert topics["/scene"]["encoding"] == "protobuf"
        assert topics["/uav/1/transform"]["schemaName"] == "foxglove.FrameTransform"
        assert topics["/uav/1/state"]["schemaName"] == "corral.UavState"
        assert topics["/uav/1/state"]["schemaEncoding"] == "jsonschema"
        wanted = {"/scene", "/scene/static", "/uav/1/state", "/uav/1/cmd", *(f"/uav/{i}/transform" for i in IDS)}
        client.subscribe(*sorted(wanted))
        got: dict[str, list] = {}
        while set(got) != wanted or len(got["/scene"]) < 3 or len(got["/uav/1/cmd"]) < 3:
            topic, t_ns, message = client.next()
            got.setdefault(topic, []).append((t_ns, message))
        for _, scene in got["/scene"]:
            assert {e.id for e in scene.entities} == {"edges", "mean_beta", "beta1", "beta2", "beta3", "beta4"}
            assert len(next(e for e in scene.entities if e.id == "edges").arrows) == 4
        for _, scene in got["/scene/static"]:
            assert {e.id for e in scene.entities} == {"box", "uav1", "uav2", "uav3", "uav4"}
        for i in IDS:
            for _, tf in got[f"/uav/{i}/transform"]:
                assert (tf.parent_frame_id, tf.child_frame_id) == ("world", f"uav{i}")
                assert -3.5 < tf.translation.x < 3.5 and 0.0 < tf.translation.z < 4.0
        states = dict(got["/uav/1/state"])
        for t_ns, tf in got["/uav/1/transform"]:  # the transform is the state of the same poll
            if t_ns in states:
                assert tuple(states[t_ns]["position_m"].values()) == (
                    tf.translation.x,
                    tf.translation.y,
                    tf.translation.z,
                )
        ticks = [c["tick"] for _, c in got["/uav/1/cmd"]]
        assert ticks == sorted(ticks) and all(c["mode"] == "reference" for _, c in got["/uav/1/cmd"])
        # the ring: one neighbour, weight 1 (0 before its first share came)
        assert (
            all(c["weight"]["x"] in (0.0, 1.0) for _, c in got["/uav/1/cmd"])
            and got["/uav/1/cmd"][-1][1]["weight"]["x"] == 1.0
        )
    finally:
        summary = up.stop()
    assert plant_asked(summary) >= len(got["/scene"])  # each scene the answer to one query


@pytest.mark.process
def test_the_bridge_asks_the_plant_nothing_while_no_client_watches_what_the_states_feed(tmp_path):
    """A client of ``/config`` alone: the bridge sends it twice, a second apart, and in that
    second it would have asked the plant 30 times; it asks nothing. (The same run with a
    client of ``/scene`` is the test above: it asks.)"""
    up = UpFoxglove(tmp_path)
    try:
        up.client.subscribe("/config")
        assert [up.client.next()[0] for _ in range(2)] == ["/config", "/config"]
    finally:
        summary = up.stop()
    assert plant_asked(summary) == 0

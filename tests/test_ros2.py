"""ROS 2: ``corral up --ros2`` (rmw_zenoh's wire, live) and ``corral export RUN.mcap --ros2 OUT``.

rmw_zenoh itself does not install here (no wheel), so every part of its format is checked
against an implementation that is not corral's, and every payload against ROS 2's own
serializer (rclpy from PyPI, ``tests/ros2_native.py``: each deserializes into its generated
class and serializes back to the same bytes but for CDR padding; every type hash is the
installed package's):

- the keys and tokens against rmw_zenoh's own examples (ros2/rmw_zenoh ``docs/design.md``),
  the QoS strings against zenoh-ros2-sdk's encoder, the attachment against zenoh-ext's
  serialiser (``zenoh.ext.z_serialize``, what rmw_zenoh's ``attachment_helpers.cpp`` uses),
  the type hashes against rosbags' and zenoh-ros2-sdk's own REP 2011 computations;
- a real lockstep ``corral up --ros2 --record`` watched first by a plain Zenoh subscriber
  of ``/corral/uav_1/pose`` alone (the other topics send nothing meanwhile), then by one on
  ``0/**`` (every topic's key), a liveliness query on ``@ros2_lv/0/**`` (the node and
  publisher tokens), rosbags' CDR deserialiser (the values are the recorded states), and
  zenoh-ros2-sdk's subscriber (an independent rmw_zenoh client in Python, offline: the
  message definitions given as .msg files in a folder of the test), which receives
  ``/corral/uav_1/pose``;
- the bag of a 20 s ``corral sim --record`` of paper-sim read back by rosbags' reader
  (counts per topic, values) and decoded by mcap-ros2-support.

Only 127.0.0.1; no sleeps (queues and waits with timeouts).
"""

from __future__ import annotations

import json
import math
import queue
import subprocess
import sys
import threading
import time

import msgspec
import numpy as np
import pytest
import zenoh
import zenoh.ext
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk.qos import QosDurability, QosHistoryKind, QosProfile, QosReliability
from zenoh_ros2_sdk.utils import compute_type_hash_from_msg

from corral import keys
from corral.codec import encode as encode_message
from corral.messages import State
from corral.offsets import offset_at
from corral.recording import mcap_file
from corral.recording.mcap_file import McapRecorder
from corral.ros2.attachment import SIZE, Attachment, decode, encode, gid_of
from corral.ros2.bag import export_bag
from corral.ros2.edits import SERVICES
from corral.ros2.keys import (
    BEST_EFFORT,
    KEEP_ALL,
    TRANSIENT_LOCAL,
    Qos,
    data_key,
    dds_type,
    node_name,
    node_token,
    publisher_token,
    qos_string,
    service_token,
)
from corral.ros2.model import Ros2Model, topics
from corral.scenario import load

from conftest import PAPER, ROOT, process_fixture
from procs import stop_up, wait_for
from ros2_native import installed_hash, padding, round_trip

IDS = (1, 2, 3, 4)
POSE = "geometry_msgs/msg/PoseStamped"
TIMEOUT_S = 60.0
STORE = get_typestore(Stores.ROS2_JAZZY)
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"  # rmw_zenoh's docs/design.md
# The standard definitions PoseStamped is made of (ROS 2 Jazzy's .msg files, comments left out)
MSG_FILES = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose\n",
}


def _corral(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "corral", *args], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S
    )


def _body(q_wxyz, v):
    """R(q)^T v with a rotation matrix (not corral's quaternion arithmetic)."""
    w, x, y, z = q_wxyz
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return r.T @ np.asarray(v)


# -- the format, against rmw_zenoh's examples and independent encoders ------------------------


def test_keys_and_tokens_are_rmw_zenohs_own_examples():
    # docs/design.md, "Topic and Service name mapping to Zenoh key expressions" and "Graph Cache"
    assert STORE.hash_rihs01("std_msgs/msg/String") == STRING_HASH
    assert data_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH) == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert data_key(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH) == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "listener") == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    talker = publisher_token(
        2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "talker", "/chatter", "std_msgs/msg/String", STRING_HASH, Qos(7)
    )
    assert talker == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
    )
    assert dds_type("visualization_msgs/msg/MarkerArray") == "visualization_msgs::msg::dds_::MarkerArray_"
    assert node_token(0, "z", 0, "n", namespace="/corral") == "@ros2_lv/0/z/0/0/NN/%/%corral/n"
    assert node_name("paper-sim-3fa2c1.b") == "corral_paper_sim_3fa2c1_b"


@pytest.mark.parametrize(
    "qos, sdk",
    [
        (Qos(depth=10), QosProfile(history_depth=10)),
        (Qos(depth=100), QosProfile(history_depth=100)),
        (
            Qos(depth=5, reliability=BEST_EFFORT, durability=TRANSIENT_LOCAL),
            QosProfile(
                reliability=QosReliability.BEST_EFFORT, durability=QosDurability.TRANSIENT_LOCAL, history_depth=5
            ),
        ),
        (Qos(history=KEEP_ALL), QosProfile(history_kind=QosHistoryKind.KEEP_ALL, history_depth=42)),
    ],
)
def test_qos_strings_are_zenoh_ros2_sdks_against_rmw_zenohs_defaults(qos, sdk):
    """zenoh-ros2-sdk encodes relative to a default it is given: rmw_zenoh's (qos.cpp: keep last 42).
    (It writes a keep-last depth even when it is the default, where rmw_zenoh's qos_to_keyexpr
    leaves the field empty: that case is the next test's, from rmw_zenoh's source.)"""
    assert qos_string(qos) == sdk.encode(default=QosProfile(history_depth=42))


def test_qos_strings_of_rmw_zenohs_defaults_are_empty_fields():
    assert qos_string(Qos()) == "::,:,:,:,,"
    assert qos_string(Qos(depth=5, reliability=BEST_EFFORT, durability=TRANSIENT_LOCAL)) == "2:1:,5:,:,:,,"


def test_the_attachment_is_zenoh_exts_serialisation_both_ways():
    gid = gid_of("@ros2_lv/0/z/0/1/MP/%/%/n/%tf/t/h/::,100:,:,:,,")
    a = Attachment(7, 1_766_300_000_123_456_789, gid)
    ours = encode(a)
    theirs = zenoh.ext.z_serialize((zenoh.ext.Int64(7), zenoh.ext.Int64(1_766_300_000_123_456_789), gid))
    assert len(ours) == SIZE == 33 and ours == theirs.to_bytes()
    seq, stamp, got_gid = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zenoh.ZBytes(ours))
    assert (seq, stamp, got_gid) == (7, 1_766_300_000_123_456_789, gid)
    assert decode(ours) == a


def test_a_gid_is_rmw_zenohs_xxh3_128_of_the_token_low_half_first():
    # xxHash's own sanity value for the empty input: XXH3_128bits("") = {low 0x6001C324468D497F,
    # high 0x99AA06D3014798D8}; rmw_zenoh copies low64 then high64, little-endian
    assert gid_of("") == bytes.fromhex("7f498d4624c30160d8984701d306aa99")
    a, b = (
        gid_of("@ros2_lv/0/z/0/1/MP/%/%/n/%tf/t/h/::,100:,:,:,,"),
        gid_of("@ros2_lv/0/z/0/2/MP/%/%/n/%tf/t/h/::,:,:,:,,"),
    )
    assert len(a) == len(b) == 16 and a != b


def test_a_malformed_attachment_decodes_to_none():
    good = encode(Attachment(1, 2, bytes(16)))
    assert decode(good[:-1]) is None
    assert decode(good + b"\0") is None
    assert decode(good[:16] + b"\x0f" + good[17:]) is None  # a GID length other than 16


def test_the_pose_hash_is_rosbags_and_zenoh_ros2_sdks_from_the_definitions():
    deps = {t: d for t, d in MSG_FILES.items() if t != "geometry_msgs/msg/PoseStamped"}
    sdk = compute_type_hash_from_msg("geometry_msgs/msg/PoseStamped", MSG_FILES["geometry_msgs/msg/PoseStamped"], deps)
    assert sdk == STORE.hash_rihs01("geometry_msgs/msg/PoseStamped")
    assert sdk == "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"


# -- the bag -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
@process_fixture
def bag(tmp_path_factory):
    """(source recording, bag dir, stderr of corral export) of a 20 s corral sim of paper-sim."""
    d = tmp_path_factory.mktemp("ros2")
    src, out = d / "run.mcap", d / "run.bag"
    done = _corral("sim", str(PAPER), "--record", str(src), "--quiet")
    assert done.returncode == 0, done.stderr
    done = _corral("export", str(src), "--ros2", str(out))
    assert done.returncode == 0, done.stderr
    return src, out, done.stderr


def _states(src):
    out = {i: [] for i in IDS}
    for r in mcap_file.read(src):
        if r.kind == "state":
            out[r.uav_id].append((r.log_time_ns, r.message))
    return out


def test_the_bag_opens_in_rosbags_reader_with_a_message_per_state_and_tick(bag):
    src, out, stderr = bag
    states = _states(src)
    scenario = load(PAPER)
    ticks = len(states[1])
    assert ticks == round(scenario.duration_s * scenario.clock.control_rate_hz) == 2000
    assert all(len(states[i]) == ticks for i in IDS)
    with Reader(out) as reader:
        assert reader.message_count == 14 * ticks
        by_topic = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in by_topic.items()} == topics(IDS)
        for c in reader.connections:
            assert c.digest == STORE.hash_rihs01(c.msgtype)  # the RIHS01 hash rosbag2 keeps per topic
            assert c.ext.serialization_format == "cdr"
        counts = {t: c.msgcount for t, c in by_topic.items()}
    assert counts == {"/tf": 4 * ticks, "/corral/markers": ticks, "/corral/swarm": ticks} | {
        f"/corral/uav_{i}/{k}": ticks for i in IDS for k in ("pose", "odom")
    }
    assert (
        stderr.strip() == f"{out}: {14 * ticks} messages on 11 topics from {src} in {stderr.split(' in ')[-1].strip()}"
    )
    assert (out / "metadata.yaml").is_file() and list(out.glob("*.mcap"))


def test_the_bags_values_are_the_recorded_states_at_their_log_times(bag):
    src, out, _ = bag
    states = _states(src)
    scenario = load(PAPER)
    offsets = {u.id: u.offset for u in scenario.uav}
    got: dict[str, list] = {}
    with Reader(out) as reader:
        for c, t_ns, raw in reader.messages():
            got.setdefault(c.topic, []).append((t_ns, STORE.deserialize_cdr(raw, c.msgtype)))
    tf_by_time: dict[tuple[int, str], object] = {}
    for t_ns, m in got["/tf"]:
        (tr,) = m.transforms
        assert tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == t_ns
        tf_by_time[(t_ns, tr.child_frame_id)] = tr
    for i in IDS:
        poses, odoms = got[f"/corral/uav_{i}/pose"], got[f"/corral/uav_{i}/odom"]
        assert len(poses) == len(odoms) == len(states[i])
        for (t_ns, s), (pt, pose), (ot, odom) in zip(states[i], poses, odoms):
            assert pt == ot == t_ns  # the bag's timestamps are the source's log times (simulation time)
            p, q = pose.pose.position, pose.pose.orientation
            # CDR carries float64 exactly: equal, not close
            assert (pose.header.frame_id, pose.header.stamp.sec * 10**9 + pose.header.stamp.nanosec) == ("world", t_ns)
            assert (p.x, p.y, p.z) == s.pos_world_m and (q.w, q.x, q.y, q.z) == s.quat_wxyz
            tr = tf_by_time[(t_ns, f"uav_{i}")].transform
            assert (tr.translation.x, tr.translation.y, tr.translation.z) == s.pos_world_m
            assert (tr.rotation.w, tr.rotation.x, tr.rotation.y, tr.rotation.z) == s.quat_wxyz
            assert (odom.header.frame_id, odom.child_frame_id) == ("world", f"uav_{i}")
            op = odom.pose.pose.position
            assert (op.x, op.y, op.z) == s.pos_world_m
            lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
            # the body-frame velocity: corral's quaternion rotation against a matrix, to 1e-12 m/s
            assert [lin.x, lin.y, lin.z] == pytest.approx(_body(s.quat_wxyz, s.vel_world_m_s), abs=1e-12)
            assert (ang.x, ang.y, ang.z) == s.rate_body_rad_s
    last_betas = None
    for (t_ns, markers), (st, swarm) in zip(got["/corral/markers"], got["/corral/swarm"]):
        assert st == t_ns
        value = json.loads(swarm.data)
        tick_states = {i: next(s for tt, s in states[i] if tt == t_ns) for i in IDS} if t_ns % 10**9 == 0 else None
        spheres = {(m.ns, m.id): m for m in markers.markers}
        assert markers.markers[0].action == markers.markers[0].DELETEALL
        betas = {i: spheres[("beta", i)].pose.position for i in IDS}
        mean = spheres[("mean_beta", 0)].pose.position
        assert [mean.x, mean.y, mean.z] == pytest.approx(list(value["mean_beta_m"].values()), abs=1e-12)
        assert len([k for k in spheres if k[0] == "edges"]) == 4 and ("predicted_beta", 0) in spheres
        if tick_states is not None:  # once a second: beta = p - Delta of the scenario's offsets, to 1e-9 m
            for i in IDS:
                s = tick_states[i]
                delta = offset_at(offsets[i], s.t_s).value
                b = betas[i]
                assert [b.x, b.y, b.z] == pytest.approx([s.pos_world_m[k] - delta[k] for k in range(3)], abs=1e-9)
                assert value["tick"] == s.tick and value["t_s"] == s.t_s
        last_betas = betas
    spread = max(math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) for a in last_betas.values() for b in last_betas.values())
    assert spread < 1e-3  # the run ends at consensus


# -- against ROS 2 itself: Jazzy's rclpy and message packages from PyPI (corral[ros2]) ---------


def test_every_type_hash_is_the_installed_ros2_packages_own():
    for msgtype in sorted(set(topics(IDS).values())):
        assert STORE.hash_rihs01(msgtype) == installed_hash(msgtype), msgtype


def test_the_padding_is_found_from_rclpys_own_layout():
    """A PoseStamped in frame "world": 84 bytes, one gap after the frame id (it ends at 22;
    the float64s align to 8 counted after the 4-byte header). ROS 2's serializer leaves it as
    memory was; every other byte of ROS 2's own bytes is corral's."""
    from rclpy.serialization import serialize_message

    m = Ros2Model(load(PAPER))
    state = State(
        tick=7,
        t_s=0.07,
        pos_world_m=(1.0, 2.0, 3.0),
        vel_world_m_s=(0.0, 0.0, 0.0),
        quat_wxyz=(1.0, 0.0, 0.0, 0.0),
        rate_body_rad_s=(0.0, 0.0, 0.0),
    )
    ((_, pose),) = [(t, msg) for t, msg in m.state(1, state, 10**9 + 2, lambda t: t.endswith("pose"))]
    payload = bytes(m.serialize(pose, POSE))
    message, differing = round_trip(payload, POSE)
    assert len(payload) == 84 and padding(message, 84) == set(range(22, 28))
    assert payload[22:28] == bytes(6) and differing == set()
    again = serialize_message(message)
    assert again[:22] == payload[:22] and again[28:] == payload[28:]
    assert message.header.frame_id == "world" and message.pose.position.y == 2.0


def test_every_message_of_the_bag_round_trips_through_ros2s_own_serializer(bag):
    """rclpy's deserializer reads each of the bag's messages into its type (the recorded state's
    values for the poses); its serializer gives the same bytes but for CDR's padding."""
    src, out, _ = bag
    states = _states(src)
    seen: dict[str, int] = {}
    with Reader(out) as reader:
        for c, t_ns, raw in reader.messages():
            if seen.get(c.topic, 0) >= 50:  # the first 50 of each topic: every kind of message
                continue
            seen[c.topic] = seen.get(c.topic, 0) + 1
            message, differing = round_trip(raw, c.msgtype)
            assert differing == set(), (c.topic, sorted(differing)[:8])
            assert type(message).__module__.startswith(c.msgtype.split("/")[0])
            if c.msgtype == POSE:
                i = int(c.topic.split("/")[2].removeprefix("uav_"))
                s = dict(states[i])[t_ns]
                p = message.pose.position
                assert (p.x, p.y, p.z) == s.pos_world_m and message.header.frame_id == "world"
    assert set(seen) == set(topics(IDS))


def test_mcap_ros2_support_decodes_every_message_of_the_bag(bag):
    src, out, _ = bag
    states = _states(src)
    (mcap_file,) = out.glob("*.mcap")
    counts: dict[str, int] = {}
    first_pose = None
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/corral/uav_1/pose" and first_pose is None:
                first_pose = (message.log_time, decoded)
    assert sum(counts.values()) == 14 * len(states[1]) and counts["/tf"] == 4 * len(states[1])
    t_ns, pose = first_pose
    assert t_ns == states[1][0][0]
    p = pose.pose.position
    assert (p.x, p.y, p.z) == states[1][0][1].pos_world_m


def test_export_ros2_refuses_a_folder_that_is_not_a_bag_and_replaces_a_bag(bag, tmp_path):
    src, out, _ = bag
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    done = _corral("export", str(src), "--ros2", str(keep))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"corral export: error: argument --ros2: is a directory that is neither empty nor a bag: {str(keep)!r}"
    )
    assert (keep / "notes.txt").read_text() == "mine"
    again = tmp_path / "again"
    assert _corral("export", str(src), "--ros2", str(again)).returncode == 0
    (again / "stale.txt").write_text("old")
    assert _corral("export", str(src), "--ros2", str(again)).returncode == 0
    assert not (again / "stale.txt").exists() and (again / "metadata.yaml").is_file()


def test_broken_states_are_left_out_of_the_bag_and_counted(tmp_path):
    good = State(0, 0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    src = tmp_path / "broken.mcap"
    with McapRecorder(src, metadata={"scenario": PAPER.read_text(), "runner": "test", "swarm": "s"}) as rec:
        rec.write(keys.state("s", 1), encode_message(good), log_time_ns=0)
        nan = State(1, 0.01, (math.nan, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        rec.write(keys.state("s", 1), encode_message(nan), log_time_ns=10_000_000)
        rec.write(keys.state("s", 2), b"\x93not a state", log_time_ns=10_000_000)
        rec.write(keys.state("s", 1), encode_message(good), log_time_ns=20_000_000)  # a re-send of tick 0
        later = msgspec.structs.replace(good, tick=3, t_s=0.03, pos_world_m=(0.5, 0.0, 1.0))
        rec.write(keys.state("s", 1), encode_message(later), log_time_ns=30_000_000)
        rec.write(
            keys.state("s", 1), encode_message(msgspec.structs.replace(good, tick=2, t_s=0.02)), log_time_ns=40_000_000
        )
    result = export_bag(src, tmp_path / "bag")
    assert result.rejected == {"uav/1/state": {"non-finite": 1, "out-of-order": 1}, "uav/2/state": {"malformed": 1}}
    assert result.by_topic == {"/tf": 2, "/corral/uav_1/pose": 2, "/corral/uav_1/odom": 2}  # no tick had all 4
    with Reader(tmp_path / "bag") as reader:
        poses = [
            (t, STORE.deserialize_cdr(raw, c.msgtype).pose.position.x)
            for c, t, raw in reader.messages()
            if c.topic == "/corral/uav_1/pose"
        ]
    assert poses == [(0, 0.0), (30_000_000, 0.5)]


def test_a_state_builds_only_the_topics_wanted_and_is_kept_for_the_tick_all_the_same():
    model = Ros2Model(load(PAPER))
    state = State(0, 0.0, (0.5, 0.0, 1.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.2))
    only_pose = model.state(1, state, 7, lambda topic: topic == "/corral/uav_1/pose")
    assert [topic for topic, _ in only_pose] == ["/corral/uav_1/pose"]
    assert only_pose[0][1].pose.position.x == 0.5
    assert model.state(2, state, 7, lambda topic: False) == []  # nothing built ...
    assert [t for t, _ in model.state(3, state, 7)] == ["/tf", "/corral/uav_3/pose", "/corral/uav_3/odom"]
    assert model.state(4, state, 7, lambda topic: topic == "/tf")[0][1].transforms[0].child_frame_id == "uav_4"
    swarm = dict(model.tick(7))["/corral/swarm"]  # ... but UAV 2's state counts in the tick
    assert json.loads(swarm.data)["tick"] == 0


# -- live: corral up --ros2 ----------------------------------------------------------------------


def _values(message):
    """A message's fields as plain values, rclpy's class or rosbags' alike."""
    if hasattr(message, "get_fields_and_field_types"):
        names = list(message.get_fields_and_field_types())
    elif hasattr(message, "__dataclass_fields__"):  # (rosbags: its fields, not its constants)
        names = [n for n in message.__dataclass_fields__ if not n.startswith("__") and not n.isupper()]
    else:
        if isinstance(message, (list, tuple)) or type(message).__name__ in ("ndarray", "array"):
            return [_values(v) for v in message]
        return message
    return {n: _values(getattr(message, n)) for n in names}


def _difference(a, b, path=""):
    """Where two plain values first differ (for the message of a failed assertion)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in a:
            if a[k] != b.get(k):
                return _difference(a[k], b.get(k), f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b)):
            if x != y:
                return _difference(x, y, f"{path}[{k}]")
    return f"{path}: {a!r} ({type(a).__name__}) != {b!r} ({type(b).__name__})"


def _client(router: str) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([router]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _sdk_subscriber(folder, router: str, on_pose):
    """zenoh-ros2-sdk's subscriber of /corral/uav_1/pose, offline: its registry reads the
    .msg files of ``folder`` (no git), its session connects only to ``router`` on 127.0.0.1."""
    import zenoh_ros2_sdk.message_registry as registry
    from zenoh_ros2_sdk import ROS2Subscriber, ZenohSession

    for msgtype, text in MSG_FILES.items():
        path = folder / f"{msgtype}.msg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    host, port = router.removeprefix("tcp/").rsplit(":", 1)
    ZenohSession.get_instance(host, int(port))  # (the SDK's one session, made first: on our router)
    registry._registry = None
    # the definitions of PoseStamped and what it is made of, into the SDK's own (empty) type store
    assert registry.get_registry(str(folder)).load_message_type("geometry_msgs/msg/PoseStamped")
    return ROS2Subscriber(
        topic="/corral/uav_1/pose",
        msg_type="geometry_msgs/msg/PoseStamped",
        callback=on_pose,
        msg_definition=MSG_FILES["geometry_msgs/msg/PoseStamped"],
        node_name="sdk_listener",
        router_ip=host,
        router_port=int(port),
    )


@pytest.mark.process
def test_corral_up_ros2_speaks_rmw_zenohs_wire(tmp_path, monkeypatch):
    run_dir, rec = tmp_path / "run", tmp_path / "run.mcap"
    argv = [
        "up",
        str(PAPER),
        "--headless",
        "--ros2",
        "--duration",
        "600",
        "--run-dir",
        str(run_dir),
        "--record",
        str(rec),
    ]
    proc = subprocess.Popen([sys.executable, "-m", "corral", *argv], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    session = sdk = sdk_session = None
    got: dict[str, list] = {}
    sdk_poses: list = []
    t0_ns = time.time_ns()
    try:
        line = lines.get(timeout=TIMEOUT_S)
        while not line.startswith("ros2: "):
            line = lines.get(timeout=TIMEOUT_S)
        swarm = json.loads((run_dir / "run.json").read_text())["swarm"]
        router = json.loads((run_dir / "run.json").read_text())["router"]
        node = node_name(swarm)
        assert line.strip() == f"ros2: node /{node}, domain 0, 11 topics, router {router}"
        assert router.startswith("tcp/127.0.0.1:")
        session = _client(router)
        session.put(keys.config(swarm), b"\x93not a config")  # on the wire: counted and dropped by the bridge
        pose_1 = data_key(0, "/corral/uav_1/pose", POSE, STORE.hash_rihs01(POSE))
        early: list = []
        first = session.declare_subscriber(pose_1, lambda s: early.append(decode(s.attachment.to_bytes())))
        wait_for(lambda: len(early) >= 3, TIMEOUT_S, "/corral/uav_1/pose alone")
        sub = session.declare_subscriber(
            "0/**",
            lambda s: got.setdefault(str(s.key_expr), []).append(
                (s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment is not None else None)
            ),
        )
        # zenoh-ros2-sdk's own session: rmw_zenoh's session config, its listener kept on 127.0.0.1
        monkeypatch.setenv("ZENOH_CONFIG_OVERRIDE", 'listen/endpoints=["tcp/127.0.0.1:0"]')
        sdk = _sdk_subscriber(tmp_path / "msgs", router, sdk_poses.append)
        sdk_session = sdk.session_mgr
        wanted = {
            data_key(0, topic, msgtype, STORE.hash_rihs01(msgtype)): topic for topic, msgtype in topics(IDS).items()
        }
        wait_for(lambda: all(len(got.get(k, ())) >= 5 for k in wanted) and len(sdk_poses) >= 3, TIMEOUT_S, "topics")
        assert set(got) == set(wanted)  # nothing else under the domain
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=5.0) if r.ok]
        sub.undeclare()
        first.undeclare()
    finally:
        if sdk is not None:
            sdk.close()
        if sdk_session is not None:
            sdk_session.close()
        if session is not None:
            session.close()
        code = stop_up(proc, run_dir)
    assert code == 130
    log = (run_dir / "ros2-0.log").read_text()
    assert "corral ros2: rejected {}, malformed 1" in log, log
    assert "% of a core" in log
    # the graph: our node, one publisher a topic and one server a service (tests/test_ros2_edits.py),
    # in rmw_zenoh's format; the SDK's own node and subscription are there too (kind NN / MS),
    # named as it names them
    ours = [t for t in tokens if f"/{node}" in t]
    (zid,) = {t.split("/")[2] for t in ours}
    assert node_token(0, zid, 0, node) in ours
    expected = {}
    for entity_id, (topic, msgtype) in enumerate(topics(IDS).items(), start=1):
        qos = Qos(depth=100 if topic == "/tf" else 10)
        h = STORE.hash_rihs01(msgtype)
        expected[topic] = publisher_token(0, zid, 0, entity_id, node, topic, msgtype, h, qos)
    served = {
        service_token(0, zid, 0, entity_id, node, name, srvtype, h, Qos(depth=10))
        for entity_id, (name, (srvtype, h)) in enumerate(SERVICES.items(), start=len(expected) + 1)
    }
    assert set(ours) == set(expected.values()) | {node_token(0, zid, 0, node)} | served
    sdk_tokens = [t for t in tokens if "/sdk_listener" in t]
    assert {t.split("/")[5] for t in sdk_tokens} == {"NN", "MS"}
    assert any(t.split("/")[5] == "MS" and t.split("/")[9] == "%corral%uav_1%pose" for t in sdk_tokens)
    # every payload: CDR that rosbags deserialises, with rmw_zenoh's attachment
    states = _states(rec)
    by_position = {i: {s.pos_world_m: s for _, s in states[i]} for i in IDS}
    gids = set()
    for key, topic in wanted.items():
        msgtype = topics(IDS)[topic]
        attachments = [decode(a) for _, a in got[key]]
        assert all(a is not None for a in attachments)
        seqs = [a.sequence_number for a in attachments]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # one a message
        # a topic nobody watched sent nothing: its first message is the first subscriber's
        assert seqs[0] > 1 if key == pose_1 else seqs[0] == 1, (topic, seqs[0])
        assert all(t0_ns <= a.source_timestamp_ns <= time.time_ns() for a in attachments)  # the wall clock
        (gid,) = {a.source_gid for a in attachments}
        assert gid == gid_of(expected[topic])  # rmw_zenoh's: the XXH3-128 of the publisher's token
        gids.add(gid)
        for payload, _ in got[key]:
            assert payload[:4] == b"\x00\x01\x00\x00"  # the encapsulation header of little-endian CDR
            native, differing = round_trip(payload, msgtype)  # ROS 2's own serializer both ways
            assert differing == set(), (topic, sorted(differing)[:8])
            m = STORE.deserialize_cdr(payload, msgtype)
            assert _values(native) == _values(m), (topic, _difference(_values(native), _values(m)))
            if msgtype == "geometry_msgs/msg/PoseStamped":
                i = int(topic.split("/")[2].removeprefix("uav_"))
                p = m.pose.position
                s = by_position[i][(p.x, p.y, p.z)]  # exactly a state the plant sent (KeyError if not)
                q = m.pose.orientation
                assert (q.w, q.x, q.y, q.z) == s.quat_wxyz and m.header.frame_id == "world"
            elif msgtype == "tf2_msgs/msg/TFMessage":  # live: one a poll, every UAV's transform
                assert [tr.child_frame_id for tr in m.transforms] == [f"uav_{i}" for i in IDS]
                for i, tr in zip(IDS, m.transforms):
                    t, r = tr.transform.translation, tr.transform.rotation
                    assert tr.header.frame_id == "world"
                    assert (r.w, r.x, r.y, r.z) == by_position[i][(t.x, t.y, t.z)].quat_wxyz
            elif msgtype == "std_msgs/msg/String":
                value = json.loads(m.data)
                assert set(value) >= {"tick", "t_s", "config_version", "spread_m", "mean_beta_m", "margin_m"}
            elif msgtype == "visualization_msgs/msg/MarkerArray":
                assert {k.ns for k in m.markers} == {"", "box", "beta", "mean_beta", "predicted_beta", "edges"}
    assert len(gids) == len(wanted)  # one GID per publisher
    # zenoh-ros2-sdk's subscriber decoded the same poses
    for pose in sdk_poses:
        p = pose.pose.position
        assert (p.x, p.y, p.z) in by_position[1]

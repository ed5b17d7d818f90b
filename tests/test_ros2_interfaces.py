"""The interface packages ``corral ros2-interfaces`` builds (``make setup`` runs it into the
venv) are ROS 2's: ``tf2_msgs/msg/TFMessage`` and ``corral_msgs/srv/Edit`` import, carry the
type hashes a second implementation (rosbags) computes, serialize through rclpy to the bytes
rosbags writes (but the alignment padding, which rclpy leaves unset), reach another process
over Fast DDS confined to loopback (a TFMessage publisher to a subscriber; an Edit server to a
client; every UDP socket of theirs on 127.0.0.1), and the build itself: quick and untouched
when installed, rebuilt when a definition changes, an error naming what is missing (and
nothing installed) when it cannot build."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from corral.ros2.interfaces import build as builder
from corral.ros2.interfaces.compile import _diagnose
from corral.ros2.interfaces.generate import InterfaceBuildError, _module

from conftest import ROOT
from procs import TIMEOUT_S, wait_for
from ros2_env import LOOPBACK, assert_loopback_only, ros2_env, udp_sockets

TF_DOMAIN = 61  # ROS_DOMAIN_IDs of this file's tests (tests/ros2_env.py)
EDIT_DOMAIN = 62
TRANSFORMS = [  # (frame, child, stamp (sec, nanosec), translation m, rotation xyzw)
    ("world", "uav_1", (12, 345_000_000), (1.5, -2.25, 3.0), (0.0, 0.0, 0.6, 0.8)),
    ("world", "uav_22", (12, 345_000_001), (-0.125, 4.0, 0.5), (0.5, 0.5, 0.5, 0.5)),
]


def _tf_message():
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    out = []
    for frame, child, (sec, nanosec), t, q in TRANSFORMS:
        ts = TransformStamped(child_frame_id=child)
        ts.header.frame_id, ts.header.stamp.sec, ts.header.stamp.nanosec = frame, sec, nanosec
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = t
        r = ts.transform.rotation
        r.x, r.y, r.z, r.w = q
        out.append(ts)
    return TFMessage(transforms=out)


def _rosbags_tf_message(store):
    TFMessage, TransformStamped = (
        store.types["tf2_msgs/msg/TFMessage"],
        store.types["geometry_msgs/msg/TransformStamped"],
    )
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Transform, Vector3 = store.types["geometry_msgs/msg/Transform"], store.types["geometry_msgs/msg/Vector3"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    return TFMessage(
        transforms=[
            TransformStamped(
                header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame),
                child_frame_id=child,
                transform=Transform(translation=Vector3(*t), rotation=Quaternion(*q)),
            )
            for frame, child, (sec, nanosec), t, q in TRANSFORMS
        ]
    )


def _jazzy():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _register_edit(store) -> None:
    """corral_msgs/srv/Edit's request and response as rosbags types of their ROS 2 names
    (rosbags' own parser would name them ``corral_msgs/srv/msg/...``)."""
    from rosbags.typesys import get_types_from_msg

    srv = (ROOT / "corral/ros2/interfaces/corral_msgs/srv/Edit.srv").read_text()
    request, response = srv.split("---")
    for part, text in (("Edit_Request", request), ("Edit_Response", response)):
        (fields,) = get_types_from_msg(text, f"corral_msgs/msg/{part}").values()
        store.register({f"corral_msgs/srv/{part}": fields})


def _same_but_padding(ours: bytes, theirs: bytes, store, typename: str) -> list[int]:
    """``ours`` is ``theirs`` but at bytes that carry nothing: each differing byte, put into
    ``theirs``, leaves what rosbags decodes from it the same (alignment padding, which
    rclpy's Fast CDR leaves as it found it and rosbags writes as 0). Returns those offsets."""
    ours, theirs = bytes(ours), bytes(theirs)
    assert len(ours) == len(theirs)
    expected = store.deserialize_cdr(theirs, typename)
    differing = [i for i in range(len(ours)) if ours[i] != theirs[i]]
    for i in differing:
        assert theirs[i] == 0, f"byte {i}: rosbags wrote {theirs[i]}, rclpy {ours[i]}: not padding"
        patched = theirs[:i] + ours[i : i + 1] + theirs[i + 1 :]
        assert store.deserialize_cdr(patched, typename) == expected, f"byte {i} carries a value"
    return differing


def test_the_packages_import_and_name_their_types():
    from corral_msgs.srv import Edit
    from tf2_msgs.msg import TFMessage

    assert TFMessage.__module__ == "tf2_msgs.msg._tf_message"
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}
    assert Edit.Request.get_fields_and_field_types() == {"edit": "string"}
    assert Edit.Response.get_fields_and_field_types() == {
        "accepted": "boolean",
        "reason": "string",
        "config_version": "uint32",
    }
    for cls in (TFMessage, Edit.Request, Edit.Response, Edit.Event):
        type(cls).__import_type_support__()
        assert type(cls)._TYPE_SUPPORT is not None, cls


def test_tf_message_s_hash_is_ros_2_s_and_installed_with_its_description():
    installed = Path(sys.prefix) / "share" / "tf2_msgs" / "msg"
    description = json.loads((installed / "TFMessage.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    store = _jazzy()
    assert hashes["tf2_msgs/msg/TFMessage"] == store.hash_rihs01("tf2_msgs/msg/TFMessage")
    assert hashes["geometry_msgs/msg/TransformStamped"] == store.hash_rihs01("geometry_msgs/msg/TransformStamped")
    assert description["type_description_msg"]["type_description"]["type_name"] == "tf2_msgs/msg/TFMessage"
    source = ROOT / "corral/ros2/interfaces/tf2_msgs/msg/TFMessage.msg"
    assert (installed / "TFMessage.msg").read_text() == source.read_text()


def test_edit_s_request_and_response_hash_as_rosbags_hashes_them():
    store = _jazzy()
    _register_edit(store)
    description = json.loads((Path(sys.prefix) / "share/corral_msgs/srv/Edit.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    for part in ("Edit_Request", "Edit_Response"):
        assert hashes[f"corral_msgs/srv/{part}"] == store.hash_rihs01(f"corral_msgs/srv/{part}"), part
    assert {"corral_msgs/srv/Edit", "corral_msgs/srv/Edit_Event", "service_msgs/msg/ServiceEventInfo"} <= set(hashes)


def test_rclpy_serializes_a_tf_message_as_rosbags_does_but_the_padding():
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    store = _jazzy()
    message = _tf_message()
    ours = serialize_message(message)
    theirs = bytes(store.serialize_cdr(_rosbags_tf_message(store), "tf2_msgs/msg/TFMessage"))
    padding = _same_but_padding(ours, theirs, store, "tf2_msgs/msg/TFMessage")
    assert len(padding) < 16  # (a few bytes after each string: not a different layout)
    assert deserialize_message(ours, TFMessage) == message
    assert deserialize_message(theirs, TFMessage) == message  # rosbags' bytes, read by rclpy


def test_rclpy_serializes_an_edit_request_and_response_as_rosbags_does():
    from corral_msgs.srv import Edit
    from rclpy.serialization import deserialize_message, serialize_message

    store = _jazzy()
    _register_edit(store)
    request = Edit.Request(edit=json.dumps({"op": "set-weight", "from": 1, "to": 2, "weight": 0.5}))
    response = Edit.Response(accepted=False, reason="no edge 1 -> 2", config_version=4_000_000_000)
    for ours, typename, values in (
        (request, "corral_msgs/srv/Edit_Request", {"edit": request.edit}),
        (
            response,
            "corral_msgs/srv/Edit_Response",
            {"accepted": False, "reason": response.reason, "config_version": 4_000_000_000},
        ),
    ):
        theirs = bytes(store.serialize_cdr(store.types[typename](**values), typename))
        _same_but_padding(serialize_message(ours), theirs, store, typename)
        assert deserialize_message(theirs, type(ours)) == ours


class _Child:
    """A Python child process whose stdout lines are collected as they come; it ends when its
    stdin is closed (the scripts below wait on it)."""

    def __init__(self, script: str, env: dict[str, str], *args: str) -> None:
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, "-c", script, *args],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,  # (one pipe, always read: a chatty child cannot block on it)
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def line(self, prefix: str) -> str:
        """The first line starting with ``prefix``, waited for (the child failing ends the wait)."""

        def seen() -> bool:
            ended = self.proc.poll() is not None
            if ended:
                self._reader.join(TIMEOUT_S)  # (its last lines read)
            found = any(x.startswith(prefix) for x in self.lines)
            if ended and not found:
                raise AssertionError(f"the child ended ({self.proc.returncode}) first: {self.lines[-20:]}")
            return found

        wait_for(seen, TIMEOUT_S, f"a line {prefix!r}")
        return next(x for x in self.lines if x.startswith(prefix))[len(prefix) :]

    def finish(self) -> int:
        """Close its stdin (it ends) and its exit code; killed if it does not end in time."""
        try:
            self.proc.stdin.close()
            return self.proc.wait(TIMEOUT_S)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


# Both scripts end when the test closes their stdin (a thread waits on it).
_UNTIL_STDIN_CLOSES = """
import sys, threading
closed = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
"""

PUBLISHER = (
    _UNTIL_STDIN_CLOSES
    + """
import json, rclpy
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage
transforms = json.loads(sys.argv[1])
rclpy.init()
node = rclpy.create_node("corral_tf_publisher")
publisher = node.create_publisher(TFMessage, "/tf", 10)
message = TFMessage()
for frame, child, (sec, nanosec), t, q in transforms:
    ts = TransformStamped(child_frame_id=child)
    ts.header.frame_id, ts.header.stamp.sec, ts.header.stamp.nanosec = frame, sec, nanosec
    ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = t
    ts.transform.rotation.x, ts.transform.rotation.y, ts.transform.rotation.z, ts.transform.rotation.w = q
    message.transforms.append(ts)
print("publishing", flush=True)
while not closed.wait(0.05):
    publisher.publish(message)
node.destroy_node()
rclpy.shutdown()
"""
)

SUBSCRIBER = (
    _UNTIL_STDIN_CLOSES
    + """
import json, rclpy
from tf2_msgs.msg import TFMessage
rclpy.init()
node = rclpy.create_node("corral_tf_subscriber")
got = []
node.create_subscription(TFMessage, "/tf", got.append, 10)
print("subscribed", flush=True)
while not got and not closed.is_set():
    rclpy.spin_once(node, timeout_sec=0.05)
if got:
    rows = [
        [t.header.frame_id, t.child_frame_id, [t.header.stamp.sec, t.header.stamp.nanosec],
         [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
         [t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w]]
        for t in got[0].transforms
    ]
    print("received " + json.dumps(rows), flush=True)
closed.wait()
node.destroy_node()
rclpy.shutdown()
"""
)


def _as_lists(rows) -> list:
    return json.loads(json.dumps(rows))


@pytest.mark.process
def test_a_tf_message_crosses_from_one_process_to_another_over_loopback_dds(tmp_path):
    env = ros2_env(tmp_path, TF_DOMAIN)
    subscriber = _Child(SUBSCRIBER, env)
    publisher = _Child(PUBLISHER, env, json.dumps(TRANSFORMS))
    try:
        subscriber.line("subscribed")
        publisher.line("publishing")
        assert json.loads(subscriber.line("received ")) == _as_lists(TRANSFORMS)
        held = assert_loopback_only([publisher.proc.pid, subscriber.proc.pid])
        assert all(len(s) >= 2 for s in held.values()), held  # (discovery's socket and the data's, at least)
    finally:
        codes = (publisher.finish(), subscriber.finish())
    assert codes == (0, 0)


SERVER = (
    _UNTIL_STDIN_CLOSES
    + """
import json, rclpy
from corral_msgs.srv import Edit
rclpy.init()
node = rclpy.create_node("corral_edit_server")
version = [6]

def answer(request, response):
    try:
        edit = json.loads(request.edit)
    except ValueError:
        edit = None
    if isinstance(edit, dict) and edit.get("op") == "pause":
        version[0] += 1
        response.accepted, response.config_version = True, version[0]
    else:
        response.accepted, response.reason, response.config_version = False, f"not an edit: {request.edit}", version[0]
    return response

node.create_service(Edit, "/corral/edit", answer)
print("serving", flush=True)
while not closed.is_set():
    rclpy.spin_once(node, timeout_sec=0.05)
node.destroy_node()
rclpy.shutdown()
"""
)

CLIENT = (
    _UNTIL_STDIN_CLOSES
    + """
import json, rclpy
from corral_msgs.srv import Edit
rclpy.init()
node = rclpy.create_node("corral_edit_client")
client = node.create_client(Edit, "/corral/edit")
if not client.wait_for_service(timeout_sec=20.0):
    sys.exit("no /corral/edit server")
for text in ('{"op": "pause"}', "pause!"):
    future = client.call_async(Edit.Request(edit=text))
    rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
    r = future.result()
    print("answer " + json.dumps([text, r.accepted, r.reason, r.config_version]), flush=True)
closed.wait()
node.destroy_node()
rclpy.shutdown()
"""
)


@pytest.mark.process
def test_an_edit_server_answers_a_client_in_another_process_over_loopback_dds(tmp_path):
    env = ros2_env(tmp_path, EDIT_DOMAIN)
    server = _Child(SERVER, env)
    try:
        server.line("serving")
        client = _Child(CLIENT, env)
        try:
            client.line("answer ")
            wait_for(lambda: sum(x.startswith("answer ") for x in client.lines) == 2, TIMEOUT_S, "both answers")
            answers = [json.loads(x[len("answer ") :]) for x in client.lines if x.startswith("answer ")]
            assert answers == [['{"op": "pause"}', True, "", 7], ["pause!", False, "not an edit: pause!", 7]]
            assert_loopback_only([server.proc.pid, client.proc.pid])
        finally:
            assert client.finish() == 0
    finally:
        assert server.finish() == 0


@pytest.mark.process
def test_the_socket_check_sees_a_socket_off_loopback():
    """The check of the two tests above can fail: a socket bound to 0.0.0.0 is named."""
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as anywhere,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as loopback,
    ):
        anywhere.bind(("0.0.0.0", 0))
        loopback.bind((LOOPBACK, 0))
        held = udp_sockets(os.getpid())
        assert ("0.0.0.0", anywhere.getsockname()[1]) in held and (LOOPBACK, loopback.getsockname()[1]) in held
        with pytest.raises(AssertionError, match="off loopback"):
            assert_loopback_only([os.getpid()])


def _corral(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "corral", "ros2-interfaces", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.process
def test_the_command_finds_the_venv_s_packages_installed_and_touches_nothing():
    installed = builder.Prefix(Path(sys.prefix))
    files = [
        installed.lib / "libtf2_msgs__rosidl_typesupport_fastrtps_c.so",
        installed.share / "corral_msgs/srv/Edit.json",
    ]
    missing = [str(p) for p in files if not p.is_file()]
    assert missing == [], "not installed in this venv: make setup builds them (corral ros2-interfaces)"
    before = [p.stat().st_mtime_ns for p in files]
    done = _corral()
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split(":")[0] for line in lines] == ["tf2_msgs", "corral_msgs"]
    assert all("installed already, the same" in line for line in lines), lines
    assert [p.stat().st_mtime_ns for p in files] == before


@pytest.mark.process
def test_a_package_builds_into_a_prefix_once_and_again_when_its_definition_changes(tmp_path):
    source = tmp_path / "src" / "corral_msgs"
    source.mkdir(parents=True)
    (source / "srv").mkdir()
    edit = (ROOT / "corral/ros2/interfaces/corral_msgs/srv/Edit.srv").read_text()
    (source / "srv/Edit.srv").write_text(edit)
    prefix = tmp_path / "prefix"
    first = builder.build_package("corral_msgs", prefix, source=source)
    installed = builder.Prefix(prefix.resolve())
    files = builder._installed_files("corral_msgs", installed, ("srv/Edit.srv",))
    assert all(p.is_file() for p in files)
    stamps = [p.stat().st_mtime_ns for p in files]
    again = builder.build_package("corral_msgs", prefix, source=source)
    assert (first.built, again.built) == (True, False) and again.hashes == first.hashes
    assert [p.stat().st_mtime_ns for p in files] == stamps
    (source / "srv/Edit.srv").write_text(edit.replace("uint32 config_version", "uint64 config_version"))
    changed = builder.build_package("corral_msgs", prefix, source=source)
    assert changed.built and changed.hashes["corral_msgs/srv/Edit"] != first.hashes["corral_msgs/srv/Edit"]
    assert "uint64" in (installed.share / "corral_msgs/srv/Edit.srv").read_text()
    assert not list(installed.root.rglob(".*.corral-*"))  # no partial file or folder left


@pytest.mark.process
def test_without_a_compiler_the_command_names_it_and_installs_nothing(tmp_path):
    env = {**os.environ, "CC": "no-such-cc"}
    done = _corral("--prefix", str(tmp_path / "prefix"), "--force", env=env)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [
        "corral ros2-interfaces: error: no C compiler: no-such-cc is not on PATH (apt-get install gcc g++, or set CC)"
    ]
    assert [p for p in (tmp_path / "prefix").rglob("*") if p.is_file()] == []


def test_a_missing_header_library_or_generator_is_named():
    header = "x.c:3:10: fatal error: geometry_msgs/msg/detail/transform__struct.h: No such file or directory"
    assert "the header geometry_msgs/msg/detail/transform__struct.h is missing" in _diagnose("lib.so", header)
    library = "/usr/bin/ld: cannot find -lgeometry_msgs__rosidl_generator_c: No such file or directory"
    assert "the library libgeometry_msgs__rosidl_generator_c.so is missing" in _diagnose("lib.so", library)
    with pytest.raises(InterfaceBuildError, match="the rosidl generator rosidl_generator_nope is not installed"):
        _module("rosidl_generator_nope")

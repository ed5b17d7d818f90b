"""Edits from ROS 2 (corral/ros2/edits.py, corral/ros2/services.py): ``/corral/edit``
(``corral_msgs/srv/Edit``) and ``/corral/pause``, ``/corral/resume``, ``/corral/reset``
(``std_srvs/srv/Trigger``) on the bridge, in rmw_zenoh's wire.

- the type hashes are ROS 2's own: the Edit service's recomputed from the committed
  ``.srv`` with rosidl_generator_type_description (rosidl_adapter's ``.srv`` -> ``.idl``
  first, the installed service_msgs and builtin_interfaces descriptions as includes), the
  Trigger's read from std_srvs' installed type description; zenoh-ros2-sdk computes both
  the same way, independently;
- the request's edit decodes with corral's own decoder and never more loosely;
- live: zenoh-ros2-sdk's service client (an rmw_zenoh client that is not corral's, offline:
  the definitions given to it) calls the services of a realtime ``corral up --ros2``: an
  add-edge and a remove-edge accepted, a remove-edge that would leave no spanning tree
  refused with the supervisor's own reason, a malformed request refused; pause and resume
  by Trigger; the versions in the recording and the summary are those answered.

Only 127.0.0.1; no sleeps (queues and waits with timeouts).
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
from pathlib import Path

import msgspec
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk.entity import EndpointEntity, EntityKind, NodeEntity
from zenoh_ros2_sdk.keyexpr import endpoint_liveliness_keyexpr, topic_keyexpr
from zenoh_ros2_sdk.qos import QosProfile
from zenoh_ros2_sdk.utils import compute_service_type_hash  # (imports GitPython, which runs git: at collection)

from corral.codec import Rejected, json_decoder
from corral.config import Refused, apply_edit, initial_config
from corral.messages import AddEdge, Edit, EditReply, Pause, RemoveEdge, Reset, SetWeight
from corral.recording import mcap_file
from corral.ros2 import edits as ros_edits
from corral.ros2.attachment import Attachment, decode, encode
from corral.ros2.keys import Qos, data_key, node_name, service_token
from corral.ros2.services import register_types
from corral.scenario import load

from conftest import PAPER, ROOT
from procs import stop_up

SHARE = Path(sys.prefix) / "share"  # the ROS 2 wheels' share/ (type descriptions, .srv files)
SRV = ROOT / "corral" / "ros2" / "interfaces" / "corral_msgs" / "srv" / "Edit.srv"
TIMEOUT_S = 60.0
DOMAIN = 43  # (the bridge's rmw_zenoh keys; this test's own domain)


def _tool_hashes(tmp_path: Path) -> dict[str, str]:
    """The type hashes rosidl_generator_type_description writes for corral_msgs/srv/Edit."""
    from rosidl_adapter.srv import convert_srv_to_idl
    from rosidl_generator_type_description import generate_type_hash

    package = SRV.parent.parent
    convert_srv_to_idl(package, "corral_msgs", Path("srv/Edit.srv"), tmp_path / "idl" / "srv")
    args = {
        "package_name": "corral_msgs",
        "output_dir": str(tmp_path / "out"),
        "idl_tuples": [f"{tmp_path / 'idl'}:srv/Edit.idl"],
        "include_paths": [f"{p}:{SHARE / p}" for p in ("service_msgs", "builtin_interfaces")],
    }
    (tmp_path / "args.json").write_text(json.dumps(args))
    out = {}
    for path in generate_type_hash(str(tmp_path / "args.json")):
        top = json.loads(Path(path).read_text())["type_hashes"][0]
        out[top["type_name"]] = top["hash_string"]
    return out


def test_the_edit_service_hash_is_rosidls_own_from_the_committed_srv(tmp_path):
    hashes = _tool_hashes(tmp_path)
    assert hashes["corral_msgs/srv/Edit"] == ros_edits.EDIT_HASH
    sdk = compute_service_type_hash(ros_edits.EDIT_TYPE, ros_edits.EDIT_REQUEST, ros_edits.EDIT_RESPONSE)
    assert sdk == ros_edits.EDIT_HASH


def test_the_trigger_hash_is_std_srvs_installed_type_description():
    described = json.loads((SHARE / "std_srvs" / "srv" / "Trigger.json").read_text())
    (top,) = [h for h in described["type_hashes"] if h["type_name"] == ros_edits.TRIGGER_TYPE]
    assert top["hash_string"] == ros_edits.TRIGGER_HASH
    # zenoh-ros2-sdk needs the empty request's one member spelt out (it is what CDR carries)
    sdk = compute_service_type_hash(
        ros_edits.TRIGGER_TYPE, "uint8 structure_needs_at_least_one_member", ros_edits.TRIGGER_RESPONSE
    )
    assert sdk == ros_edits.TRIGGER_HASH


def _fields(text: str) -> str:
    return "".join(line + "\n" for line in (raw.split("#")[0].strip() for raw in text.splitlines()) if line)


def test_the_request_and_response_fields_are_the_srvs():
    request, response = SRV.read_text().split("---\n")
    assert _fields(request) == ros_edits.EDIT_REQUEST and _fields(response) == ros_edits.EDIT_RESPONSE
    trigger = (SHARE / "std_srvs" / "srv" / "Trigger.srv").read_text().split("---\n")
    assert _fields(trigger[0]) == ros_edits.TRIGGER_REQUEST and _fields(trigger[1]) == ros_edits.TRIGGER_RESPONSE


def test_the_service_keys_and_tokens_are_rmw_zenohs_as_zenoh_ros2_sdk_writes_them():
    h = ros_edits.EDIT_HASH
    assert data_key(0, "/corral/edit", ros_edits.EDIT_TYPE, h) == f"0/corral/edit/corral_msgs::srv::dds_::Edit_/{h}"
    assert data_key(0, "/corral/edit", ros_edits.EDIT_TYPE, h) == topic_keyexpr(
        0, "/corral/edit", "corral_msgs::srv::dds_::Edit_", h
    )
    node = NodeEntity(domain_id=3, session_id="ab12", node_id=0, node_name="corral_x", namespace="/")
    ep = EndpointEntity(
        node=node,
        entity_id=12,
        kind=EntityKind.SERVICE,
        name="/corral/edit",
        dds_type_name="corral_msgs::srv::dds_::Edit_",
        type_hash=h,
        qos=QosProfile(history_depth=10).encode(),
    )
    ours = service_token(3, "ab12", 0, 12, "corral_x", "/corral/edit", ros_edits.EDIT_TYPE, h, Qos(depth=10))
    assert ours == endpoint_liveliness_keyexpr(ep)
    assert ours == f"@ros2_lv/3/ab12/0/12/SS/%/%/corral_x/%corral%edit/corral_msgs::srv::dds_::Edit_/{h}/::,10:,:,:,,"


# -- the request's edit (pure) --------------------------------------------------------------


@pytest.mark.parametrize(
    "text, edit",
    [
        ('{"type": "add_edge", "from_id": 1, "to_id": 4, "weight": 1.0}', AddEdge(1, 4, 1.0)),
        ('{"type": "add_edge", "from_id": 1, "to_id": 4}', AddEdge(1, 4)),
        ('{"type": "remove_edge", "from_id": 1, "to_id": 2, "force": true}', RemoveEdge(1, 2, force=True)),
        ('{"type": "set_weight", "from_id": 2, "to_id": 3, "weight": 2.5}', SetWeight(2, 3, 2.5)),
        ('{"type": "pause", "paused": false}', Pause(False)),
        ('{"type": "reset"}', Reset()),
    ],
)
def test_a_request_decodes_to_the_edit_corral_edit_sends(text, edit):
    assert ros_edits.decode_edit(text) == edit
    assert json_decoder(Edit)(msgspec.json.encode(edit)) == edit  # what request_edit then sends, decoded


@pytest.mark.parametrize(
    "text, says",
    [
        ("add-edge 1 4", "the edit is not JSON (JSON is malformed"),
        ("[1, 4]", "the edit is not a JSON object (got list), e.g. {"),
        ('{"from_id": 1, "to_id": 4}', 'no "type": one of add_edge, remove_edge, set_weight'),
        ('{"type": "add-edge", "from_id": 1, "to_id": 4}', "unknown type 'add-edge': one of add_edge,"),
        ('{"type": "add_edge", "from": 1, "to_id": 4}', "add_edge has no field 'from' (its fields: from_id, to_id,"),
        ('{"type": "add_edge", "from_id": 1, "to_id": 4, "wieght": 2}', "add_edge has no field 'wieght'"),
        ('{"type": "add_edge", "from_id": "1", "to_id": 4}', "bad add_edge: Expected `int`, got `str`"),
        ('{"type": "remove_edge", "from_id": 1}', "bad remove_edge: Object missing required field `to_id`"),
        ("x" * (ros_edits.MAX_EDIT_CHARS + 1), f"the edit is {ros_edits.MAX_EDIT_CHARS + 1} characters, at most"),
        ('{"type": []}', "unknown type []: one of add_edge,"),
        ('{"type": {"a": 1}}', 'unknown type {"a":1}: one of add_edge,'),
        ('{"type": 3}', "unknown type 3: one of add_edge,"),
        ("[" * 1000, "the edit nests too deep"),
        ('{"type": "set_edges", "edges": ' + "[" * 1000, "the edit nests too deep"),
    ],
    ids=["not-json", "array", "no-type", "unknown-type", "unknown-field", "misspelt-field", "wrong-type", "missing",
         "too-long", "type-array", "type-object", "type-number", "deep", "deep-edges"],
)  # fmt: skip
def test_a_bad_request_is_refused_in_one_line_naming_what_is_wrong(text, says):
    got = ros_edits.decode_edit(text)
    assert isinstance(got, Rejected) and got.reason.startswith(says), got
    assert "\n" not in got.reason


@pytest.mark.parametrize(
    "text",
    [
        '{"type": "add_edge", "from_id": 1, "to_id": 4}',
        '{"type": "add_edge", "from_id": 1.5, "to_id": 4}',
        '{"type": "set_offset", "offsets": {"1": null}}',
        '{"type": "set_offset", "offsets": {"1": {"kind": "constant", "value": [1, 2]}}}',
        '{"type": "set_edges", "edges": [[1, 2, 1.0]]}',
        '{"type": "set_faults", "faults": []}',
        '{"type": "lie", "adversary": {"id": 1}}',
        '{"type": "honest", "uav_id": 2}',
        '{"type": "pause", "paused": 1}',
        '{"type": "reset", "transition_s": "2"}',
    ],
    ids=["add", "float-id", "offset-none", "offset-short", "set-edges", "faults", "lie", "honest", "pause-int",
         "reset"],
)  # fmt: skip
def test_nothing_decodes_that_the_supervisors_own_decoder_refuses(text):
    ours, supervisors = ros_edits.decode_edit(text), json_decoder(Edit)(text.encode())
    if not isinstance(ours, Rejected):
        assert ours == supervisors


def test_a_reply_maps_to_the_response_and_no_reply_is_refused_with_the_version_known():
    assert ros_edits.answer(EditReply(True, "version 3", 3), 2, 5.0) == (True, "version 3", 3)
    assert ros_edits.answer(EditReply(False, "no edge 1 -> 3", 2), 2, 5.0) == (False, "no edge 1 -> 3", 2)
    assert ros_edits.answer(None, 7, 5.0) == (False, "the supervisor did not answer within 5 s", 7)
    assert ros_edits.answer(EditReply(True, "big", 1 << 40), 0, 5.0)[2] == ros_edits.UINT32_MAX  # (uint32)
    accepted, reason, _ = ros_edits.refused(ros_edits.NO_GRANT, 0)
    assert not accepted and "--ros2-edits" in reason and "\n" not in reason


def test_the_responses_cdr_is_what_rosbags_reads_back():
    store = get_typestore(Stores.ROS2_JAZZY)
    names = register_types(store)
    request, response = names[ros_edits.EDIT_TYPE]
    payload = store.serialize_cdr(store.types[response](accepted=True, reason="version 1", config_version=1), response)
    back = store.deserialize_cdr(payload, response)
    assert (back.accepted, back.reason, back.config_version) == (True, "version 1", 1)
    trigger_request, _ = names[ros_edits.TRIGGER_TYPE]
    assert bytes(store.serialize_cdr(store.types[trigger_request](), trigger_request)) == b"\x00\x01\x00\x00\x00"


# -- live: zenoh-ros2-sdk's client against corral up --ros2 ---------------------------------------


def _sdk_clients(folder: Path, router: str) -> dict:
    """zenoh-ros2-sdk's service clients of the four services, offline (the definitions given,
    its registry on an empty folder: no git), its one session on ``router``."""
    import zenoh_ros2_sdk.message_registry as registry
    from zenoh_ros2_sdk import ZenohSession
    from zenoh_ros2_sdk.service_client import ROS2ServiceClient

    host, port = router.removeprefix("tcp/").rsplit(":", 1)
    folder.mkdir(parents=True, exist_ok=True)
    ZenohSession.get_instance(host, int(port))
    registry._registry = None
    registry.get_registry(str(folder))
    common = {"domain_id": DOMAIN, "router_ip": host, "router_port": int(port), "timeout": 20.0}
    out = {
        ros_edits.EDIT_SERVICE: ROS2ServiceClient(
            ros_edits.EDIT_SERVICE,
            ros_edits.EDIT_TYPE,
            request_definition=ros_edits.EDIT_REQUEST,
            response_definition=ros_edits.EDIT_RESPONSE,
            node_name="sdk_editor",
            **common,
        )
    }
    for name in ros_edits.TRIGGERS:
        out[name] = ROS2ServiceClient(
            name,
            ros_edits.TRIGGER_TYPE,
            request_definition="uint8 structure_needs_at_least_one_member",
            response_definition=ros_edits.TRIGGER_RESPONSE,
            node_name="sdk_trigger" + name.replace("/", "_"),
            **common,
        )
    return out


def _expected_refusal(edits: list) -> str:
    """The supervisor's reason for the last of ``edits``, from corral.config itself."""
    scenario = load(PAPER)
    config = initial_config(scenario)
    for edit in edits[:-1]:
        config = apply_edit(config, edit, scenario=scenario, positions_m={}, t_s=0.0)
    with pytest.raises(Refused) as refused:
        apply_edit(config, edits[-1], scenario=scenario, positions_m={}, t_s=0.0)
    return str(refused.value)


def _raw_call(session: zenoh.Session, key: str, payload: bytes, attachment: bytes | None):
    """One query as an rmw_zenoh client sends it; (payload, attachment) of the one reply."""
    replies = list(session.get(key, payload=payload, attachment=attachment, timeout=20.0))
    (reply,) = replies
    assert reply.ok is not None, reply.err
    return reply.ok.payload.to_bytes(), reply.ok.attachment.to_bytes(), str(reply.ok.key_expr)


@pytest.mark.process
def test_zenoh_ros2_sdk_edits_a_live_run_through_the_bridge(tmp_path, monkeypatch):
    run_dir, rec, summary = tmp_path / "run", tmp_path / "run.mcap", tmp_path / "summary.json"
    argv = ["up", str(PAPER), "--headless", "--clock", "realtime", "--duration", "20", "--ros2", str(DOMAIN)]
    argv += ["--run-dir", str(run_dir), "--record", str(rec), "--summary", str(summary)]
    proc = subprocess.Popen([sys.executable, "-m", "corral", *argv], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    clients: dict = {}
    session = None
    answers: dict[str, tuple] = {}
    add, remove, breaking = AddEdge(1, 4), RemoveEdge(1, 2), RemoveEdge(3, 4)
    try:
        line = lines.get(timeout=TIMEOUT_S)
        while not line.startswith("ros2: "):
            line = lines.get(timeout=TIMEOUT_S)
        info = json.loads((run_dir / "run.json").read_text())
        monkeypatch.setenv("ZENOH_CONFIG_OVERRIDE", 'listen/endpoints=["tcp/127.0.0.1:0"]')
        clients = _sdk_clients(tmp_path / "msgs", info["router"])
        edit = clients[ros_edits.EDIT_SERVICE]
        for name, e in (("add", add), ("remove", remove), ("breaking", breaking)):
            r = edit.call(edit=msgspec.json.encode(e).decode())
            answers[name] = (r.accepted, r.reason, r.config_version)
        r = edit.call(edit='{"type": "add_edge", "from": 1, "to": 4}')
        answers["malformed"] = (r.accepted, r.reason, r.config_version)
        for name in ("/corral/pause", "/corral/resume"):
            r = clients[name].call(structure_needs_at_least_one_member=0)
            answers[name] = (r.success, r.message)
        # a bare Zenoh query as rmw_zenoh sends one: the reply carries our sequence number and GID
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([info["router"]]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        session = zenoh.open(conf)
        key = data_key(DOMAIN, "/corral/edit", ros_edits.EDIT_TYPE, ros_edits.EDIT_HASH)
        store = get_typestore(Stores.ROS2_JAZZY)
        request_type, response_type = register_types(store)[ros_edits.EDIT_TYPE]
        payload = bytes(store.serialize_cdr(store.types[request_type](edit='{"type": "reset"}x'), request_type))
        gid = bytes(range(16))
        raw, raw_attachment, raw_key = _raw_call(session, key, payload, encode(Attachment(77, 1, gid)))
        no_attachment, _, _ = _raw_call(session, key, payload, None)
        garbage, _, _ = _raw_call(session, key, b"\x00\x01", encode(Attachment(78, 1, gid)))
        tokens = [str(t.ok.key_expr) for t in session.liveliness().get(f"@ros2_lv/{DOMAIN}/**", timeout=5.0) if t.ok]
        code, _ = proc.wait(TIMEOUT_S), None
    finally:
        for c in clients.values():
            c.close()
        if clients:
            next(iter(clients.values())).session_mgr.close()
        if session is not None:
            session.close()
        if proc.poll() is None:
            stop_up(proc, run_dir)
    assert code == 0
    assert answers["add"] == (True, "version 1", 1)
    assert answers["remove"] == (True, "version 2", 2)
    assert answers["breaking"] == (False, _expected_refusal([add, remove, breaking]), 2)
    unknown = "add_edge has no field 'from' (its fields: from_id, to_id, weight, force)"
    assert answers["malformed"] == (False, unknown, 2)
    assert answers["/corral/pause"] == (True, "paused") and answers["/corral/resume"] == (True, "resumed")
    # the bare query's reply: rmw_zenoh's attachment, our sequence number and GID, the service's key
    back = decode(raw_attachment)
    assert back is not None and back.sequence_number == 77 and back.source_gid == gid and raw_key == key
    for p in (raw, no_attachment, garbage):
        m = store.deserialize_cdr(p, response_type)
        assert not m.accepted and m.config_version == 2, m
    assert store.deserialize_cdr(raw, response_type).reason.startswith("the edit is not JSON")
    assert "no rmw_zenoh attachment" in store.deserialize_cdr(no_attachment, response_type).reason
    assert "not a CDR corral_msgs/srv/Edit request" in store.deserialize_cdr(garbage, response_type).reason
    # the versions of the run: the recording's configurations and the summary's
    configs = [r.message for r in mcap_file.read(rec) if r.kind == "config"]
    assert sorted({c.version for c in configs}) == [1, 2]  # (version 0, the scenario's, is never put)
    edges = {c.version: {(e.from_id, e.to_id) for e in c.edges} for c in configs}
    assert edges[1] == {(1, 2), (2, 3), (3, 4), (4, 1), (1, 4)} and edges[2] == edges[1] - {(1, 2)}
    assert json.loads(summary.read_text())["config_version"] == 2
    # the graph: one SS token per service, after the 11 publishers' entity ids
    node = node_name(info["swarm"])
    ours = {t for t in tokens if f"/{node}/" in t and t.split("/")[5] == "SS"}
    (zid,) = {t.split("/")[2] for t in ours}
    want = set()
    for entity_id, (name, (srvtype, h)) in enumerate(ros_edits.SERVICES.items(), start=12):
        want.add(service_token(DOMAIN, zid, 0, entity_id, node, name, srvtype, h, Qos(depth=10)))
    assert ours == want
    log = (run_dir / "ros2-0.log").read_text()
    assert "corral ros2: services: 9 requests, 4 malformed, 0 busy" in log, log

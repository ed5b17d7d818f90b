"""The ROS 2 bridge under ``--secure`` (docs/security.md): its own user ``ros2-0`` and the
ROS 2 machines' ``ros2-node-0`` in the generated ACL, on a real router with it, and a real
``corral up --secure --ros2`` edited by zenoh-ros2-sdk's service client logged in as
``ros2-node-0``: with ``--ros2-edits`` the edit is accepted, without it refused with the
reason that says how to grant it (and the router itself drops the bridge's user's
``config/edit`` queries). Only 127.0.0.1; no sleeps.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading

import pytest
import zenoh
from zenoh_ros2_sdk.service_client import ROS2ServiceClient  # (imports GitPython, which runs git: at collection)

from corral import keys
from corral.acl import Ros2Access, access_control, allows, principals
from corral.net.secure import ACL_FILE, USERS_FILE, credential_path
from corral.net.session import client_config, free_port
from corral.ros2 import edits as ros_edits

from conftest import PAPER, ROOT, TOPOLOGIES, process_fixture
from procs import TIMEOUT_S, stop_up

SWARM = "sec-ros2"
IDS = [1, 2, 3, 4]
DOMAIN = 5
LOOP_KEYS = [
    *(keys.cmd(SWARM, i) for i in IDS),
    *(keys.share(SWARM, i) for i in IDS),
    *(keys.state(SWARM, i) for i in IDS),
    keys.config(SWARM),
    keys.run_control(SWARM),
    keys.plant_end(SWARM),
]


@pytest.mark.parametrize("edits", [True, False], ids=["edits", "no-edits"])
def test_the_bridge_reads_serves_its_domain_and_edits_only_when_granted(edits):
    acl = access_control(SWARM, IDS, Ros2Access(DOMAIN, edits=edits))
    me = "ros2-0"
    for key in LOOP_KEYS:
        assert not allows(acl, me, "put", "ingress", key), key
        assert not allows(acl, "ros2-node-0", "put", "ingress", key), key
    assert allows(acl, me, "declare_subscriber", "ingress", keys.config(SWARM))
    assert not allows(acl, me, "declare_subscriber", "ingress", keys.state(SWARM, 1))
    for key in (keys.config(SWARM), keys.plant_states(SWARM)):
        assert allows(acl, me, "query", "ingress", key)
    assert allows(acl, me, "query", "ingress", keys.edit(SWARM)) == edits
    for key in (keys.edit(SWARM), keys.config(SWARM)):
        assert not allows(acl, me, "declare_queryable", "ingress", key)
        assert not allows(acl, me, "reply", "ingress", key)
    assert not allows(acl, me, "query", "ingress", keys.process_fault(SWARM))
    edit_key = f"{DOMAIN}/corral/edit/corral_msgs::srv::dds_::Edit_/{ros_edits.EDIT_HASH}"
    assert allows(acl, me, "put", "ingress", f"{DOMAIN}/corral/uav_1/pose/geometry_msgs::msg::dds_::PoseStamped_/h")
    assert allows(acl, me, "put", "ingress", f"{DOMAIN}/tf/tf2_msgs::msg::dds_::TFMessage_/h")
    assert not allows(acl, me, "put", "ingress", "6/tf/tf2_msgs::msg::dds_::TFMessage_/h")  # not another domain's
    assert allows(acl, me, "declare_queryable", "ingress", edit_key) and allows(acl, me, "reply", "ingress", edit_key)
    assert allows(acl, me, "liveliness_token", "ingress", f"@ros2_lv/{DOMAIN}/z/0/0/NN/%/%/corral_x")
    assert allows(acl, me, "liveliness_token", "ingress", keys.alive(SWARM, "ros2", 0))
    assert not allows(acl, me, "liveliness_token", "ingress", keys.alive(SWARM, "plant", 0))
    # the ROS 2 machines: anything in the domain's keyspace, nothing of the swarm's
    node = "ros2-node-0"
    for message in ("put", "declare_subscriber", "query", "declare_queryable", "reply"):
        assert allows(acl, node, message, "ingress", edit_key) and allows(acl, node, message, "egress", edit_key)
    for message in ("query", "declare_subscriber", "declare_queryable", "liveliness_token"):
        for key in (keys.edit(SWARM), keys.config(SWARM), keys.state(SWARM, 1), keys.alive(SWARM, "agent", 1)):
            assert not allows(acl, node, message, "ingress", key)
            assert not allows(acl, node, message, "egress", key)


def test_without_a_bridge_the_acl_has_no_ros2_users():
    plain = access_control(SWARM, IDS)
    assert ("ros2", "0") not in principals(IDS) and plain == access_control(SWARM, IDS, None)
    assert {s["id"] for s in plain["subjects"]} == {
        "supervisor-0",
        "plant-0",
        "recorder-0",
        "dashboard-0",
        "edit-0",
    } | {f"agent-{i}" for i in IDS}
    assert not allows(plain, "ros2-0", "query", "ingress", keys.config(SWARM))


@pytest.fixture(scope="module")
@process_fixture
def ros2_router(tmp_path_factory):
    """A router with the users and ACL ``corral credentials --ros2 DOMAIN --ros2-edits`` writes."""
    from test_secure import stop

    d = tmp_path_factory.mktemp("secure-ros2")
    argv = ["credentials", str(PAPER), "--swarm", SWARM, "--out", str(d), "--ros2", str(DOMAIN), "--ros2-edits"]
    done = subprocess.run([sys.executable, "-m", "corral", *argv], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "corral", "router", "--swarm", SWARM, "--listen", endpoint]
        + ["--users", str(d / USERS_FILE), "--acl", str(d / ACL_FILE)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line: list[str] = []
    ready = threading.Event()
    threading.Thread(target=lambda: (line.append(proc.stdout.readline()), ready.set()), daemon=True).start()
    assert ready.wait(TIMEOUT_S) and line[0].startswith("corral router listening")
    yield endpoint, d
    stop(proc)


@pytest.mark.process
@pytest.mark.parametrize("user", ["ros2", "ros2-node"])
def test_the_ros2_users_puts_reach_the_domain_and_never_the_loops_keys(ros2_router, user):
    endpoint, d = ros2_router
    got: list[str] = []
    sentinel = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        got.append(str(sample.key_expr))
        if str(sample.key_expr).startswith(f"{DOMAIN}/"):
            sentinel.set()

    def login(role: str) -> zenoh.Session:
        return zenoh.open(client_config(endpoint, credentials=credential_path(d, role, 0)))

    with login("recorder") as recorder, login("ros2-node") as other, login(user) as me:
        recorder.declare_subscriber(keys.everything(SWARM), on_sample)  # (it receives every put of the swarm)
        other.declare_subscriber(f"{DOMAIN}/**", on_sample)
        forged = [me.declare_publisher(key) for key in LOOP_KEYS]
        allowed = me.declare_publisher(f"{DOMAIN}/corral/swarm/std_msgs::msg::dds_::String_/h")
        for _ in range(100):  # the subscriptions reach this side asynchronously
            for p in forged:
                p.put(b"forged")  # denied at the router, always sent before the allowed one
            allowed.put(b"ok")
            if sentinel.wait(0.1):
                break
    assert sentinel.is_set() and set(got) == {f"{DOMAIN}/corral/swarm/std_msgs::msg::dds_::String_/h"}


@pytest.mark.process
def test_only_the_bridge_with_edits_reaches_the_supervisors_edit_queryable(ros2_router):
    endpoint, d = ros2_router

    def login(role: str) -> zenoh.Session:
        return zenoh.open(client_config(endpoint, credentials=credential_path(d, role, 0)))

    with login("supervisor") as sup, login("ros2") as bridge, login("ros2-node") as node:
        sup.declare_queryable(keys.edit(SWARM), lambda q: q.reply(keys.edit(SWARM), b"ok"))
        replies: list[bytes] = []
        for _ in range(100):  # (the queryable reaches the router asynchronously)
            replies = [r.ok.payload.to_bytes() for r in bridge.get(keys.edit(SWARM), timeout=0.5) if r.ok is not None]
            if replies:
                break
        assert replies == [b"ok"]
        assert [r for r in node.get(keys.edit(SWARM), timeout=1.0) if r.ok is not None] == []


# -- live: corral up --secure --ros2 [--ros2-edits] ------------------------------------------------


def _sdk_edit_client(router: str, credentials, folder, monkeypatch, domain: int) -> ROS2ServiceClient:
    """zenoh-ros2-sdk's /corral/edit client, its session logged in as ros2-node-0."""
    import zenoh_ros2_sdk.message_registry as registry
    from zenoh_ros2_sdk import ZenohSession

    login = json.loads(credentials.read_text())
    monkeypatch.setenv(
        "ZENOH_CONFIG_OVERRIDE",
        'listen/endpoints=["tcp/127.0.0.1:0"];'
        f"transport/auth/usrpwd/user={json.dumps(login['user'])};"
        f"transport/auth/usrpwd/password={json.dumps(login['password'])}",
    )
    host, port = router.removeprefix("tcp/").rsplit(":", 1)
    folder.mkdir(parents=True, exist_ok=True)
    ZenohSession.get_instance(host, int(port))
    registry._registry = None
    registry.get_registry(str(folder))
    return ROS2ServiceClient(
        ros_edits.EDIT_SERVICE,
        ros_edits.EDIT_TYPE,
        request_definition=ros_edits.EDIT_REQUEST,
        response_definition=ros_edits.EDIT_RESPONSE,
        node_name="sdk_secure_editor",
        domain_id=domain,
        router_ip=host,
        router_port=int(port),
        timeout=20.0,
    )


@pytest.mark.process
@pytest.mark.parametrize("grant", [True, False], ids=["ros2-edits", "no-grant"])
def test_corral_up_secure_ros2_edits_only_with_the_grant(tmp_path, monkeypatch, grant):
    domain = 51 if grant else 52
    run_dir = tmp_path / "run"
    argv = ["up", str(TOPOLOGIES / "paper-sim.toml"), "--headless", "--secure", "--ros2", str(domain)]
    argv += ["--clock", "realtime", "--duration", "600", "--run-dir", str(run_dir), *(["--ros2-edits"] * grant)]
    proc = subprocess.Popen([sys.executable, "-m", "corral", *argv], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    client = None
    try:
        line = lines.get(timeout=TIMEOUT_S)
        while not line.startswith("ros2: "):
            line = lines.get(timeout=TIMEOUT_S)
        info = json.loads((run_dir / "run.json").read_text())
        assert info["secure"] and line.startswith("ros2: node /")
        creds = credential_path(run_dir, "ros2-node", 0)
        client = _sdk_edit_client(info["router"], creds, tmp_path / "msgs", monkeypatch, domain)
        reply = client.call(edit='{"type": "add_edge", "from_id": 1, "to_id": 4}')
        answered = (reply.accepted, reply.reason, reply.config_version)
        # the router's own word: the bridge's user queries config/edit only with the grant
        with zenoh.open(client_config(info["router"], credentials=credential_path(run_dir, "ros2", 0))) as bridge:
            direct = [r.ok is not None for r in bridge.get(keys.edit(info["swarm"]), payload=b"{}", timeout=2.0)]
    finally:
        if client is not None:
            client.close()
            client.session_mgr.close()
        code = stop_up(proc, run_dir)
    assert code == 130
    if grant:
        assert answered == (True, "version 1", 1) and direct == [True]
    else:
        assert answered == (False, ros_edits.NO_GRANT, 0) and direct == []
        assert "--ros2-edits" in ros_edits.NO_GRANT

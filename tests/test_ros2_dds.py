"""ROS 2 over DDS: ``corral up --ros2 DOMAIN --ros2-rmw dds`` (:mod:`corral.ros2.dds`), a native
rclpy node on Fast DDS, held against ROS 2's own client library in another process.

A realtime ``corral up`` of paper-sim (20 s) and a stock rclpy subscriber
(``tests/ros2_listener.py``) in its own process, both with DDS confined to loopback
(``tests/ros2_env.py``) in a ROS domain of the test's own: the subscriber matches the node's
publishers, sees the node and its publishers' QoS in the graph, and receives poses, odometry,
markers, the swarm's JSON and (when ``tf2_msgs`` is installed) ``/tf``; the last poses are the
run's final positions (its summary). A second run, seen in the graph but subscribed to by
nobody, asks the plant nothing. The hook (:class:`corral.ros2.dds.Ros2DdsNode`) and the
publishers' own QoS are checked in this process on a real rclpy context, and ``--rmw dds``
without rclpy is one line and exit 2.

Only 127.0.0.1; no sleeps (every wait is on a line, a queue or a process, with a timeout).
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time

import pytest

from corral.recording import mcap_file
from corral.ros2.keys import node_name
from corral.ros2.model import topics

from conftest import PAPER, ROOT
from procs import wait_for
from ros2_env import assert_loopback_only, dds_sockets, domain_ports, loopback_env

IDS = (1, 2, 3, 4)
TIMEOUT_S = 60.0
RUN_S = 20
LISTENER = ROOT / "tests" / "ros2_listener.py"
EXTRA = "pip install 'corral[ros2]'"


def _tf2_msgs() -> bool:
    """tf2_msgs imports: make setup builds it (corral ros2-interfaces); the tests need it."""
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


def _lines(stream) -> queue.Queue:
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in stream], daemon=True).start()
    return lines


def _line_starting(lines: queue.Queue, prefix: str) -> str:
    line = lines.get(timeout=TIMEOUT_S)
    while not line.startswith(prefix):
        line = lines.get(timeout=TIMEOUT_S)
    return line.strip()


class DdsRun:
    """A realtime ``corral up --ros2 DOMAIN --ros2-rmw dds`` of paper-sim and a
    ``ros2_listener.py`` of its node (``listener_args``), both confined to loopback; their
    outcome once both have ended."""

    def __init__(self, tmp_path, domain: int, duration_s: int, listener_args: list[str]) -> None:
        self.domain, self.env = domain, loopback_env(tmp_path / "dds", domain)
        self.run_dir, self.summary_path = tmp_path / "run", tmp_path / "summary.json"
        argv = [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--clock", "realtime"]
        argv += ["--duration", str(duration_s), "--ros2", str(domain), "--ros2-rmw", "dds"]
        argv += ["--run-dir", str(self.run_dir), "--summary", str(self.summary_path)]
        self.up = subprocess.Popen(argv, cwd=ROOT, env=self.env, stderr=subprocess.PIPE, text=True)
        self.listener = None
        try:
            self.line = _line_starting(_lines(self.up.stderr), "ros2: ")
            run = json.loads((self.run_dir / "run.json").read_text())
            self.swarm = run["swarm"]
            self.ros2_pid = next(p["pid"] for p in run["processes"] if p["role"] == "ros2")
            self.node = node_name(self.swarm)
            argv = [sys.executable, str(LISTENER), "--node", self.node, "--uav", *map(str, IDS), *listener_args]
            self.listener = subprocess.Popen(argv, cwd=ROOT, env=self.env, stdout=subprocess.PIPE, text=True)
            self.out = _lines(self.listener.stdout)
            assert self.out.get(timeout=TIMEOUT_S).strip() == "matched"  # before the run ends
            self.sockets = dds_sockets(self.ros2_pid, domain)  # (the node is up: its sockets are bound)
            assert_loopback_only([self.ros2_pid, self.listener.pid])  # every UDP socket of both
        except BaseException:
            self.kill()
            raise

    def finish(self) -> tuple[dict, dict]:
        """The listener's report and the run's summary, once both ended (exit 0)."""
        try:
            assert self.up.wait(RUN_S + TIMEOUT_S) == 0
            assert self.listener.wait(TIMEOUT_S) == 0
        finally:
            self.kill()
        report = json.loads(self.out.get(timeout=TIMEOUT_S))
        return report, json.loads(self.summary_path.read_text())

    def kill(self) -> None:
        for proc in (self.listener, self.up):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(TIMEOUT_S)


def _confined(run: DdsRun) -> None:
    """The node's sockets in its domain's ports are on loopback: the Fast DDS profile took."""
    assert run.sockets, f"no socket of pid {run.ros2_pid} in {domain_ports(run.domain)}"
    assert {address for address, _ in run.sockets} == {"127.0.0.1"}, run.sockets


@pytest.mark.process
def test_corral_up_ros2_dds_is_a_ros2_node_a_stock_subscriber_receives(tmp_path):
    t0_s = time.time()
    run = DdsRun(tmp_path, 41, RUN_S, [])
    report, summary = run.finish()
    tf = _tf2_msgs()
    assert tf, "tf2_msgs is not installed: corral ros2-interfaces builds it (make setup runs it)"
    n_topics = len(topics(IDS)) - (0 if tf else 1)
    expected = f"ros2: node /{run.node}, domain 41, {n_topics} topics, rmw_fastrtps_cpp"
    assert run.line == (
        expected if tf else f"{expected} (no /tf: tf2_msgs is not installed; corral ros2-interfaces builds it)"
    )
    _confined(run)
    assert report["tf2_msgs"] is tf
    graph = report["graph"]
    assert f"/{run.node}" in graph["nodes"] and "/corral_test_listener" in graph["nodes"]
    for topic, msgtype in topics(IDS).items():
        if topic == "/tf" and not tf:
            assert topic not in graph["types"]
            continue
        assert graph["types"][topic] == [msgtype]
    # each publisher's QoS as DDS discovery reports it: reliable, volatile (the history and its
    # depth are not in RTPS discovery data: rmw_fastrtps reports them UNKNOWN, 0)
    for topic, publishers in graph["qos"].items():
        assert [p["node"] for p in publishers] == [f"/{run.node}"], topic
        (p,) = publishers
        assert (p["reliability"], p["durability"], p["history"], p["depth"]) == ("RELIABLE", "VOLATILE", "UNKNOWN", 0)
    counts, last = report["counts"], report["last"]
    assert all(counts[f"/corral/uav_{i}/pose"] >= 10 for i in IDS), counts
    assert counts["/corral/uav_1/odom"] >= 10 and counts["/corral/markers"] >= 5 and counts["/corral/swarm"] >= 10
    finals = {int(uid): u["final_position_m"] for uid, u in summary["uav"].items()}
    for i in IDS:
        pose = last[f"/corral/uav_{i}/pose"]
        assert pose["frame_id"] == "world"
        assert t0_s - 1 <= pose["stamp_s"] <= time.time()  # stamped with the wall clock, live
        assert max(abs(a - b) for a, b in zip(pose["position"], finals[i])) <= 0.01, (i, pose, finals[i])
    odom = last["/corral/uav_1/odom"]
    assert (odom["frame_id"], odom["child_frame_id"]) == ("world", "uav_1")
    assert odom["position"] == last["/corral/uav_1/pose"]["position"]  # the same poll's state
    assert set(last["/corral/markers"]["namespaces"]) == {"", "box", "beta", "mean_beta", "predicted_beta", "edges"}
    assert set(last["/corral/swarm"]["keys"]) == {
        "tick",
        "t_s",
        "config_version",
        "spread_m",
        "mean_beta_m",
        "margin_m",
    }
    assert counts["/tf"] >= 10
    assert last["/tf"]["parents"] == ["world"] * 4 and last["/tf"]["children"] == [f"uav_{i}" for i in IDS]
    for i in IDS:
        got = last["/tf"]["positions"][f"uav_{i}"]
        assert max(abs(a - b) for a, b in zip(got, finals[i])) <= 0.01
    # each message the answer to one plant/states query, asked only while watched
    assert summary["processes"]["plant"]["states_queries"] >= counts["/corral/uav_1/pose"]
    log = (run.run_dir / "ros2-0.log").read_text()
    assert "% of a core" in log and "rejected" not in log, log


@pytest.mark.process
def test_the_dds_node_in_the_graph_but_unwatched_asks_the_plant_nothing(tmp_path):
    """The listener sees the node and its topics (DDS discovery has run both ways) and
    subscribes to none: the node asks nothing over the run."""
    run = DdsRun(tmp_path, 42, 6, ["--graph-only"])
    report, summary = run.finish()
    _confined(run)
    assert f"/{run.node}" in report["graph"]["nodes"]
    assert "/corral/uav_1/pose" in report["graph"]["types"]
    assert report["counts"] == {topic: 0 for topic in report["counts"]}
    assert summary["processes"]["plant"]["states_queries"] == 0
    assert "% of a core" in (run.run_dir / "ros2-0.log").read_text()


@pytest.mark.process
def test_the_node_offers_its_hook_and_the_documented_qos(tmp_path, monkeypatch):
    """On a real rclpy context in this process (DDS on loopback, domain 43): the node's
    publishers' own QoS (the depth DDS discovery does not carry), one a topic; an ``attach``
    function adds a service to the live node, and what it returns runs at close."""
    import zenoh
    from std_srvs.srv import Trigger

    from corral.ros2.dds import open_node
    from corral.ros2.poll import Poller
    from corral.scenario import load

    for key, value in loopback_env(tmp_path / "dds", 43).items():
        monkeypatch.setenv(key, value)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    closed = []

    def attach(dds):
        dds.node.create_service(Trigger, "/corral/test_trigger", lambda req, res: res)
        assert dds.session is session and dds.swarm == "dds-hook-test"
        return lambda: closed.append(dds.node.get_name())

    with zenoh.open(conf) as session:
        dds = open_node(session, Poller(session, "dds-hook-test", load(PAPER)), 43, [attach])
        try:
            assert dds.node.get_fully_qualified_name() == "/corral_dds_hook_test"
            assert dds.context.get_domain_id() == 43
            assert set(dds.topics) == set(topics(IDS)) - (set() if _tf2_msgs() else {"/tf"})
            for topic, publisher in dds.publishers.items():
                q = publisher.qos_profile
                assert (q.reliability.name, q.durability.name, q.history.name) == ("RELIABLE", "VOLATILE", "KEEP_LAST")
                assert q.depth == (100 if topic == "/tf" else 10)
                assert not dds.watched(topic)
            wait_for(
                lambda: ("/corral/test_trigger", ["std_srvs/srv/Trigger"]) in dds.node.get_service_names_and_types(),
                TIMEOUT_S,
                "the attached service in the graph",
            )
            assert_loopback_only([os.getpid()])  # (this process's DDS participant)
        finally:
            dds.close()
    assert closed == ["corral_dds_hook_test"]


def _stub_without_rclpy(folder):
    """A folder that, first on PYTHONPATH, makes ``import rclpy`` fail as it does where it is
    not installed (the venv has it; uninstalling it is not for a test)."""
    (folder / "rclpy").mkdir(parents=True)
    (folder / "rclpy" / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'rclpy'\", name='rclpy')\n"
    )
    return folder


@pytest.mark.process
@pytest.mark.parametrize(
    "argv",
    [
        ["ros2", str(PAPER), "--swarm", "no-rclpy", "--rmw", "dds"],
        ["up", str(PAPER), "--headless", "--duration", "1", "--ros2", "--ros2-rmw", "dds"],
    ],
    ids=["corral-ros2", "corral-up"],
)
def test_dds_without_rclpy_is_one_line_naming_the_extra_and_exit_2(tmp_path, argv):
    stub = _stub_without_rclpy(tmp_path / "stub")
    env = loopback_env(tmp_path / "dds", 44) | {"PYTHONPATH": f"{stub}:{ROOT}"}
    done = subprocess.run(
        [sys.executable, "-m", "corral", *argv, *(["--run-dir", str(tmp_path / "run")] if argv[0] == "up" else [])],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"corral {argv[0]}: error: argument --") and line.endswith(EXTRA), line


@pytest.mark.process
def test_ros2_rmw_needs_ros2(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--ros2-rmw", "dds"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 2 and "argument --ros2-rmw: needs --ros2" in done.stderr, done.stderr


EDIT_CLIENT = ROOT / "tests" / "ros2_edit_client.py"


def _edit_run(tmp_path, domain: int, flags: list[str], texts: list[str]):
    """A realtime ``corral up --ros2 DOMAIN --ros2-rmw dds`` of paper-sim with ``flags``, and
    ``tests/ros2_edit_client.py`` calling ``/corral/edit`` with each of ``texts`` then the
    three Triggers; (the client's report, the recording, the summary, the node's log)."""
    env = loopback_env(tmp_path / "dds", domain)
    run_dir, rec, summary_path = tmp_path / "run", tmp_path / "run.mcap", tmp_path / "summary.json"
    argv = [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--clock", "realtime"]
    argv += ["--duration", str(RUN_S), "--ros2", str(domain), "--ros2-rmw", "dds", *flags]
    argv += ["--run-dir", str(run_dir), "--record", str(rec), "--summary", str(summary_path)]
    up = subprocess.Popen(argv, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    try:
        _line_starting(_lines(up.stderr), "ros2: ")
        run = json.loads((run_dir / "run.json").read_text())
        assert_loopback_only([next(p["pid"] for p in run["processes"] if p["role"] == "ros2")])
        client = subprocess.run(
            [sys.executable, str(EDIT_CLIENT), "--node", node_name(run["swarm"]), *texts],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
        assert client.returncode == 0, client.stderr
        assert up.wait(RUN_S + TIMEOUT_S) == 0
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(TIMEOUT_S)
    report = json.loads(client.stdout)
    assert report["types"] == {
        "/corral/edit": ["corral_msgs/srv/Edit"],
        **{name: ["std_srvs/srv/Trigger"] for name in ("/corral/pause", "/corral/resume", "/corral/reset")},
    }
    # the client's own DDS sockets were on loopback too (it lists them as it ends)
    assert report["sockets"] and {address for address, _ in report["sockets"]} == {"127.0.0.1"}, report["sockets"]
    configs = [r.message for r in mcap_file.read(rec) if r.kind == "config"]
    return report, configs, json.loads(summary_path.read_text()), (run_dir / "ros2-0.log").read_text()


@pytest.mark.process
def test_a_ros2_service_call_edits_the_swarm_through_the_supervisor(tmp_path):
    """With ``--ros2-edits``, a stock rclpy client in its own process
    (``tests/ros2_edit_client.py``, what ``ros2 service call`` does) calls the DDS node's
    ``/corral/edit``: adding edge 1 -> 4 is accepted (version 1), removing 1 -> 2 too (version
    2); removing 3 -> 4 then would leave no spanning tree: it is refused with the supervisor's
    own reason; a field the edit lacks is refused by the node. ``/corral/pause``,
    ``/corral/resume`` and ``/corral/reset`` (std_srvs/Trigger) answer success, the reset
    with the scenario's graph as version 3. The run's recorded configurations and its summary
    hold the versions answered."""
    from corral.config import Refused, apply_edit, initial_config
    from corral.messages import AddEdge, RemoveEdge
    from corral.scenario import load

    edits = [AddEdge(1, 4), RemoveEdge(1, 2), RemoveEdge(3, 4)]
    texts = [json.dumps({"type": "add_edge", "from_id": 1, "to_id": 4, "weight": 1.0})]
    texts += [json.dumps({"type": "remove_edge", "from_id": 1, "to_id": 2})]
    texts += [json.dumps({"type": "remove_edge", "from_id": 3, "to_id": 4})]
    texts += ['{"type": "add_edge", "from": 1, "to": 4}']
    report, configs, summary, log = _edit_run(tmp_path, 45, ["--ros2-edits"], texts)
    scenario = load(PAPER)
    config = apply_edit(initial_config(scenario), edits[0], scenario=scenario, positions_m={}, t_s=0.0)
    config = apply_edit(config, edits[1], scenario=scenario, positions_m={}, t_s=0.0)
    with pytest.raises(Refused) as refused:
        apply_edit(config, edits[2], scenario=scenario, positions_m={}, t_s=0.0)
    assert "spanning tree" in str(refused.value)
    assert report["edits"] == [
        {"accepted": True, "reason": "version 1", "config_version": 1},
        {"accepted": True, "reason": "version 2", "config_version": 2},
        {"accepted": False, "reason": str(refused.value), "config_version": 2},
        {
            "accepted": False,
            "reason": "add_edge has no field 'from' (its fields: from_id, to_id, weight, force)",
            "config_version": 2,
        },
    ]
    assert report["triggers"] == {
        "/corral/pause": {"success": True, "message": "paused"},
        "/corral/resume": {"success": True, "message": "resumed"},
        "/corral/reset": {"success": True, "message": "version 3"},
    }
    assert sorted({c.version for c in configs}) == [1, 2, 3]
    edges = {c.version: {(e.from_id, e.to_id) for e in c.edges} for c in configs}
    assert edges[1] == {(1, 2), (2, 3), (3, 4), (4, 1), (1, 4)} and edges[2] == edges[1] - {(1, 2)}
    assert edges[3] == {(e.from_id, e.to_id) for e in initial_config(scenario).edges}  # the scenario's again
    assert summary["config_version"] == 3
    assert "corral ros2: services: 7 requests, 1 malformed, 0 busy" in log, log


@pytest.mark.process
def test_a_secure_run_without_the_grant_refuses_every_ros2_request_naming_the_flag(tmp_path):
    """``corral up --secure --ros2 D --ros2-rmw dds`` without ``--ros2-edits``: the node logs
    in to the router as ros2-0 and publishes as ever, and the same rclpy client's every
    request, the Triggers too, is answered refused with the reason naming --ros2-edits; the
    supervisor is never asked, and the run flies the scenario's graph (version 0)."""
    from corral.ros2 import edits as ros_edits

    texts = [json.dumps({"type": "add_edge", "from_id": 1, "to_id": 4, "weight": 1.0})]
    report, configs, summary, log = _edit_run(tmp_path, 47, ["--secure"], texts)
    refused = {"accepted": False, "reason": ros_edits.NO_GRANT, "config_version": 0}
    assert report["edits"] == [refused]
    assert report["triggers"] == {
        name: {"success": False, "message": ros_edits.NO_GRANT}
        for name in ("/corral/pause", "/corral/resume", "/corral/reset")
    }
    assert "--ros2-edits" in ros_edits.NO_GRANT
    assert configs == [] and summary["config_version"] == 0
    assert "corral ros2: services: 4 requests, 0 malformed, 0 busy" in log, log


@pytest.mark.process
def test_without_the_grant_the_dds_services_refuse_and_name_the_flag(tmp_path, monkeypatch):
    """``corral ros2 --rmw dds --no-edits`` (a --secure run without --ros2-edits): on a real
    rclpy node in this process (DDS on loopback, domain 46), the four services are in the
    graph, and every request is answered refused with the reason naming --ros2-edits, the
    supervisor never asked; a malformed edit is refused for what it is, and counted, and so
    is a request the handler raises on."""
    import zenoh
    from corral_msgs.srv import Edit
    from std_srvs.srv import Trigger

    from corral.ros2 import edits as ros_edits
    from corral.ros2.dds import open_node
    from corral.ros2.dds_services import DdsServices
    from corral.ros2.poll import Poller
    from corral.scenario import load

    for key, value in loopback_env(tmp_path / "dds", 46).items():
        monkeypatch.setenv(key, value)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        dds = open_node(session, Poller(session, "dds-no-grant", load(PAPER)), 46)
        try:
            services = DdsServices(dds, edits=False)
            assert services.missing == []
            wait_for(
                lambda: {name for name, _ in dds.node.get_service_names_and_types()} >= set(ros_edits.SERVICES),
                TIMEOUT_S,
                "the services in the graph",
            )
            add = Edit.Request(edit='{"type": "add_edge", "from_id": 1, "to_id": 4}')
            assert services.handle("/corral/edit", ros_edits.EDIT_TYPE, add) == (False, ros_edits.NO_GRANT, 0)
            pause = Trigger.Request()
            assert services.handle("/corral/pause", ros_edits.TRIGGER_TYPE, pause) == (False, ros_edits.NO_GRANT, 0)
            bad = Edit.Request(edit="[1, 2]")
            accepted, reason, _ = services.handle("/corral/edit", ros_edits.EDIT_TYPE, bad)
            assert not accepted and reason.startswith("the edit is not a JSON object")
            assert (services.counts.requests, services.counts.malformed) == (3, 1)
            # whatever a request makes the handler raise is answered refused, never out of the callback
            answered = services._callback("/corral/edit", ros_edits.EDIT_TYPE)(object(), Edit.Response())
            assert not answered.accepted and answered.reason == "the request could not be handled (AttributeError)"
            assert services.counts.malformed == 2
            assert "--ros2-edits" in ros_edits.NO_GRANT
            services.close()
        finally:
            dds.close()

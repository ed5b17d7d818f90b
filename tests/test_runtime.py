"""``corral up`` as real processes on a real router: lockstep equals sim, realtime flies,
the wiring seen by an outside Zenoh client follows edits, refusals change nothing, every
process ends, a killed agent is reported, malformed messages are counted and dropped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgspec
import pytest
import zenoh

from corral import keys
from corral.commands.edit import send
from corral.messages import AddEdge, RemoveEdge, SetOffset, StateSnapshot
from corral.net.session import client_config
from corral.offsets import ConstantOffset
from corral.scenario import load
from corral.sim.runner import run

from conftest import PAPER, TOPOLOGIES, Up, Watcher  # noqa: F401  (Up, Watcher: for the tests that import them from here)
from procs import TIMEOUT_S, pid_alive, wait_for

RESILIENT_ADVERSARY = TOPOLOGIES / "resilient-7-adversary.toml"


def test_lockstep_up_reproduces_sim(up_factory):
    up = up_factory("--clock", "lockstep", "--duration", "20")
    code, err = up.finish()
    assert code == 0, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(PAPER), plant="mujoco", duration_s=20.0)
    assert distributed["runner"] == "up" and distributed["clock"] == "lockstep"
    for uid, uav in local.uav.items():
        got = distributed["uav"][uid]["final_position_m"]
        assert got == list(uav.final_position_m)  # one machine, one run: bit for bit
        # the vehicle's figures: the governor's time and saturation from the agents, the tilt from the plant
        mine = distributed["uav"][uid]
        assert mine["governor_active_s"] == pytest.approx(uav.governor_active_s) and uav.governor_active_s > 0
        assert mine["saturated_ticks"] == uav.saturated_ticks and mine["max_tilt_deg"] == pytest.approx(
            uav.max_tilt_deg
        )
    assert distributed["violations"] == 0 and distributed["final_spread_m"] < 0.02
    for name, counts in distributed["processes"].items():
        if name.startswith("agent"):
            assert counts["missing_shares"] == 0 and counts["malformed"] == 0
    assert not any(pid_alive(p) for p in up.pids())


LIES = {  # UAV 7's [[adversary]] of each kind in place of the twin's constant one, and its start, s
    "constant": (None, 0.0),
    "ramp": ('kind = "ramp"\nstart_s = 1.0\nrate_m_s = [0.25, 0.25, 0.1]', 1.0),
    "noise": ('kind = "noise"\nsigma_m = 2.0\nseed = 1', 0.0),
    "frozen": ('kind = "frozen"\nstart_s = 0.5', 0.5),
}


@pytest.mark.parametrize("kind", list(LIES))
def test_lockstep_up_with_a_lying_agent_reproduces_sim(up_factory, tmp_path, kind):
    """resilient-7-adversary: W-MSR (f = 1) in every agent and UAV 7's agent lying, each kind
    of liar. Its lies come from the same code in the agent process as in corral sim
    (agents.lockstep with agents.adversary), so the flight is the same, bit for bit, and so
    is every agent's trimming."""
    table, start_s = LIES[kind]
    path = RESILIENT_ADVERSARY
    if table is not None:
        text = RESILIENT_ADVERSARY.read_text()
        constant = 'kind = "constant"\nstart_s = 0.0\nvalue_m = [3.0, -3.0, 3.6]'
        assert constant in text
        path = tmp_path / f"resilient-7-{kind}.toml"
        path.write_text(text.replace(constant, table))
    up = up_factory("--clock", "lockstep", "--duration", "2", scenario=path)
    code, err = up.finish()
    assert code == 0, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(path), plant="mujoco", duration_s=2.0)
    for uid, uav in local.uav.items():
        mine = distributed["uav"][uid]
        assert mine["final_position_m"] == list(uav.final_position_m)  # one machine, one run: bit for bit
        assert mine["trimmed_from"] == uav.trimmed_from and sum(uav.trimmed_from.values()) > 0
    assert distributed["uav"]["7"]["lies"] == local.uav["7"].lies == round((2.0 - start_s) * 100)
    assert "lies" not in distributed["uav"]["1"]
    assert distributed["resilience"] == json.loads(msgspec.json.encode(local.resilience))
    assert distributed["resilience"]["normal_ids"] == [1, 2, 3, 4, 5, 6]
    assert "the normals (UAV 7 lying)" in distributed["verdict"]


def test_a_liar_with_valid_credentials_is_accepted_by_secure_mode_and_trimmed(up_factory):
    """--secure --tls: UAV 7's agent may put on uav/7/share (its own key), so its lies pass the
    ACL and validation (nothing rejected); W-MSR is what bounds them, the same as in corral sim."""
    up = up_factory("--clock", "lockstep", "--duration", "2", "--secure", "--tls", scenario=RESILIENT_ADVERSARY)
    code, err = up.finish()
    assert code == 0, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(RESILIENT_ADVERSARY), plant="mujoco", duration_s=2.0)
    assert distributed["rejected"] == {} and distributed["uav"]["7"]["lies"] == 200
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m)
        assert distributed["uav"][uid]["trimmed_from"] == uav.trimmed_from


def test_lockstep_up_through_the_router_reproduces_sim(up_factory):
    """--links routed (the default above 16 UAVs): every message through the router."""
    up = up_factory("--clock", "lockstep", "--duration", "5", "--links", "routed")
    code, err = up.finish()
    assert code == 0, err
    assert json.loads((up.run_dir / "run.json").read_text())["links"] == "routed"
    distributed = json.loads(up.summary.read_text())
    local = run(load(PAPER), plant="mujoco", duration_s=5.0)
    for uid, uav in local.uav.items():
        got = distributed["uav"][uid]["final_position_m"]
        assert got == list(uav.final_position_m)  # one machine, one run: bit for bit


def test_realtime_reaches_consensus(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "20")
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["final_spread_m"] < 0.05 and s["violations"] == 0
    assert s["time_to_consensus_s"] is not None and s["time_to_consensus_s"] < 20.0
    assert s["control_latency_us"]["n"] > 0 and s["control_latency_us"]["p50"] > 0
    assert 0.8 < s["real_time_factor"] < 1.05


def test_wiring_follows_edits_and_refusals_change_nothing(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "120")
    sc = load(PAPER)
    watch = Watcher(up.info["router"], up.info["swarm"])
    try:
        ring = {(e.from_, e.to) for e in sc.edge}
        wait_for(lambda: watch.wires() == ring, what="the scenario's wiring")
        wait_for(lambda: watch.tick > 10, what="states")
        # exactly one token per edge: a second declaration would not show in a set, so count
        replies = list(watch.session.liveliness().get(f"{keys.prefix(up.info['swarm'])}/wire/**", timeout=2.0))
        assert sorted(str(r.ok.key_expr) for r in replies if r.ok) == sorted(
            keys.wire(up.info["swarm"], j, i) for j, i in ring
        )

        # add 1 -> 3, remove 1 -> 2: edges 2->3, 3->4, 4->1, 1->3, rooted at 2 (accepted)
        reply = send(up.info["router"], up.info["swarm"], AddEdge(1, 3))
        assert reply.accepted, reply.reason
        reply = send(up.info["router"], up.info["swarm"], RemoveEdge(1, 2))
        assert reply.accepted, reply.reason
        t_edit = time.monotonic()
        new = (ring - {(1, 2)}) | {(1, 3)}
        wait_for(lambda: watch.wires() == new, timeout_s=1.0, what="the new wiring within 1 s")
        assert time.monotonic() - t_edit <= 1.0
        tick_at_edit = watch.tick

        version = reply.version
        refused = send(up.info["router"], up.info["swarm"], RemoveEdge(4, 1))  # then 1 and 2 both hear nobody: no root
        assert not refused.accepted and "spanning tree" in refused.reason and refused.version == version
        far = send(up.info["router"], up.info["swarm"], SetOffset({2: ConstantOffset(value=(0.0, 0.0, 9.0))}))
        assert not far.accepted and "outside the box" in far.reason and far.version == version
        assert watch.wires() == new
        code, err = up.interrupt()
    finally:
        watch.close()
    assert code == 130 and "interrupted by SIGINT" in err.strip().splitlines()[-1], err
    agent2 = json.loads((up.run_dir / "agent-2.json").read_text())
    # 2 lost its only in-neighbour 1; allow the shares already in flight (50 ms of ticks)
    assert agent2["shares_from"]["1"]["last_tick"] <= tick_at_edit + 1 + 0.05 * sc.clock.control_rate_hz
    agent3 = json.loads((up.run_dir / "agent-3.json").read_text())
    assert agent3["shares_from"]["1"]["count"] > 0
    assert not any(pid_alive(p) for p in up.pids())


def test_duration_end_and_ctrl_c_leave_no_process(up_factory):
    up = up_factory("--clock", "lockstep", "--duration", "1")
    code, err = up.finish()
    assert code == 0, err
    assert len(up.pids()) == 1 + 1 + 4  # router, plant, agents
    assert not any(pid_alive(p) for p in up.pids())
    up2 = up_factory("--clock", "realtime", "--duration", "600", name="b")
    watch = Watcher(up2.info["router"], up2.info["swarm"])
    try:
        wait_for(lambda: watch.tick > 0, what="the swarm flying")
    finally:
        watch.close()
    code, err = up2.interrupt()
    assert code == 130, err
    assert not any(pid_alive(p) for p in up2.pids())
    last = err.strip().splitlines()[-1]  # where it was interrupted, and the verdict of the run so far
    assert last.startswith("corral up: ") and " s simulated, interrupted by SIGINT; ok: " in last, last
    assert json.loads(up2.summary.read_text())["interrupted"] == "SIGINT"


def test_killed_agent_is_reported(up_factory):
    """A death nobody injected is a failure; with --restart never the agent stays dead (the
    restarts: tests/test_process_faults.py)."""
    up = up_factory("--clock", "realtime", "--duration", "600", "--restart", "never")
    watch = Watcher(up.info["router"], up.info["swarm"])
    try:
        wait_for(lambda: all(watch.has(f"alive/agent/{i}") for i in (1, 2, 3, 4)), what="every agent alive")
        wait_for(lambda: watch.tick > 100, what="the swarm to fly")  # (the plant starts once all are up)
        pid = next(p["pid"] for p in up.info["processes"] if p["role"] == "agent" and p["id"] == 3)
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: not watch.has("alive/agent/3"), timeout_s=5.0, what="agent 3's token to vanish")
        wait_for(
            lambda: any("agent 3" in f for f in json.loads((up.run_dir / "run.json").read_text())["failures"]),
            timeout_s=5.0,
            what="the supervisor to report agent 3",
        )
        assert watch.has("alive/agent/2")
        killed_at = watch.tick
        wait_for(lambda: watch.tick > killed_at + 500, timeout_s=15.0, what="5 s of flight without agent 3")
    finally:
        watch.close()
    code, err = up.interrupt()
    assert code != 0 and "agent 3" in err and "killed by signal 9" in err
    assert not any(pid_alive(p) for p in up.pids())
    s = json.loads(up.summary.read_text())  # its UAV held its position: inside the box throughout
    assert s["violations"] == 0 and s["processes"]["plant"]["failsafe_ticks"] > 400


def test_malformed_messages_are_counted_and_dropped(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "600")
    swarm = up.info["swarm"]
    watch = Watcher(up.info["router"], swarm)
    try:
        wait_for(lambda: watch.tick > 5, what="states")
        garbage = b"\xc1not msgpack"
        for key in (keys.state(swarm, 1), keys.share(swarm, 1), keys.cmd(swarm, 2), keys.config(swarm)):
            watch.session.put(key, garbage)
        reply = next(iter(watch.session.get(keys.edit(swarm), payload=garbage, timeout=5.0)))
        answer = msgspec.json.decode(reply.ok.payload.to_bytes())
        assert answer["accepted"] is False and "malformed" in answer["reason"]
        seen = watch.tick
        wait_for(lambda: watch.tick > seen + 25, what="the swarm to keep flying")
        for name in ("alive/plant/0", "alive/agent/1", "alive/agent/2", "alive/agent/4"):
            assert watch.has(name), name
    finally:
        watch.close()
    code, err = up.interrupt()
    assert code == 130, err
    s = json.loads(up.summary.read_text())
    p = s["processes"]
    assert p["agent-1"]["malformed"] >= 1  # its state
    assert p["agent-2"]["malformed"] >= 1  # share of 1 (2 hears 1) and config
    assert p["plant"]["malformed"] >= 1  # cmd of 2
    assert p["supervisor"]["malformed"] >= 1  # the edit


def test_killed_recorder_loses_at_most_a_second(up_factory, tmp_path):
    out = tmp_path / "rec.mcap"
    up = up_factory("--clock", "realtime", "--duration", "600", "--record", str(out))
    watch = Watcher(up.info["router"], up.info["swarm"])
    try:
        rate_hz = load(PAPER).clock.control_rate_hz
        wait_for(lambda: watch.has("alive/recorder/0") and watch.tick > rate_hz * 3, what="3 s of flight on record")
        pid = next(p["pid"] for p in up.info["processes"] if p["role"] == "recorder")
        killed_ns = time.time_ns()
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: not watch.has("alive/recorder/0"), timeout_s=5.0, what="the recorder's token to vanish")
    finally:
        watch.close()
    up.interrupt()
    from corral.recording import mcap_file

    records = list(mcap_file.read(out))
    states = [r for r in records if r.kind == "state"]
    assert len(states) > 4 * rate_hz  # more than a second of the four UAVs' states
    last_ns = max(r.log_time_ns for r in records)
    assert killed_ns - last_ns <= 1.2e9, (killed_ns - last_ns) / 1e9
    assert mcap_file.metadata(out)["swarm"] == up.info["swarm"]


def test_pause_resume_and_reset_from_the_command_line(up_factory):
    up = up_factory("--clock", "lockstep", "--duration", "600")
    watch = Watcher(up.info["router"], up.info["swarm"])

    def edit(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "corral", "edit", "--run-dir", str(up.run_dir), *args],
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )

    try:
        wait_for(lambda: watch.tick > 800, what="8 s of flight (at the consensus height)")
        out = edit("pause")
        assert out.returncode == 0 and "paused" in out.stdout
        seen = watch.tick
        held = threading.Event()
        held.wait(1.0)  # a paused clock: nothing may arrive in this second (bounded observation)
        assert watch.tick <= seen + 2
        # the plant answers plant/states with the paused tick's states; the supervisor checks
        # an offset edit against them: 0.6 m down at 3.6 m puts beta above the 4 m ceiling
        # (against the start positions, 0.1-0.25 m up, it would pass)
        replies = [
            r.ok for r in watch.session.get(keys.plant_states(up.info["swarm"]), timeout=5.0) if r.ok is not None
        ]
        assert len(replies) == 1
        snapshot = msgspec.msgpack.decode(replies[0].payload.to_bytes(), type=StateSnapshot)
        assert [st.tick for st in snapshot.states] == [snapshot.states[0].tick] * 4
        assert abs(snapshot.states[0].tick - seen) <= 2
        assert all(st.pos_world_m[2] > 3.0 for st in snapshot.states), snapshot.states
        refused = edit("offset", "1", "--constant", "0", "0", "-0.6")
        assert refused.returncode == 1 and "box" in refused.stdout, refused.stdout + refused.stderr
        assert edit("resume").returncode == 0
        wait_for(lambda: watch.tick > seen + 50, what="ticks after resume")
        out = edit("remove-edge", "1", "2")
        assert out.returncode == 0 and out.stdout == "accepted: version 1\n", out.stdout + out.stderr
        wait_for(lambda: (1, 2) not in watch.wires(), timeout_s=5.0, what="edge 1 -> 2 unwired")
        refused = edit("add-edge", "1", "1")
        assert refused.returncode == 1 and "self loop" in refused.stdout
        out = edit("reset")
        assert out.returncode == 0 and out.stdout == "accepted: version 2\n", out.stdout + out.stderr
        wait_for(lambda: (1, 2) in watch.wires(), timeout_s=5.0, what="the scenario's wiring back")
    finally:
        watch.close()
    code, err = up.interrupt()
    assert code == 130, err


def _snapshot(watch: Watcher) -> StateSnapshot:
    replies = [r.ok for r in watch.session.get(keys.plant_states(watch.swarm), timeout=5.0) if r.ok is not None]
    assert len(replies) == 1
    return msgspec.msgpack.decode(replies[0].payload.to_bytes(), type=StateSnapshot)


def test_pause_and_resume_in_realtime_hold_every_uav_where_it_is_then_fly_on(up_factory):
    """The shipped scenario in real time: paused for 2 s mid-flight, every UAV stays put (to
    1 mm) on one tick; resumed, the clock goes on at the real-time rate (not racing to catch
    up the pause) and no UAV's watchdog took the pause for silence (no position hold, no
    landing: without the shift every UAV holds its position on the first tick after it)."""
    up = up_factory("--clock", "realtime", "--duration", "600")
    watch = Watcher(up.info["router"], up.info["swarm"])
    edit = [sys.executable, "-m", "corral", "edit", "--run-dir", str(up.run_dir)]
    try:
        wait_for(lambda: watch.tick > 300, what="3 s of flight")
        out = subprocess.run([*edit, "pause"], capture_output=True, text=True, timeout=TIMEOUT_S)
        assert out.returncode == 0 and "paused" in out.stdout, out.stdout + out.stderr
        seen = [_snapshot(watch)]  # running, the tick moves on by 5 between two queries 50 ms apart
        wait_for(lambda: seen.append(_snapshot(watch)) or seen[-1].states[0].tick == seen[-2].states[0].tick)
        first, last_published = seen[-1], watch.tick
        threading.Event().wait(2.0)  # paused: nothing may move in these 2 s (bounded observation)
        second = _snapshot(watch)
        assert second.states[0].tick == first.states[0].tick and watch.tick == last_published
        for a, b in zip(first.states, second.states):
            assert max(abs(x - y) for x, y in zip(a.pos_world_m, b.pos_world_m)) < 1e-3
        out = subprocess.run([*edit, "resume"], capture_output=True, text=True, timeout=TIMEOUT_S)
        assert out.returncode == 0 and "resumed" in out.stdout, out.stdout + out.stderr
        held_tick = first.states[0].tick
        wait_for(lambda: watch.tick > held_tick + 5, what="ticks after resume")
        t0, tick0 = time.monotonic(), watch.tick
        wait_for(lambda: watch.tick >= tick0 + 100, what="1 s of flight after resume")
        assert time.monotonic() - t0 > 0.5  # 100 ticks at 100 Hz; a catch-up of the pause runs them in ~0.1 s
        moved = _snapshot(watch)
        assert any(
            max(abs(x - y) for x, y in zip(a.pos_world_m, b.pos_world_m)) > 1e-3
            for a, b in zip(first.states, moved.states)
        ), "nothing moved after resume"
    finally:
        watch.close()
    code, err = up.interrupt()
    assert code == 130, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and not any(u["flipped"] for u in s["uav"].values())
    for uid, uav in s["uav"].items():
        ticks = uav["watchdog_ticks"]
        assert ticks.get("hold-position", 0) == 0 and ticks.get("land", 0) == 0, (uid, ticks)


@pytest.mark.process
def test_agent_process_does_not_load_numpy_or_openssl():
    """An agent's imports stay small: numpy is 13 MB of resident memory per process, OpenSSL
    (hashlib, which ``secrets`` loads) 4.5 MB; the command line is imported as ``corral agent`` does."""
    code = (
        "import sys, corral.commands.cli, corral.commands.agent, corral.flags.options, corral.agents.process\n"
        "print('numpy' in sys.modules or '_hashlib' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=Path(__file__).resolve().parent.parent,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


@pytest.mark.process
def test_a_taken_router_port_moves_the_router_to_a_free_one(tmp_path):
    """Two ``corral up`` starting together can both see 7447 free; the one whose router
    then fails to bind starts it again on another port instead of joining the other swarm."""
    import socket

    from corral.up.process import Supervisor, UpOptions

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        sup = Supervisor(UpOptions(scenario_path=PAPER, run_dir=tmp_path, swarm="taken", duration_s=1.0), load(PAPER))
        sup.prepare()
        sup.router = f"tcp/127.0.0.1:{port}"  # as if it had been free a moment ago
        try:
            sup.start_router()
            assert sup.router != f"tcp/127.0.0.1:{port}"
            routers = [c for c in sup.children if c.role == "router"]
            assert len(routers) == 1 and routers[0].proc.poll() is None
            with zenoh.open(client_config(sup.router)):
                pass  # it answers on its new port
        finally:
            sup.shutdown()
    assert all(not pid_alive(c.proc.pid) for c in sup.children)

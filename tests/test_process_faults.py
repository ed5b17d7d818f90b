"""Process and router faults on real processes (docs/design.md#process-and-router-faults).

Realtime ``corral up`` runs of paper-sim, faults injected through the supervisor
(``corral fault`` and :func:`corral.net.process_faults.request_fault`, the dashboard's path), watched
by a Zenoh client of the router that is not part of corral:

- SIGKILL of agent 3 mid-run: 0 violations (the orphan held by the plant's failsafe), the
  agent started again and rejoined (its alive and wire tokens go and come back), consensus
  again by the end, the summary lists the restart and no failure;
- SIGSTOP of agent 2 for 3 s: its alive token gone within 1.5 s, back after SIGCONT, 0
  violations; requests the supervisor must refuse are refused, with the reason;
- the router killed and started again (routed links): every UAV's commands pass through it
  again within 3 s of the restart, 0 violations;
- secure mode: the run's edit credentials may kill and restart agents.

And the pure parts: targets, refusals, the backoff, the ACL, a rejoining agent's reference.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import msgspec
import pytest
import zenoh

from corral import keys
from corral.acl import access_control, allows
from corral.agents.controller import from_scenario
from corral.agents.rejoin import joins_under_way, rejoin
from corral.codec import decoder
from corral.config import initial_config
from corral.faults.processes import (
    BACKOFF_MAX_S,
    MAX_RESTARTS,
    Target,
    backoff_s,
    check_request,
    parse_target,
    restarts,
)
from corral.graph import omega
from corral.messages import ProcessFault, Share, Status
from corral.net.plant_states import ask_states
from corral.net.process_faults import request_fault
from corral.net.receive import Counts
from corral.net.session import client_config
from corral.scenario import load
from corral.swarm import SwarmView
from corral.theory.prediction import scenario_graph
from corral.transform import beta_of, pbar_of

from conftest import PAPER, ROOT
from procs import TIMEOUT_S, pid_alive, wait_for

DETECT_STOP_S = 1.5  # a frozen process is seen down within this (the 1 s link lease)
RECONNECT_S = 3.0  # the run goes on within this of the router's restart


# -- the pure parts --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "target"),
    [
        ("agent/3", Target("agent", "3")),
        ("agent-3", Target("agent", "3")),
        ("agent/03", Target("agent", "3")),
        ("plant", Target("plant", "0")),
        ("plant/0", Target("plant", "0")),
        ("router-0", Target("router", "0")),
        ("recorder", Target("recorder", "0")),
        ("dashboard", Target("dashboard", "0")),
    ],
)
def test_a_target_is_spelt_as_the_alive_tokens_or_the_run_files(text, target):
    assert parse_target(text) == target and str(target) == f"{target.role}/{target.ident}"


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("agent", "agent/<i>"),
        ("agent/x", "agent/<i>"),
        ("agent/-1", "agent/<i>"),
        ("agent/²", "agent/<i>"),
        ("plant/1", "one plant"),
        ("supervisor", "the supervisor injects the faults"),
        ("uav/3", "must be agent/<i>"),
        ("", "must be agent/<i>"),
    ],
)
def test_a_bad_target_says_what_a_target_may_be(text, says):
    with pytest.raises(ValueError, match=says):
        parse_target(text)


@pytest.mark.parametrize(
    ("request_", "says"),
    [
        (ProcessFault("explode", "agent/1"), "unknown action"),
        (ProcessFault("kill", "agent/one"), "target"),
        (ProcessFault("kill", "agent/1", for_s=2.0), "for_s goes with stop only"),
        (ProcessFault("stop", "agent/1", for_s=float("nan")), "finite number > 0"),
        (ProcessFault("stop", "agent/1", for_s=0.0), "finite number > 0"),
        (ProcessFault("restart", "plant"), "the plant cannot be restarted"),
        (ProcessFault("stop", "router"), "give for_s"),
        (ProcessFault("cont", "router"), "stopped router carries no request"),
    ],
)
def test_requests_that_cannot_be_carried_out_are_refused_with_the_reason(request_, says):
    reason = check_request(request_)
    assert reason is not None and says in reason, reason


def test_requests_that_can_be_carried_out_pass():
    for request in (
        ProcessFault("kill", "agent/1"),
        ProcessFault("stop", "agent/1"),
        ProcessFault("stop", "router", for_s=2.0),
        ProcessFault("restart", "router"),
        ProcessFault("kill", "plant"),
        ProcessFault("cont", "dashboard"),
    ):
        assert check_request(request) is None, request


def test_the_backoff_doubles_up_to_its_cap_and_the_limit_holds():
    assert [backoff_s(n) for n in range(6)] == [0.5, 1.0, 2.0, 4.0, BACKOFF_MAX_S, BACKOFF_MAX_S]
    assert all(restarts("on-failure", "agent", n) for n in range(MAX_RESTARTS))
    assert not restarts("on-failure", "agent", MAX_RESTARTS)
    assert not restarts("never", "agent", 0) and not restarts("on-failure", "plant", 0)
    assert not restarts("on-failure", "proxy", 0)  # (a link proxy: its port would change)


def test_the_edit_credentials_and_the_dashboard_may_ask_for_faults_and_only_the_supervisor_answers():
    ids = load(PAPER).ids
    acl, key = access_control("s", ids), keys.process_fault("s")
    users = ["supervisor-0", "plant-0", "recorder-0", "dashboard-0", "edit-0", *(f"agent-{i}" for i in ids)]
    for user in users:
        assert allows(acl, user, "query", "ingress", key) == (user in ("dashboard-0", "edit-0")), user
        for message in ("declare_queryable", "reply"):
            assert allows(acl, user, message, "ingress", key) == (user == "supervisor-0"), (user, message)


def test_an_agent_that_joins_a_flight_under_way_starts_its_reference_where_its_uav_is():
    scenario = load(PAPER)
    controller = from_scenario(scenario, 2)
    share = Share(tick=900, t_s=9.0, pbar=(0.3, -0.2, 1.1), pbar_dot=(0.0, 0.0, 0.0), yaw_rad=0.4, yaw_rate_rad_s=0.0)
    assert joins_under_way(share) and not joins_under_way(msgspec.structs.replace(share, tick=0, t_s=0.0))
    assert not joins_under_way(msgspec.structs.replace(share, tick=3, t_s=0.03))  # a fresh start that missed tick 0
    assert controller.pbar_d != list(share.pbar)
    rejoin(controller, share)
    assert controller.pbar_d == list(share.pbar) and controller.pbar_d_rate == [0.0, 0.0, 0.0]
    assert controller.yaw_d == (0.4 if scenario.control.yaw_consensus else scenario.uav[2].yaw_reference)


# -- real runs -------------------------------------------------------------------------------


def fault(run_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """``corral fault RUN-DIR ARGS`` as a user types it."""
    return subprocess.run(
        [sys.executable, "-m", "corral", "fault", str(run_dir), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=ROOT,
    )


def run_json(run_dir: Path) -> dict:
    return json.loads((run_dir / "run.json").read_text())


def pid_of(run_dir: Path, role: str, ident: int = 0) -> int:
    return next(p["pid"] for p in run_json(run_dir)["processes"] if p["role"] == role and p["id"] == ident)


class Observer:
    """A Zenoh client of the router, not part of corral: when each liveliness token of the
    swarm came and went, the plant's simulated time (its status), and, with ``commands``,
    when each UAV's command last passed the router."""

    def __init__(self, router: str, swarm: str, *, credentials: Optional[Path] = None, commands: bool = False):
        self.swarm = swarm
        self.session = zenoh.open(client_config(router, credentials=credentials))
        self.lock = threading.Lock()
        self.tokens: set[str] = set()
        self.events: list[tuple[float, str, bool]] = []  # (monotonic s, token, put)
        self.t_s = -1.0
        self.cmd_at: dict[int, float] = {}  # UAV id -> newest command's arrival, monotonic s
        self.decode_status = decoder(Status)
        for tokens in (keys.alive(swarm, "*", "*"), keys.wire(swarm, "*", "*")):  # (as the ACL lets a dashboard)
            self.session.liveliness().declare_subscriber(tokens, self._on_token, history=True)
        self.session.declare_subscriber(keys.status(swarm, "plant", 0), self._on_status)
        if commands:
            self.session.declare_subscriber(keys.cmd(swarm, "*"), self._on_cmd)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name, put = keys.relative(self.swarm, str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT
        with self.lock:
            self.events.append((time.monotonic(), name, put))
            (self.tokens.add if put else self.tokens.discard)(name)

    def _on_status(self, sample: zenoh.Sample) -> None:
        status = self.decode_status(sample.payload.to_bytes())
        if type(status) is Status:
            with self.lock:
                self.t_s = max(self.t_s, status.t_s)

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse_uav_key(str(sample.key_expr))
        if parsed is not None:
            with self.lock:
                self.cmd_at[parsed[1]] = time.monotonic()

    def has(self, token: str) -> bool:
        with self.lock:
            return token in self.tokens

    def when(self, token: str, put: bool, after: float) -> Optional[float]:
        """When ``token`` first came (``put``) or went after ``after``; None if not yet."""
        with self.lock:
            return next((t for t, name, p in self.events if name == token and p == put and t > after), None)

    def flying_past(self, t_s: float) -> bool:
        with self.lock:
            return self.t_s > t_s

    def close(self) -> None:
        self.session.close()


def finished(up) -> dict:
    """The summary of a run that was let end (its ``--duration``); every process gone."""
    code, err = up.finish()
    assert code == 0, err
    assert not any(pid_alive(p["pid"]) for p in run_json(up.run_dir)["processes"])
    return json.loads(up.summary.read_text())


def test_a_killed_agent_is_restarted_rejoins_and_consensus_comes_back(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "20")
    watch = Observer(up.info["router"], up.info["swarm"])
    try:
        wait_for(lambda: all(watch.has(f"alive/agent/{i}") for i in (1, 2, 3, 4)), what="every agent alive")
        wait_for(lambda: watch.flying_past(8.0), what="8 s of flight (consensus)")
        old = pid_of(up.run_dir, "agent", 3)
        at_kill = ask_states(watch.session, up.info["swarm"], timeout_s=5.0, counts=Counts())
        assert at_kill is not None, "the plant did not answer plant/states"
        t0 = time.monotonic()
        out = fault(up.run_dir, "kill", "agent/3")
        assert out.returncode == 0 and out.stdout.startswith(f"accepted: killed agent/3 (pid {old})"), out
        wait_for(lambda: watch.when("alive/agent/3", False, t0), timeout_s=2.0, what="agent 3's token to go")
        wait_for(lambda: watch.when("alive/agent/3", True, t0), timeout_s=10.0, what="agent 3's token back")
        wait_for(lambda: watch.when("wire/2/3", True, t0), timeout_s=5.0, what="agent 3 wired to 2 again")
        gone, back = watch.when("alive/agent/3", False, t0), watch.when("alive/agent/3", True, t0)
        assert watch.when("wire/2/3", False, t0) is not None  # its wire token went with it
        new = pid_of(up.run_dir, "agent", 3)
        assert new != old and not pid_alive(old) and pid_alive(new)
        print(f"agent 3 killed: token gone after {gone - t0:.3f} s, back {back - gone:.3f} s later")
    finally:
        watch.close()
    s = finished(up)
    assert s["violations"] == 0 and s["min_margin_m"] > 0.0  # every UAV, the orphan included
    assert s["processes"]["plant"]["failsafe_ticks"] > 0  # the orphan was held while agent 3 was away
    assert s["final_spread_m"] < 0.05, s["final_spread_m"]  # consensus again
    assert s["failures"] == []  # an injected kill that was restarted is not a failure
    # the new agent 3 hears agent 2 before its first state: out of sync, nothing foreign
    assert s["rejected"] == {}, (s["rejected"], s["out_of_sync"])
    assert set(s["out_of_sync"]) <= {"uav/2/share"}, s["out_of_sync"]
    (restart,) = s["restarts"]
    assert restart["process"] == "agent/3" and restart["why"] == "killed by signal 9 (injected: kill)"
    assert (restart["old_pid"], restart["pid"], restart["backoff_s"]) == (old, new, 0.5)
    assert [(f["action"], f["process"], f["pid"]) for f in s["process_faults"]] == [("kill", "agent/3", old)]
    log = (up.run_dir / "agent-3.restart-1.log").read_text()
    assert "its vehicle keeps its reference" in log  # tracking onboard: nothing to reset
    # the vehicle's reference stood still while it was held and the new agent took it on from
    # there: the point is omega^T p-bar of the states just before the kill (after consensus)
    scenario = load(PAPER)
    bounds, view = scenario.box.bounds, SwarmView(scenario.ids, initial_config(scenario))
    w = omega(scenario_graph(scenario), [scenario.gains_of(u).k1 for u in scenario.uav])
    pbars = [[pbar_of(x, b) for x, b in zip(view.beta(u, st), bounds)] for u, st in zip(scenario.ids, at_kill)]
    before = [sum(wj * pj[k] for wj, pj in zip(w, pbars)) for k in range(3)]
    after = [beta_of(c, b) for c, b in zip(before, bounds)]
    final = s["final_consensus_beta_m"]
    off = math.dist(final, after)
    assert off < 0.025, (final, after)  # (two undisturbed realtime runs end about 1 cm apart)
    print(
        f"consensus {s['consensus_shift_m'] * 100:.2f} cm from the prediction, {off * 100:.2f} cm from the "
        f"point before the kill; failsafe {s['processes']['plant']['failsafe_ticks']} ticks"
    )


def test_a_stopped_agent_is_seen_down_within_the_lease_and_comes_back_after_cont(up_factory, tmp_path):
    recording = tmp_path / "rec.mcap"
    up = up_factory("--clock", "realtime", "--duration", "20", "--record", str(recording))
    swarm = up.info["swarm"]
    watch = Observer(up.info["router"], swarm)
    try:
        wait_for(lambda: all(watch.has(f"alive/agent/{i}") for i in (1, 2, 3, 4)), what="every agent alive")
        wait_for(lambda: watch.flying_past(5.0), what="5 s of flight")
        # what the supervisor must refuse, with the reason (the dashboard's path: request_fault)
        for request, says in (
            (ProcessFault("restart", "plant"), "the plant cannot be restarted"),
            (ProcessFault("stop", "router"), "give for_s"),
            (ProcessFault("kill", "agent/9"), "no process agent/9 in this run"),
            (ProcessFault("kill", "supervisor"), "the supervisor injects the faults"),
        ):
            reply = request_fault(watch.session, swarm, request)
            assert reply is not None and not reply.accepted and says in reply.reason, (request, reply)
        reply = next(iter(watch.session.get(keys.process_fault(swarm), payload=b"{half", timeout=5.0)))
        assert b'"accepted":false' in reply.ok.payload.to_bytes() and b"malformed" in reply.ok.payload.to_bytes()

        pid = pid_of(up.run_dir, "agent", 2)
        t0 = time.monotonic()
        reply = request_fault(watch.session, swarm, ProcessFault("stop", "agent/2"))
        assert reply.accepted and reply.pid == pid, reply
        wait_for(lambda: watch.when("alive/agent/2", False, t0), timeout_s=DETECT_STOP_S + 1.0, what="agent 2 down")
        gone = watch.when("alive/agent/2", False, t0)
        assert gone - t0 <= DETECT_STOP_S, gone - t0
        # stopped for 3 s: the token stays away (a bounded observation, not a synchronisation)
        wait_for(lambda: time.monotonic() >= t0 + 3.0 or watch.has("alive/agent/2"), what="3 s of stop")
        assert not watch.has("alive/agent/2") and pid_alive(pid)
        t_cont = time.monotonic()
        reply = request_fault(watch.session, swarm, ProcessFault("cont", "agent/2"))
        assert reply.accepted and "continued agent/2" in reply.reason, reply
        wait_for(lambda: watch.when("alive/agent/2", True, t_cont), timeout_s=5.0, what="agent 2 back after SIGCONT")
        back = watch.when("alive/agent/2", True, t_cont)
        assert pid_of(up.run_dir, "agent", 2) == pid  # the same process, not a restart
        print(f"agent 2 stopped: seen down after {gone - t0:.3f} s, back {back - t_cont:.3f} s after SIGCONT")
        for _ in range(2):  # each new recorder a file of its own: rec.1.mcap, rec.2.mcap
            t_restart = time.monotonic()
            reply = request_fault(watch.session, swarm, ProcessFault("restart", "recorder"))
            assert reply.accepted, reply
            wait_for(lambda t=t_restart: watch.when("alive/recorder/0", True, t), what="the new recorder recording")
    finally:
        watch.close()
    s = finished(up)
    assert s["violations"] == 0 and s["failures"] == []
    # agent 2, continued, sees its own clock and agent 1 ahead by the 3 s: out of sync; the only
    # broken message on the wire was this test's own half request
    assert s["rejected"] == {"fault/process": {"malformed": 1}}, (s["rejected"], s["out_of_sync"])
    assert set(s["out_of_sync"]) <= {"uav/2/state", "uav/1/share"}, s["out_of_sync"]
    assert [r["process"] for r in s["restarts"]] == ["recorder/0", "recorder/0"]  # (a stopped agent is not dead)
    assert all((tmp_path / name).stat().st_size > 0 for name in ("rec.mcap", "rec.1.mcap", "rec.2.mcap"))
    # about 3 s of UAV 2 stopped: the first 1 s flown on its last reference (reference_horizon_s), the rest held
    assert s["processes"]["plant"]["failsafe_ticks"] >= 150
    # (the refused requests are not faults that happened)
    assert [(f["action"], f["process"]) for f in s["process_faults"]] == [
        ("stop", "agent/2"),
        ("cont", "agent/2"),
        ("restart", "recorder/0"),
        ("restart", "recorder/0"),
    ]
    print(f"final spread {s['final_spread_m'] * 100:.3f} cm")


def test_the_router_killed_and_restarted_the_run_goes_on(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "20", "--links", "routed")
    watch = Observer(up.info["router"], up.info["swarm"], commands=True)
    try:
        wait_for(lambda: all(watch.has(f"alive/agent/{i}") for i in (1, 2, 3, 4)), what="every agent alive")
        wait_for(lambda: watch.flying_past(6.0), what="6 s of flight")
        old = pid_of(up.run_dir, "router")
        out = fault(up.run_dir, "kill", "router")
        assert out.returncode == 0 and out.stdout.startswith(f"accepted: killed router/0 (pid {old})"), out
        wait_for(lambda: run_json(up.run_dir)["restarts"], timeout_s=10.0, what="the router's restart")
        restarted = time.monotonic()
        new = pid_of(up.run_dir, "router")
        assert new != old and pid_alive(new)
        wait_for(
            lambda: all(watch.cmd_at.get(i, 0.0) > restarted for i in (1, 2, 3, 4)),
            timeout_s=RECONNECT_S,
            what="every UAV's commands through the new router",
        )
        resumed = max(watch.cmd_at.values()) - restarted
        wait_for(lambda: watch.when("alive/router/0", True, restarted - 1.0), timeout_s=2.0, what="its token")
        print(f"router restarted: every UAV's commands through it again {resumed:.3f} s later")
    finally:
        watch.close()
    s = finished(up)
    assert s["violations"] == 0 and s["failures"] == []
    (restart,) = s["restarts"]
    assert restart["process"] == "router/0" and restart["why"] == "killed by signal 9 (injected: kill)"
    assert s["processes"]["plant"]["failsafe_ticks"] > 0  # routed: nothing passed while it was down
    print(f"final spread {s['final_spread_m'] * 100:.3f} cm, failsafe {s['processes']['plant']['failsafe_ticks']}")


def test_secure_mode_edit_credentials_kill_and_restart_agents(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "15", "--secure")
    credentials = up.run_dir / "credentials" / "dashboard-0.json"  # may watch the tokens and status
    watch = Observer(up.info["router"], up.info["swarm"], credentials=credentials)
    try:
        wait_for(lambda: all(watch.has(f"alive/agent/{i}") for i in (1, 2, 3, 4)), what="every agent alive")
        wait_for(lambda: watch.flying_past(3.0), what="3 s of flight")
        t0 = time.monotonic()
        out = fault(up.run_dir, "kill", "agent-1")
        assert out.returncode == 0 and out.stdout.startswith("accepted: killed agent/1"), out
        wait_for(lambda: watch.when("alive/agent/1", True, t0), timeout_s=10.0, what="agent 1 back")
        old = pid_of(up.run_dir, "agent", 2)
        t1 = time.monotonic()
        out = fault(up.run_dir, "restart", "agent/2")
        new = pid_of(up.run_dir, "agent", 2)
        assert out.returncode == 0 and out.stdout.strip() == f"accepted: restarted agent/2: pid {old} -> {new}", out
        wait_for(lambda: watch.when("alive/agent/2", True, t1), timeout_s=10.0, what="agent 2 back")
        assert watch.when("alive/agent/2", False, t1) is not None
        out = fault(up.run_dir, "kill", "agent/9")
        assert out.returncode == 2 and "argument TARGET: no process agent/9" in out.stderr, out
    finally:
        watch.close()
    s = finished(up)
    assert s["violations"] == 0 and s["failures"] == []
    assert [(r["process"], r["why"]) for r in s["restarts"]] == [
        ("agent/1", "killed by signal 9 (injected: kill)"),
        ("agent/2", "requested (exit code 0)"),  # it stops cleanly on SIGTERM
    ]

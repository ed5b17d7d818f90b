"""Nothing left behind (docs/design.md#processes): every child of ``corral up`` ends when its
supervisor dies, SIGKILL included (:mod:`corral.up.lifeline`), and a process started by hand
leaves with its plant (:mod:`corral.plant_presence`, :mod:`corral.net.plant_watch`).

On real processes, every wait an event with a timeout:

- ``corral up`` SIGKILLed mid-flight, realtime (with a recorder, a link proxy and an agent
  the supervisor restarted from its fault worker) and lockstep: no child alive 3 s later,
  each having run its own shutdown;
- an agent, a recorder and a dashboard started by hand leave within 3 s of the plant's end
  (exit 0), the recorder with the end in its file;
- an agent by hand leaves once the plant (SIGKILLed) has been silent for its
  ``--plant-silence-s``, not before (exit 1);
- a foreign or malformed end does not stop an agent (each counted with its reason), and the
  real end still does; in secure mode an end from anyone but the plant stops at the router.

And the pure parts: the rule of :class:`corral.plant_presence.PlantPresence`, the end's
validation, the ACL.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import pytest
import zenoh

from corral import keys
from corral.acl import access_control, allows
from corral.codec import decoder, encode
from corral.messages import PlantEnd, ProcessFault, Status
from corral.net.process_faults import request_fault
from corral.net.secure import ACL_FILE, USERS_FILE, credential_path
from corral.net.session import client_config, free_port
from corral.plant_presence import END, END_WINDOW_S, FIRST_CONTACT_S, SILENT, PlantPresence
from corral.recording import mcap_file
from corral.scenario import load
from corral.up import lifeline
from corral.validate import IMPLAUSIBLE, NON_FINITE, STALE, UNCONFIRMED, check_end

from conftest import PAPER, ROOT, process_fixture
from procs import TIMEOUT_S, pid_alive, wait_for

GONE_S = 3.0  # the requirement: every child gone this long after its supervisor's SIGKILL
LEAVE_S = 3.0  # ... and a process by hand gone this long after the plant's end
PERIOD_S = load(PAPER).control_period_s


# -- the pure parts --------------------------------------------------------------------------


def _end(t_s: float = 20.0, reason: str = "duration") -> PlantEnd:
    return PlantEnd(round(t_s / PERIOD_S), t_s, reason)


def _presence(now: float = 0.0, silence_s: float = 10.0) -> PlantPresence:
    return PlantPresence(period_s=PERIOD_S, silence_s=silence_s, now=now)


def test_the_end_is_taken_when_the_plant_token_goes_with_it_in_either_order():
    p = _presence()
    assert p.on_token(True, 1.0) is None
    assert p.on_end(_end(), 5.0) is None  # the plant still holds its token: held
    leave = p.on_token(False, 5.01)
    assert leave is not None and leave.why == END and leave.end == _end()
    q = _presence()
    q.on_token(True, 1.0)
    assert q.on_token(False, 5.0) is None
    leave = q.on_end(_end(), 5.3)  # (liveliness overtook the message)
    assert leave is not None and leave.why == END
    assert not p.rejected.by_key and not q.rejected.by_key
    assert "ended its run (duration) at tick 2000, 20.00 s" in leave.describe()


def test_an_end_the_plant_token_does_not_confirm_is_dropped_and_counted():
    p = _presence()
    p.on_token(True, 0.0)
    assert p.on_end(_end(), 1.0) is None
    assert p.due(1.0 + END_WINDOW_S + 0.01) is None  # the token stayed: not the plant's end
    assert p.rejected.by_key == {"plant/end": {UNCONFIRMED: 1}}
    assert p.on_token(False, 30.0) is None  # a later death is no end (silence is)
    never = _presence()  # no plant ever seen: nothing whose token could go
    assert never.on_end(_end(), 1.0) is None and never.rejected.by_key == {"plant/end": {UNCONFIRMED: 1}}
    late = _presence()
    late.on_token(True, 0.0)
    late.on_token(False, 1.0)
    assert late.on_end(_end(), 1.0 + END_WINDOW_S + 0.5) is None  # long after the plant went
    assert late.rejected.by_key == {"plant/end": {UNCONFIRMED: 1}}


@pytest.mark.parametrize(
    ("end", "reason"),
    [
        (PlantEnd(2000, math.nan), NON_FINITE),
        (PlantEnd(2000, math.inf), NON_FINITE),
        (PlantEnd(-1, -0.01), IMPLAUSIBLE),
        (PlantEnd(2000, 25.0), IMPLAUSIBLE),  # not its tick's time
        (PlantEnd(2000, 20.0, "crashed"), IMPLAUSIBLE),
        (PlantEnd(500, 5.0), STALE),  # before the plant time already heard (10 s)
    ],
)
def test_an_end_is_valid_only_on_time_of_a_known_reason_and_not_stale(end, reason):
    assert check_end(end, PERIOD_S, 10.0) == reason
    p = _presence()
    p.on_token(True, 0.0)
    p.on_status(Status("plant", 0, 1, 1, 0, 10.0), 0.5)
    assert p.on_end(end, 1.0) is None and p.on_token(False, 1.01) is None
    assert p.rejected.by_key == {"plant/end": {reason: 1}}


def test_the_real_end_is_valid():
    assert check_end(_end(), PERIOD_S, 19.99) is None
    assert check_end(_end(0.0, "stopped"), PERIOD_S, -math.inf) is None


def test_silence_counts_only_without_the_token_and_waits_longer_before_first_contact():
    p = _presence(silence_s=2.0)
    assert p.due(FIRST_CONTACT_S - 0.1) is None  # never heard: as long as the plant waits for agents
    assert p.due(FIRST_CONTACT_S).why == SILENT
    q = _presence(silence_s=2.0)
    q.on_token(True, 1.0)
    assert q.due(500.0) is None  # a plant holding its token (waiting, paused) is not silent
    q.on_token(False, 501.0)
    assert q.due(502.9) is None
    q.on_status(Status("plant", 0, 1, 1, 0, 9.0), 502.5)  # a message of it is heard too
    assert q.due(504.4) is None
    leave = q.due(504.5)
    assert leave.why == SILENT and leave.quiet_s == pytest.approx(2.0)
    q.on_status(Status("agent", 1, 1, 1, 0, 9.0), 504.6)  # (not the plant's: not heard)
    assert q.due(504.7).why == SILENT


def test_only_the_plant_may_put_the_end_and_the_processes_by_hand_may_hear_it():
    ids = load(PAPER).ids
    acl, end, token = access_control("s", ids), keys.plant_end("s"), keys.alive("s", "plant", 0)
    users = ["supervisor-0", "plant-0", "recorder-0", "dashboard-0", "edit-0", *(f"agent-{i}" for i in ids)]
    for user in users:
        assert allows(acl, user, "put", "ingress", end) == (user == "plant-0"), user
    for user in ("recorder-0", "dashboard-0", *(f"agent-{i}" for i in ids)):
        assert allows(acl, user, "declare_subscriber", "ingress", end), user
        assert allows(acl, user, "put", "egress", end), user
        assert allows(acl, user, "declare_liveliness_subscriber", "ingress", token), user
        assert allows(acl, user, "liveliness_token", "egress", token), user
        assert not allows(acl, user, "liveliness_token", "ingress", token), user  # only the plant holds it
    for i in ids:
        assert allows(acl, f"agent-{i}", "put", "egress", keys.status("s", "plant", 0))


def test_a_child_gets_the_read_end_only_and_an_unknown_fd_is_no_lifeline(monkeypatch):
    options = lifeline.child_options()
    (fd,) = options["pass_fds"]
    assert options["env"][lifeline.ENV] == str(fd) and not os.get_inheritable(fd)
    assert lifeline.child_options()["pass_fds"] == (fd,)  # one pipe per supervisor
    monkeypatch.setenv(lifeline.ENV, "not-a-number")
    assert lifeline.hold("corral test") is False and lifeline.ENV not in os.environ
    assert lifeline.hold("corral test") is False  # (none given)


# -- real processes --------------------------------------------------------------------------


def corral(*args: str, log: Optional[Path] = None, **kw) -> subprocess.Popen:
    """``python -m corral ARGS`` as a user types it (stderr to ``log``)."""
    err = open(log, "wb") if log is not None else subprocess.DEVNULL  # noqa: SIM115  (the child's)
    return subprocess.Popen([sys.executable, "-m", "corral", *args], cwd=ROOT, stderr=err, **kw)


def start_router(swarm: str, *args: str) -> tuple[subprocess.Popen, str]:
    """``corral router`` on a free port, once it says it listens; (process, endpoint)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = corral("router", "--listen", endpoint, "--swarm", swarm, *args, stdout=subprocess.PIPE)
    line: list[bytes] = []
    ready = threading.Event()
    threading.Thread(target=lambda: (line.append(proc.stdout.readline()), ready.set()), daemon=True).start()
    assert ready.wait(TIMEOUT_S) and line[0].startswith(b"corral router listening"), line
    return proc, endpoint


def stop(*procs: subprocess.Popen) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
    for proc in procs:
        try:
            proc.wait(TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Listener:
    """A Zenoh client that is not part of corral: the plant's ends and statuses, every
    process's status, the liveliness tokens, and when each came."""

    def __init__(self, router: str, swarm: str, *, credentials: Optional[Path] = None) -> None:
        self.swarm = swarm
        self.session = zenoh.open(client_config(router, credentials=credentials))
        self.lock = threading.Lock()
        self.ends: list[tuple[float, bytes]] = []  # (monotonic s, payload)
        self.plant_t_s = -1.0
        self.statuses: dict[str, Status] = {}  # "agent/1" -> newest
        self.tokens: set[str] = set()
        self.decode_status = decoder(Status)
        self.session.declare_subscriber(keys.plant_end(swarm), self._on_end)
        self.session.declare_subscriber(keys.status(swarm, "*", "*"), self._on_status)
        self.session.liveliness().declare_subscriber(keys.alive(swarm, "*", "*"), self._on_token, history=True)

    def _on_end(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.ends.append((time.monotonic(), sample.payload.to_bytes()))

    def _on_status(self, sample: zenoh.Sample) -> None:
        status = self.decode_status(sample.payload.to_bytes())
        if type(status) is Status:
            with self.lock:
                self.statuses[f"{status.role}/{status.ident}"] = status
                if status.role == "plant":
                    self.plant_t_s = max(self.plant_t_s, status.t_s)

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = keys.relative(self.swarm, str(sample.key_expr))
        with self.lock:
            (self.tokens.add if sample.kind == zenoh.SampleKind.PUT else self.tokens.discard)(name)

    def has(self, *tokens: str) -> bool:
        with self.lock:
            return set(tokens) <= self.tokens

    def flying_past(self, t_s: float) -> bool:
        with self.lock:
            return self.plant_t_s > t_s

    def status(self, name: str) -> Optional[Status]:
        with self.lock:
            return self.statuses.get(name)

    def end_at(self) -> Optional[float]:
        """When the first end that decodes as the plant's arrived."""
        with self.lock:
            return next((t for t, data in self.ends if type(decoder(PlantEnd)(data)) is PlantEnd), None)

    def close(self) -> None:
        self.session.close()


def _run_json(run_dir: Path) -> dict:
    return json.loads((run_dir / "run.json").read_text())


def _log_of(info: dict, child: dict) -> str:
    """The log file of a child of run.json ``info`` (a restarted one writes its own)."""
    name = f"{child['role']}/{child['id']}"
    mine = [r for r in info["restarts"] if r["process"] == name]
    n = next((k + 1 for k, r in enumerate(mine) if r["pid"] == child["pid"]), None)
    return f"{child['role']}-{child['id']}" + (f".restart-{n}" if n else "") + ".log"


def _sigkill_leaves_nothing(up) -> float:
    """SIGKILL ``up``'s supervisor; every child gone within GONE_S, each by its lifeline
    (its log says so); the time the last one took."""
    info = _run_json(up.run_dir)
    children = info["processes"]
    assert all(pid_alive(c["pid"]) for c in children), children
    t0 = time.monotonic()
    up.proc.kill()
    gone: dict[int, float] = {}

    def all_gone() -> bool:
        for c in children:
            if c["pid"] not in gone and not pid_alive(c["pid"]):
                gone[c["pid"]] = time.monotonic() - t0
        return len(gone) == len(children)

    wait_for(all_gone, timeout_s=GONE_S, what=f"every child of corral up gone {GONE_S:g} s after its SIGKILL")
    assert max(gone.values()) <= GONE_S, gone
    up.proc.wait()
    for c in children:
        log = (up.run_dir / _log_of(info, c)).read_text(errors="replace")
        assert "its supervisor (corral up) is gone: stopping" in log, (c, log[-2000:])
    slowest = max(gone.values())
    print(
        "after SIGKILL of corral up: "
        + ", ".join(f"{c['role']} {c['id']} {gone[c['pid']]:.3f} s" for c in children)
        + f"; the last {slowest:.3f} s"
    )
    return slowest


def test_sigkill_of_corral_up_in_realtime_leaves_no_child_even_one_it_restarted(up_factory, tmp_path):
    up = up_factory(
        "--clock", "realtime", "--duration", "600", "--record", str(tmp_path / "rec.mcap"),
        "--link-delay-ms", "agent/3=1",
    )  # fmt: skip
    swarm = up.info["swarm"]
    watch = Listener(up.info["router"], swarm)
    try:
        wait_for(lambda: watch.flying_past(1.0), what="1 s of flight")
        reply = request_fault(watch.session, swarm, ProcessFault("restart", "agent/2"))
        assert reply is not None and reply.accepted, reply  # started again from the supervisor's fault worker
        wait_for(lambda: reply.pid in {c["pid"] for c in _run_json(up.run_dir)["processes"]}, what="run.json")
        children = _run_json(up.run_dir)["processes"]
        assert {c["role"] for c in children} == {"router", "proxy", "agent", "recorder", "plant"}
        wait_for(lambda: watch.has("alive/agent/2"), what="agent 2 back")
        _sigkill_leaves_nothing(up)
    finally:
        watch.close()


def test_sigkill_of_corral_up_in_lockstep_leaves_no_child(up_factory):
    up = up_factory("--clock", "lockstep", "--duration", "600")
    watch = Listener(up.info["router"], up.info["swarm"])
    try:
        wait_for(lambda: watch.flying_past(5.0), what="5 s of lockstep flight")
        _sigkill_leaves_nothing(up)
    finally:
        watch.close()


class ByHand:
    """A swarm started by hand as docs/machines.md ("Several machines") does: ``corral router``,
    the four agents (realtime), optionally a recorder and a dashboard, each a command of its
    own with ``--plant-silence-s``; then the plant. Everything is stopped at the end by PID."""

    def __init__(
        self, tmp: Path, swarm: str, *, silence_s: float, tools: bool = False, router_args=(), credentials=None
    ):
        self.tmp, self.swarm = tmp, swarm
        self.router, self.endpoint = start_router(swarm, *router_args)
        self.net = ["--swarm", swarm, "--connect", self.endpoint]
        self.procs: dict[str, subprocess.Popen] = {}
        self.own = own = credentials or (lambda role, ident: [])  # (role, id) -> its --credentials flags
        late = ["--plant-silence-s", repr(silence_s)]
        for i in load(PAPER).ids:
            out = ["--counts-out", str(tmp / f"agent-{i}.json")]
            argv = ["agent", str(PAPER), "--id", str(i), *self.net, "--clock", "realtime", *late, *out]
            self.start(f"agent-{i}", *argv, *own("agent", i))
        if tools:
            self.start("record", "record", str(PAPER), *self.net, *late, "--out", str(tmp / "rec.mcap"))
            page = ["--port", str(free_port()), "--clock", "realtime"]
            self.start("dashboard", "dashboard", str(PAPER), *self.net, *late, *page, stdout=subprocess.DEVNULL)

    def start(self, name: str, *argv: str, **kw) -> subprocess.Popen:
        self.procs[name] = proc = corral(*argv, log=self.tmp / f"{name}.log", **kw)
        return proc

    def start_plant(self, duration_s: float) -> subprocess.Popen:
        argv = ["plant", str(PAPER), *self.net, "--clock", "realtime", "--duration", repr(duration_s)]
        return self.start("plant", *argv, *self.own("plant", 0))

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def others(self) -> dict[str, subprocess.Popen]:
        """Everything but the plant (and the router): what must leave with the plant."""
        return {n: p for n, p in self.procs.items() if n != "plant"}

    def close(self) -> None:
        stop(*self.procs.values(), self.router)
        assert not any(pid_alive(p.pid) for p in self.procs.values())


@pytest.fixture
@process_fixture
def by_hand(tmp_path):
    started: list[ByHand] = []

    def make(swarm: str, **kw) -> ByHand:
        d = tmp_path / swarm
        d.mkdir()
        started.append(swarm_ := ByHand(d, swarm, **kw))
        return swarm_

    yield make
    for s in started:
        s.close()


def _left(procs: dict[str, subprocess.Popen], t0: float, timeout_s: float, what: str) -> dict[str, float]:
    """Wait until every one of ``procs`` has exited; name -> seconds after ``t0``."""
    at: dict[str, float] = {}

    def all_left() -> bool:
        for n, p in procs.items():
            if n not in at and p.poll() is not None:
                at[n] = time.monotonic() - t0
        return len(at) == len(procs)

    wait_for(all_left, timeout_s=timeout_s, what=what)
    return at


def test_processes_by_hand_leave_within_3_s_of_the_plants_end(by_hand):
    swarm = by_hand("byhand-end", silence_s=10.0, tools=True)
    watch = Listener(swarm.endpoint, swarm.swarm)
    try:
        names = [f"alive/agent/{i}" for i in load(PAPER).ids] + ["alive/recorder/0", "alive/dashboard/0"]
        wait_for(lambda: watch.has(*names), what="every agent, the recorder and the dashboard up")
        plant = swarm.start_plant(3.0)
        wait_for(lambda: watch.end_at() is not None, timeout_s=60.0, what="the plant's end")
        t_end = watch.end_at()
        at = _left(swarm.others(), t_end, LEAVE_S, f"every process by hand gone {LEAVE_S:g} s after the plant's end")
        assert max(at.values()) <= LEAVE_S, at
        assert plant.wait(TIMEOUT_S) == 0
    finally:
        watch.close()
    print("after the plant's end: " + ", ".join(f"{n} {s:.3f} s" for n, s in at.items()))
    for name, proc in swarm.others().items():
        assert proc.returncode == 0, (name, swarm.log(name))
        assert "the plant ended its run (duration) at tick 300, 3.00 s: leaving" in swarm.log(name), name
    ends = [r for r in mcap_file.read(swarm.tmp / "rec.mcap") if r.topic == keys.plant_end(swarm.swarm)]
    (end,) = (decoder(PlantEnd)(r.message) for r in ends)
    assert (end.tick, end.reason) == (300, "duration") and end.t_s == pytest.approx(3.0)
    counts = json.loads((swarm.tmp / "agent-1.json").read_text())
    assert "plant/end" not in counts["rejected"]  # the real end is no rejection


def test_an_agent_by_hand_leaves_once_the_plant_has_been_silent_for_its_time(by_hand):
    silence_s = 2.0
    swarm = by_hand("byhand-silent", silence_s=silence_s)
    watch = Listener(swarm.endpoint, swarm.swarm)
    try:
        plant = swarm.start_plant(600.0)
        wait_for(lambda: watch.flying_past(1.0), what="1 s of flight")
        t_kill = time.monotonic()
        plant.kill()
        at = _left(swarm.others(), t_kill, silence_s + LEAVE_S, f"every agent gone {silence_s:g} s + {LEAVE_S:g} s")
    finally:
        watch.close()
    print(
        f"after the plant's SIGKILL, --plant-silence-s {silence_s:g}: "
        + ", ".join(f"{n} {s:.3f} s" for n, s in at.items())
    )
    assert silence_s <= min(at.values()) and max(at.values()) <= silence_s + LEAVE_S, at  # (not before its time)
    for name, proc in swarm.others().items():
        assert proc.returncode == 1, (name, swarm.log(name))  # the run did not end
        assert "no plant for 2." in swarm.log(name) and "leaving" in swarm.log(name), name


def test_a_foreign_or_malformed_end_does_not_stop_an_agent_and_the_real_one_does(by_hand):
    swarm = by_hand("byhand-foreign", silence_s=10.0)
    watch = Listener(swarm.endpoint, swarm.swarm)
    try:
        plant = swarm.start_plant(600.0)
        wait_for(lambda: watch.flying_past(2.0), what="2 s of flight")
        t_s = watch.plant_t_s
        ahead = round(t_s / PERIOD_S) + 50  # plausible: half a second ahead, on time, a known reason
        key = keys.plant_end(swarm.swarm)
        for payload in (
            b"\xc1 not msgpack",
            encode(PlantEnd(ahead, math.nan)),
            encode(PlantEnd(ahead, ahead * PERIOD_S, "crashed")),
            encode(PlantEnd(0, 0.0)),  # before the plant time heard
            encode(PlantEnd(ahead, ahead * PERIOD_S)),  # held, but the plant's token stays
        ):
            watch.session.put(key, payload)
        expected = {"malformed": 1, NON_FINITE: 1, IMPLAUSIBLE: 1, STALE: 1, UNCONFIRMED: 1}

        def counted() -> bool:
            statuses = [watch.status(f"agent/{i}") for i in load(PAPER).ids]
            return all(s is not None and s.rejected.get("plant/end") == expected for s in statuses)

        wait_for(counted, timeout_s=END_WINDOW_S + 10.0, what="each agent counting every foreign end")
        assert all(p.poll() is None for p in swarm.others().values()), "a foreign end stopped an agent"
        flying = watch.plant_t_s
        wait_for(lambda: watch.flying_past(flying + 1.0), what="the flight going on")
        t_stop = time.monotonic()
        plant.send_signal(signal.SIGTERM)  # the plant's own end ("stopped")
        at = _left(swarm.others(), t_stop, LEAVE_S, "every agent gone after the plant's real end")
        assert max(at.values()) <= LEAVE_S, at
        assert plant.wait(TIMEOUT_S) == 0
    finally:
        watch.close()
    print("after the plant's SIGTERM: " + ", ".join(f"{n} {s:.3f} s" for n, s in at.items()))
    for name, proc in swarm.others().items():
        assert proc.returncode == 0 and "the plant ended its run (stopped)" in swarm.log(name), (name, swarm.log(name))


def test_in_secure_mode_only_the_plant_ends_the_run_for_processes_by_hand(tmp_path, by_hand):
    creds = tmp_path / "creds"
    out = subprocess.run(
        [sys.executable, "-m", "corral", "credentials", str(PAPER), "--swarm", "byhand-secure", "--out", str(creds)],
        capture_output=True,
        timeout=TIMEOUT_S,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    users = ["--users", str(creds / USERS_FILE), "--acl", str(creds / ACL_FILE)]

    def own(role: str, ident) -> list[str]:
        return ["--credentials", str(credential_path(creds, role, ident))]

    swarm = by_hand("byhand-secure", silence_s=10.0, router_args=users, credentials=own)
    watch = Listener(swarm.endpoint, swarm.swarm, credentials=credential_path(creds, "dashboard", 0))
    impostor = zenoh.open(client_config(swarm.endpoint, credentials=credential_path(creds, "agent", 1)))
    try:
        plant = swarm.start_plant(5.0)
        wait_for(lambda: watch.flying_past(1.0), what="1 s of secure flight")
        ahead = round(watch.plant_t_s / PERIOD_S) + 50
        impostor.put(keys.plant_end(swarm.swarm), encode(PlantEnd(ahead, ahead * PERIOD_S)))  # denied
        impostor.put(keys.plant_end(swarm.swarm), b"garbage")  # denied
        wait_for(lambda: watch.status("plant/0") is not None and watch.status("plant/0").t_s >= 4.0, what="4 s")
        t_ref = time.monotonic()
        assert all(p.poll() is None for p in swarm.others().values()), "an impostor's end stopped an agent"
        at = _left(swarm.others(), t_ref, 1.0 + 2 * LEAVE_S, "every secure agent gone after the plant's end")
        assert plant.wait(TIMEOUT_S) == 0
    finally:
        impostor.close()
        watch.close()
    print("secure, after 4 s of a 5 s flight: " + ", ".join(f"{n} {s:.3f} s" for n, s in at.items()))
    for name, proc in swarm.others().items():
        assert proc.returncode == 0 and "the plant ended its run (duration)" in swarm.log(name), swarm.log(name)
    for i in load(PAPER).ids:  # the impostor's ends never reached them: nothing counted
        assert "plant/end" not in json.loads((swarm.tmp / f"agent-{i}.json").read_text())["rejected"]

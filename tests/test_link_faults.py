"""Link faults in wall time (docs/design.md#link-faults): the pure schedule
(:mod:`corral.faults.link`), the proxy on plain TCP sockets (:mod:`corral.net.link_proxy`: delay
measured, order kept, a stall holds then releases, loss as retransmission delay, live
changes), ``corral proxy`` as a process, and real realtime ``corral up`` runs of paper-sim
with one agent's links through a proxy: the agent has no TCP connection but to its proxy,
a delay shows in its UAV's control latency while the swarm converges, and a 2 s stall puts
its UAV on the plant's failsafe, takes its session down and back, and the swarm recovers.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from corral.faults.link import (
    RTO_MIN_S,
    DelayLine,
    LinkRequest,
    LinkSettings,
    Stall,
    Stalls,
    apply_request,
    parse_target,
)
from corral.net.link_proxy import ProxyThread

from conftest import PAPER, ROOT, Watcher, agent_tracking_file, process_fixture
from procs import TIMEOUT_S, pid_alive, wait_for

# -- the pure schedule ----------------------------------------------------------------------------


def test_a_delay_line_keeps_order_and_adds_the_delay():
    line = DelayLine(random.Random(1))
    settings = LinkSettings(delay_ms=50.0)
    assert [line.due(t, settings) for t in (0.0, 0.001, 0.5)] == pytest.approx([0.05, 0.051, 0.55], abs=1e-12)


def test_jitter_is_uniform_around_the_delay_and_never_reorders():
    line = DelayLine(random.Random(2))
    settings = LinkSettings(delay_ms=20.0, jitter_ms=10.0)
    arrivals = [k * 0.1 for k in range(2000)]  # far apart: no chunk waits behind another
    waits = [line.due(t, settings) - t for t in arrivals]
    assert 0.010 - 1e-12 <= min(waits) < 0.0105 and 0.0295 < max(waits) <= 0.030 + 1e-12
    assert abs(sum(waits) / len(waits) - 0.020) < 0.0005
    dense = DelayLine(random.Random(3))  # chunks 1 ms apart, jitter 10 ms: later ones wait behind
    dues = [dense.due(k * 0.001, settings) for k in range(2000)]
    assert dues == sorted(dues) and any(b - a == 0 for a, b in zip(dues, dues[1:]))


def test_jitter_wider_than_the_delay_is_floored_at_zero():
    line = DelayLine(random.Random(4))
    waits = [line.due(k, LinkSettings(delay_ms=1.0, jitter_ms=5.0)) - k for k in range(1000)]
    assert min(waits) == 0.0 and max(waits) <= 0.006


def test_loss_waits_a_retransmission_timeout_and_backs_off():
    line = DelayLine(random.Random(5))
    settings = LinkSettings(delay_ms=25.0, loss=0.2)
    rto = RTO_MIN_S + 0.050
    waits = [line.due(k * 10.0, settings) - k * 10.0 for k in range(5000)]
    once, twice = 0.025 + rto, 0.025 + 3 * rto
    assert sum(math.isclose(w, 0.025) for w in waits) == pytest.approx(5000 * 0.8, rel=0.05)
    assert sum(math.isclose(w, once) for w in waits) == pytest.approx(5000 * 0.2 * 0.8, rel=0.1)
    assert sum(math.isclose(w, twice) for w in waits) == pytest.approx(5000 * 0.04 * 0.8, rel=0.25)
    assert line.lost == pytest.approx(1000, rel=0.1)


def _departures(line: DelayLine, arrivals: list[float], settings: LinkSettings) -> list[float]:
    """Each chunk's departure, with the revisions later chunks make (as the proxy applies them)."""
    out: list[float] = []
    for t in arrivals:
        due = line.due(t, settings)
        for back, revised in enumerate(reversed(line.revised_s), start=1):
            assert revised <= out[-back]  # a later chunk only ever moves a departure earlier
            out[-back] = revised
        out.append(due)
    return out


def test_on_a_busy_line_the_next_chunk_finds_a_loss_within_a_round_trip():
    # A chunk read 5 ms after a lost one is acknowledged one round trip after it was sent;
    # two chunks later (10 ms, sooner than RACK's window of 25 ms) the loss is found, and the
    # retransmission arrives one way after: at 5 + 100 + 10 + 50 = 165 ms, not after a 300 ms
    # timeout.
    settings = LinkSettings(delay_ms=50.0, loss=0.02)
    line = DelayLine(random.Random(6))
    arrivals = [k * 0.005 for k in range(20000)]
    departures = _departures(line, arrivals, settings)
    assert departures == sorted(departures)  # order kept
    waits = [d - t for d, t in zip(departures, arrivals)]
    assert line.lost == pytest.approx(400, rel=0.15)
    found = sum(math.isclose(w, 0.165) for w in waits)
    assert found == pytest.approx(line.lost * 0.96, rel=0.1)  # (the rest: a loss behind a loss)
    assert max(waits) < 0.5
    assert sum(w > 0.2 for w in waits) < 0.01 * len(waits)  # (a loss behind a loss)


class _Scripted(random.Random):
    """Loss draws as scripted (0.0: lost, 0.9: not), for the timers' cases."""

    def __init__(self, draws: list[float]) -> None:
        super().__init__(0)
        self.draws = list(draws)

    def random(self) -> float:
        return self.draws.pop(0)


def test_a_loss_nothing_follows_waits_for_the_probe_or_the_timeout():
    settings = LinkSettings(delay_ms=50.0, loss=0.02)
    # the last of a burst, others in flight: the tail loss probe, two round trips + 2 ms
    burst = DelayLine(_Scripted([0.9] * 10 + [0.0, 0.9]))
    waits = [burst.due(k * 0.005, settings) - k * 0.005 for k in range(11)]
    assert waits[:10] == pytest.approx([0.050] * 10, abs=1e-12)
    assert waits[10] == pytest.approx(0.202 + 0.050, abs=1e-12)
    # alone on the line: the probe would wait 200 ms more (the peer's delayed ACK), so the
    # retransmission timeout, 200 ms + a round trip, comes first
    alone = DelayLine(_Scripted([0.0, 0.9]))
    assert alone.due(0.0, settings) == pytest.approx(0.300 + 0.050, abs=1e-12)


def test_stalls_hold_until_their_end_chained_and_anchored_on_the_run_clock():
    stalls = Stalls((Stall(at_s=10.0, for_s=2.0),))
    assert stalls.held_until(110.5) is None  # the run's clock is not known yet
    stalls.anchor(100.0)
    stalls.anchor(105.0)  # the first anchor stays
    assert stalls.held_until(109.9) is None and stalls.held_until(110.0) == 112.0
    assert stalls.held_until(111.9) == 112.0 and stalls.held_until(112.0) is None
    stalls.now(111.5, 1.0)  # a live stall running into the end of the scheduled one, and past it
    assert stalls.held_until(110.2) == 112.5
    assert stalls.on_run_clock(110.0) == (Stall(10.0, 2.0), Stall(11.5, 1.0))
    stalls.clear()
    assert stalls.held_until(111.0) is None


def test_requests_change_only_what_they_name_and_refuse_what_cannot_fly():
    start = LinkSettings(delay_ms=50.0, jitter_ms=5.0, stalls=(Stall(1.0, 2.0),))
    assert apply_request(start, LinkRequest(loss=0.1)) == LinkSettings(50.0, 5.0, 0.1, (Stall(1.0, 2.0),))
    assert apply_request(start, LinkRequest(clear=True, delay_ms=3.0)) == LinkSettings(delay_ms=3.0)
    for bad in (LinkRequest(delay_ms=-1.0), LinkRequest(loss=0.9), LinkRequest(jitter_ms=math.inf)):
        with pytest.raises(ValueError):
            apply_request(start, bad)
    with pytest.raises(ValueError, match="stall_s"):
        apply_request(start, LinkRequest(stall_s=0.0))


def test_targets():
    assert [parse_target(t) for t in ("agent/3", "agent/03", "plant", "recorder", "dashboard")] == [
        "agent/3",
        "agent/3",
        "plant",
        "recorder",
        "dashboard",
    ]
    for bad in ("agent", "agent/", "agent/-1", "agent/x", "plant/0", "router", "agent/3/4", ""):
        with pytest.raises(ValueError, match="a target is"):
            parse_target(bad)


# -- the proxy on plain TCP -----------------------------------------------------------------------


class Echo:
    """A TCP server on loopback that sends back what it reads, for each connection."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.eof_at: list[float] = []  # when each connection's end of stream came
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            threading.Thread(target=self._echo, args=(conn,), daemon=True).start()

    def _echo(self, conn: socket.socket) -> None:
        with conn:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            while data := conn.recv(65536):
                conn.sendall(data)
            self.eof_at.append(time.monotonic())

    def close(self) -> None:
        self.server.close()


@pytest.fixture
@process_fixture
def echo():
    server = Echo()
    yield server
    server.close()


def _connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_S)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def _round_trip_s(s: socket.socket, payload: bytes = b"ping") -> float:
    t0 = time.monotonic()
    s.sendall(payload)
    got = b""
    while len(got) < len(payload):
        got += s.recv(65536)
    assert got == payload
    return time.monotonic() - t0


@pytest.mark.process
def test_the_proxy_adds_its_delay_each_way_and_changes_it_live(echo):
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port), LinkSettings(delay_ms=30.0)) as proxy:
        with _connect(proxy.port) as s:
            rtts = sorted(_round_trip_s(s) for _ in range(20))
            assert rtts[0] >= 0.060 and rtts[10] < 0.080, rtts  # 2 x 30 ms, and what the loops add (a loaded machine)
            reply = proxy.request(LinkRequest(delay_ms=0.0))
            assert reply.accepted and reply.settings.delay_ms == 0.0
            rtts = sorted(_round_trip_s(s) for _ in range(20))
            assert rtts[10] < 0.020, rtts
            refused = proxy.request(LinkRequest(loss=2.0))
            assert not refused.accepted and "loss" in refused.reason and refused.settings.loss == 0.0
        counts = proxy.snapshot_counts()
    assert counts["connections"] == 1 and counts["up_chunks"] == counts["down_chunks"] == 40
    assert counts["up_bytes"] == 160


@pytest.mark.process
def test_jitter_and_loss_keep_every_byte_in_order(echo):
    settings = LinkSettings(delay_ms=5.0, jitter_ms=5.0, loss=0.1)
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port), settings, seed=7) as proxy, _connect(proxy.port) as s:
        sent = b"".join(b"%06d;" % k for k in range(3000))
        got = bytearray()

        def receive() -> None:
            while len(got) < len(sent):
                got.extend(s.recv(65536))

        reader = threading.Thread(target=receive)
        reader.start()
        pace = threading.Event()
        for k in range(0, len(sent), 70):  # 10 numbers a write, a write a millisecond (as chunks of their own)
            s.sendall(sent[k : k + 70])
            pace.wait(0.001)
        reader.join(TIMEOUT_S)
        counts = proxy.snapshot_counts()
    assert bytes(got) == sent
    assert counts["up_chunks"] > 100  # (the way back comes in fewer: the echo reads several chunks at once)
    assert counts["up_lost"] > 0  # some waited a retransmission, none went missing


@pytest.mark.process
def test_loss_shows_as_retransmission_delays(echo):
    settings = LinkSettings(loss=0.1)
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port), settings, seed=3) as proxy, _connect(proxy.port) as s:
        rtts = [_round_trip_s(s) for _ in range(100)]
    slow = [r for r in rtts if r >= RTO_MIN_S]
    assert 8 <= len(slow) <= 35, sorted(rtts)  # about 1 - 0.9^2 of round trips cross a loss, each way
    assert sorted(rtts)[40] < 0.020


@pytest.mark.process
def test_a_stall_holds_both_ways_then_releases_in_order(echo):
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port)) as proxy, _connect(proxy.port) as s:
        assert _round_trip_s(s) < 0.05
        reply = proxy.request(LinkRequest(stall_s=0.5))
        stalled_at = time.monotonic()
        assert reply.accepted
        s.sendall(b"one;")
        s.sendall(b"two;")
        got = b""
        while len(got) < 8:
            got += s.recv(65536)
        released = time.monotonic() - stalled_at
        assert got == b"one;two;"
        assert 0.5 <= released < 0.7, released
        assert _round_trip_s(s) < 0.05  # the link works again
        counts = proxy.snapshot_counts()
    assert counts["up_stalled_chunks"] >= 1


@pytest.mark.process
def test_a_scheduled_stall_starts_on_the_run_clock(echo):
    settings = LinkSettings(stalls=(Stall(at_s=0.4, for_s=0.3),))
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port), settings) as proxy, _connect(proxy.port) as s:
        assert _round_trip_s(s) < 0.05  # not anchored yet: nothing is held
        zero = time.monotonic()
        proxy.anchor(zero)
        wait_for(lambda: proxy.run_clock_s() is not None, what="the anchor")
        assert _round_trip_s(s) < 0.05
        threading.Event().wait(max(0.0, zero + 0.45 - time.monotonic()))  # (inside the stall, by the clock)
        rtt = _round_trip_s(s)
        done = time.monotonic() - zero
        assert 0.7 <= done < 0.9 and rtt >= 0.2, (done, rtt)


@pytest.mark.process
def test_an_end_of_stream_follows_the_data_and_a_missing_upstream_is_refused(echo):
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", echo.port), LinkSettings(delay_ms=100.0)) as proxy:
        with _connect(proxy.port) as s:
            s.sendall(b"bye")
            closed_at = time.monotonic()
            s.shutdown(socket.SHUT_WR)
            got = b""
            while chunk := s.recv(65536):
                got += chunk
            assert got == b"bye"
        wait_for(lambda: echo.eof_at, what="the end of stream at the server")
        assert echo.eof_at[0] - closed_at >= 0.1
    nobody = socket.create_server(("127.0.0.1", 0))
    port = nobody.getsockname()[1]
    nobody.close()
    with ProxyThread(("127.0.0.1", 0), ("127.0.0.1", port)) as proxy, _connect(proxy.port) as s:
        assert s.recv(1) == b""  # closed at once
        wait_for(lambda: proxy.counts["refused"] == 1, what="the refusal counted")


@pytest.mark.process
def test_corral_proxy_process_forwards_with_its_delay_and_writes_its_counts(echo, tmp_path):
    counts = tmp_path / "proxy.json"
    argv = [sys.executable, "-m", "corral", "proxy", "--upstream", f"tcp/127.0.0.1:{echo.port}"]
    proc = subprocess.Popen(
        [*argv, "--delay-ms", "20", "--counts-out", str(counts)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("corral proxy listening on tcp/127.0.0.1:"), line
        port = int(line.rsplit(":", 1)[1])
        with _connect(port) as s:
            rtts = sorted(_round_trip_s(s) for _ in range(10))
        assert rtts[0] >= 0.040 and rtts[5] < 0.060, rtts
    finally:
        proc.terminate()
        assert proc.wait(TIMEOUT_S) == 0
    assert json.loads(counts.read_text())["up_chunks"] == 10


# -- real corral up runs --------------------------------------------------------------------------


def _tcp_table(pid: int) -> dict[int, tuple[str, tuple[str, int], tuple[str, int]]]:
    """Every TCP socket of the network namespace ``pid`` is in: inode -> (state, local, remote)."""
    states = {"01": "ESTABLISHED", "0A": "LISTEN"}
    out = {}
    for name in ("tcp", "tcp6"):
        lines = Path(f"/proc/{pid}/net/{name}").read_text().splitlines()[1:]
        for line in lines:
            f = line.split()
            out[int(f[9])] = (states.get(f[3], f[3]), _address(f[1]), _address(f[2]))
    return out


def _address(text: str) -> tuple[str, int]:
    host, port = text.split(":")
    raw = bytes.fromhex(host)
    words = b"".join(raw[k : k + 4][::-1] for k in range(0, len(raw), 4))  # each 32-bit word is little-endian
    if len(words) == 16 and words[:12] == b"\0" * 10 + b"\xff\xff":
        words = words[12:]  # IPv4 mapped into IPv6
    return socket.inet_ntop(socket.AF_INET if len(words) == 4 else socket.AF_INET6, words), int(port, 16)


def tcp_connections(pid: int) -> list[tuple[str, tuple[str, int], tuple[str, int]]]:
    """The TCP sockets that process ``pid`` holds (its file descriptors' socket inodes looked
    up in /proc/<pid>/net/tcp and tcp6): (state, local, remote)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except FileNotFoundError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    table = _tcp_table(pid)
    return [table[i] for i in inodes if i in table]


def _run_json(up) -> dict:
    return json.loads((up.run_dir / "run.json").read_text())


def _pid(up, role: str, ident) -> int:
    return next(p["pid"] for p in _run_json(up)["processes"] if p["role"] == role and p["id"] == ident)


def _link(up, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "corral", "link", str(up.run_dir), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


def _attitude_mode(tmp_path: Path) -> Path:
    """paper-sim with attitude commands: the plant's onboard attitude loop closes at the
    vehicle, the network carries set-points (as a Crazyflie's offboard position loop does)."""
    text = PAPER.read_text()
    assert 'mode = "torque"' in text
    path = tmp_path / "paper-sim-attitude.toml"
    path.write_text(text.replace('mode = "torque"', 'mode = "attitude"'))
    return path


def test_a_delayed_agent_talks_only_through_its_proxy_and_its_latency_rises(up_factory, tmp_path):
    """20 ms each way on agent 3, attitude mode (paper-sim's torque mode, whose attitude loop
    crosses the network, flipped the delayed UAV at 15 ms each way: docs/design.md#link-faults)."""
    scenario = _attitude_mode(tmp_path)
    up = up_factory("--clock", "realtime", "--duration", "15", "--link-delay-ms", "agent/3=20", scenario=scenario)
    info = _run_json(up)
    proxy_port = int(info["link_faults"]["agent/3"]["endpoint"].rsplit(":", 1)[1])
    watch = Watcher(info["router"], info["swarm"], scenario)
    try:
        wait_for(lambda: watch.tick > 300, what="3 s of flight (every peer link made)")
        faulted = tcp_connections(_pid(up, "agent", 3))
        assert faulted and all(
            state == "ESTABLISHED" and remote == ("127.0.0.1", proxy_port) for state, _, remote in faulted
        ), faulted
        peer = tcp_connections(_pid(up, "agent", 2))  # the check can fail: a peer listens and links to others
        router_port = int(info["router"].rsplit(":", 1)[1])
        assert any(state == "LISTEN" for state, _, _ in peer)
        assert any(state == "ESTABLISHED" and remote[1] != router_port for state, _, remote in peer), peer
        mine = {local for _, local, _ in faulted}
        for role, ident in (("plant", 0), ("agent", 1), ("agent", 2), ("agent", 4)):
            assert not any(remote in mine for _, _, remote in tcp_connections(_pid(up, role, ident)))
        shown = _link(up, "agent/3", "--json")
        assert shown.returncode == 0, shown.stderr
        reply = json.loads(shown.stdout)
        assert reply["settings"]["delay_ms"] == 20.0 and reply["counts"]["connections"] == 1
        assert 2.0 < reply["run_clock_s"] < 20.0  # on the plant's clock, about watch.tick / 100
        other = _link(up, "agent/2")  # (only asked: no proxy is started for it)
        assert other.returncode == 0 and other.stdout == "agent/2 has no link proxy: its link is clean\n", other
    finally:
        watch.close()
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and s["final_spread_m"] < 0.05 and not s["flipped"]
    latency = {uid: u["control_latency_us"]["p50"] for uid, u in s["uav"].items()}
    assert latency["3"] >= 40_000, latency  # its state out and its command back, 20 ms each
    assert all(latency[u] < 10_000 for u in ("1", "2", "4")), latency
    assert s["processes"]["proxy-agent-3"]["up_chunks"] > 1000
    assert not any(pid_alive(p) for p in up.pids())


@pytest.mark.parametrize("delay_ms", [20, 50])
def test_torque_mode_under_delay_flies_the_late_torque_as_its_setpoint_onboard_and_converges(
    up_factory, tmp_path, delay_ms
):
    """paper-sim as shipped (torque mode): 20 and 50 ms each way on agent 3 once flipped UAV 3
    or held it on the failsafe throughout (docs/design.md#link-faults). Now the plant flies
    its late torques as the attitude set-points they carry (the watchdog's onboard step), the
    agent commands for its state predicted over the measured delay, and the swarm converges.
    The issue's bound on the steps below: at most 1 % of ticks (here 15 of 1500). Tracking on
    the agent (tracking onboard, the default, sends no torque: tests/test_link_faults.py's
    jitter-and-loss tests)."""
    scenario = agent_tracking_file(tmp_path)
    up = up_factory(
        "--clock", "realtime", "--duration", "15", "--link-delay-ms", f"agent/3={delay_ms}", scenario=scenario
    )
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and not s["flipped"] and s["final_spread_m"] < 0.05, s["final_spread_m"]
    steps = s["uav"]["3"]["watchdog_ticks"]
    assert steps.get("onboard", 0) > 1200 and steps.get("fly", 0) == 0, steps  # every late torque flown onboard
    # never held nor landed; a tick on its set-point (a command 0.1 s late: a loaded machine) at most 1 %
    assert not {"hold-position", "land"} & set(steps) and steps.get("hold-setpoint", 0) <= 15, steps
    assert s["uav"]["3"]["command_delay_s"] >= 2 * delay_ms / 1e3  # the round trip the agent predicts over
    # The delay stays with UAV 3: the others' commands are a loop's age (the median), they are
    # never on a failsafe step, and they fly their torques on most ticks. (Not on all: on a
    # loaded machine a torque of theirs is sometimes over torque_age_s and flown onboard, as
    # designed; the full suite on 2 cores measured 1387 of 1500 ticks on fly, 112 onboard.)
    for uid in ("1", "2", "4"):
        others = s["uav"][uid]["watchdog_ticks"]
        assert s["uav"][uid]["command_delay_s"] < 0.03, (uid, others)
        assert set(others) <= {"waiting", "fly", "onboard"} and others.get("fly", 0) > 1000, (uid, others)
    assert s["processes"]["plant"]["rejected"] == {}


def test_a_target_behind_a_slow_link_gets_a_lease_of_four_one_way_delays():
    """Zenoh drops a link silent for its lease, and a new link's first keep-alive comes a round
    trip and a quarter lease after it opened: through 500 ms each way the 1 s lease dropped
    every link in its first second. corral up gives such a target --lease-ms; a lossy one
    three times as long (a loss holds the line a round trip and more)."""
    from corral.up.proxies import Proxies, lease_ms_of

    assert lease_ms_of(LinkSettings(delay_ms=500.0)) == 2000
    assert lease_ms_of(LinkSettings(delay_ms=200.0, jitter_ms=60.0)) == 1040
    assert lease_ms_of(LinkSettings(delay_ms=200.0, jitter_ms=50.0)) is None  # 1 s: the default holds
    assert lease_ms_of(LinkSettings(delay_ms=100.0, jitter_ms=30.0, loss=0.02)) == 3000  # a loss holds the line
    assert lease_ms_of(LinkSettings(delay_ms=500.0, loss=0.01)) == 6000
    proxies = Proxies({"agent/3": LinkSettings(delay_ms=500.0)}, swarm="s", run_dir=Path("."))
    proxies.router, proxies.endpoints = "tcp/127.0.0.1:7447", {"agent/3": "tcp/127.0.0.1:9000"}
    args = ["--connect", "tcp/127.0.0.1:7447", "--swarm", "s"]
    assert proxies.net_args("agent/3", args) == [
        "--connect", "tcp/127.0.0.1:9000", "--swarm", "s", "--mode", "client", "--lease-ms", "2000",
    ]  # fmt: skip
    assert proxies.net_args("agent/1", args) == args


def _every_agent(flag: str, value: float) -> list[str]:
    return [a for uid in (1, 2, 3, 4) for a in (flag, f"agent/{uid}={value:g}")]


HOLDS = ("hold-setpoint", "hold-position", "land")  # the watchdog's steps for a silence


@pytest.mark.parametrize(
    ("delay_ms", "jitter_ms", "loss", "duration_s"),
    [(100, 30, 0.02, 30), (200, 50, 0.01, 60)],
    ids=["100+-30ms-2%", "200+-50ms-1%"],
)
def test_a_radio_grade_link_on_every_agent_is_flown_not_held(up_factory, delay_ms, jitter_ms, loss, duration_s):
    """paper-sim as shipped (tracking onboard): jitter and loss on every agent's link. Tracking
    on the agent held each UAV for a third of the run at 100 +- 30 ms with 2 % loss and never
    converged at 200 +- 50 ms with 1 % (the first onboard tracking, whose own term of (3a) came
    back over the link, oscillated into the ceiling there). Now the vehicle flies the newest
    sums between packets: consensus, 0 violations, no flip, and no tick on a hold step after
    the first second (the issue's bound: 2 %); the verdict says no point is predicted."""
    argv = ["--clock", "realtime", "--duration", str(duration_s)]
    argv += _every_agent("--link-delay-ms", delay_ms) + _every_agent("--link-jitter-ms", jitter_ms)
    up = up_factory(*argv, *_every_agent("--link-loss", loss))
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and not s["flipped"] and s["final_spread_m"] < 0.05, s["verdict"]
    assert isinstance(s["time_to_consensus_s"], float), s["verdict"]
    ticks = round(duration_s * 100)
    for uid, u in s["uav"].items():
        steps = u["watchdog_ticks"]
        assert steps.get("waiting", 0) <= 100, (uid, steps)  # the first round trip, within the first second
        assert sum(steps.get(k, 0) for k in HOLDS) <= 0.02 * ticks, (uid, steps)
    assert "no point predicted (jitter, loss or a stall on a link" in s["verdict"], s["verdict"]
    assert s["rejected"] == {}, s["rejected"]


@pytest.mark.parametrize("delay_ms", [100, 200])
def test_under_a_constant_link_delay_the_swarm_lands_where_corral_check_predicts(up_factory, delay_ms):
    """The link delays the neighbours' terms of (3) by four times its delay and moves the point
    as edge delays do; corral check --link-delay-ms flies that in one process and says where
    it lands, and corral up's verdict measures the shift from it. Within 1 cm (the issue's
    bound; measured here 0.2 mm: what the wall clock adds is a millisecond per hop)."""
    check = subprocess.run(
        [sys.executable, "-m", "corral", "check", str(PAPER), "--link-delay-ms", str(delay_ms), "--json", "--no-shift"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert check.returncode == 0, check.stderr
    landed = json.loads(check.stdout)["link_delay"]["landed"]
    zero = json.loads(check.stdout)["predicted_consensus_beta_m"]
    assert landed["estimated"] and landed["shift_m"] > 0.5  # the delay moves the point, far
    up = up_factory("--clock", "realtime", "--duration", "30", *_every_agent("--link-delay-ms", delay_ms))
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and not s["flipped"] and isinstance(s["time_to_consensus_s"], float), s["verdict"]
    assert math.dist(s["final_consensus_beta_m"], landed["landed_beta_m"]) < 0.01, (s["verdict"], landed)
    assert s["predicted_consensus_beta_m"] != zero and s["consensus_shift_m"] < 0.01, s["verdict"]
    assert f"m from the predicted point (for {delay_ms} ms each way on the links of agents 1, 2, 3, 4)" in s["verdict"]
    for u in s["uav"].values():
        assert set(u["watchdog_ticks"]) == {"waiting", "fly"}, u["watchdog_ticks"]  # a constant delay holds nothing


@pytest.mark.process
def test_corral_faults_realtime_sweeps_link_delay_against_the_margins(tmp_path):
    """Two levels of a realtime link sweep, short: a row each from its own corral up, the
    watchdog's steps, the margins of corral check beside them, and the figure. Tracking on
    the agent, whose position loop the link delays (the margins are its)."""
    figure = tmp_path / "sweep.png"
    scenario = agent_tracking_file(tmp_path)
    argv = [sys.executable, "-m", "corral", "faults", str(scenario), "--realtime", "--sweep", "link-delay-ms=0,50"]
    done = subprocess.run(
        [*argv, "--duration", "6", "--json", "--plot", str(figure)], capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert [r["level"] for r in out["rows"]] == [{"link-delay-ms": 0.0}, {"link-delay-ms": 50.0}]
    fast, slow = out["rows"]
    assert all(r["violations"] == 0 and r["flipped"] == {} and r["error"] is None for r in out["rows"])
    assert all(
        r["ground_contact"] == {} and not r["flight_failed"] and r["verdict"].startswith("ok: ") for r in out["rows"]
    )
    assert out["flight_failed"] is False and out["verdict"].startswith("ok: every level flew safely")
    assert done.stderr.strip().splitlines()[-1] == out["verdict"]  # the last line
    assert fast["watchdog_ticks"].get("fly", 0) > slow["watchdog_ticks"].get("fly", 0)
    assert slow["watchdog_ticks"]["onboard"] > 2000 and slow["command_delay_s"] >= 0.1  # 4 UAVs, 6 s
    assert slow["latency_p50_ms"] >= 100.0 > fast["latency_p50_ms"]
    assert out["margin_each_way_ms"]["without_prediction"] < 100.0 < out["margin_each_way_ms"]["with_prediction"]
    from PIL import Image

    assert Image.open(figure).size == (1320, 495)


def test_a_realtime_level_whose_flight_failed_is_judged_from_its_summary_not_taken_for_a_crash(monkeypatch, capsys):
    """corral up exits 3 on a failed flight: the sweep reads that level's summary (a flip,
    here), names it in its last line and exits 3; a level whose corral up exits 1 did not
    finish. (corral up itself is replaced by a fake that writes the summaries.)"""
    from argparse import Namespace

    import msgspec

    from corral.exit_codes import EXIT_FLIGHT_FAILED
    from corral.scenario import load
    from corral.summary import RunSummary, UavResult
    from corral.sweeps import link
    from corral.verdict import judged

    def summary(flipped_at_s):
        uav = {
            "2": UavResult(
                (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 0.0, flipped=flipped_at_s is not None, flipped_at_s=flipped_at_s
            )
        }
        done = flipped_at_s is None
        s = RunSummary(
            "paper-sim", "up", "mujoco", "realtime", 1, None, sim_time_s=6.0, final_spread_m=0.001 if done else 2.0,
            time_to_consensus_s=6.5 if done else None, violations=0, uav=uav,
        )  # fmt: skip
        return judged(s, 0.01)

    exits = {"0": 0, "200": EXIT_FLIGHT_FAILED, "500": 1}

    def fake_up(argv, **_):
        ms = argv[argv.index("--link-delay-ms") + 1].split("=")[1] if "--link-delay-ms" in argv else "0"
        if exits[ms] != 1:  # (a run that did not finish leaves no summary)
            path = Path(argv[argv.index("--summary") + 1])
            path.write_bytes(msgspec.json.encode(summary(None if ms == "0" else 3.1)))
        return subprocess.CompletedProcess(argv, exits[ms], "", f"corral up: ended with {exits[ms]}\n")

    monkeypatch.setattr(link.subprocess, "run", fake_up)
    args = Namespace(
        scenario=str(PAPER), duration=6.0, sweep=[("link-delay-ms", (0.0, 200.0))], tolerance=False, plot=None,
        json=False,
    )  # fmt: skip
    assert link.main(args, load(PAPER)) == EXIT_FLIGHT_FAILED
    out, err = capsys.readouterr()
    assert out.strip().splitlines()[-1] == (  # (the verdict: stdout, the sweep's result)
        "FAILED: at link-delay-ms=200: UAV 2 flipped at 3.10 s; "
        "consensus at link-delay-ms=0, none within 6.0 s at link-delay-ms=200"
    )
    rows = out.strip().splitlines()[1:3]
    assert rows[0].split()[-1] == "ok" and rows[1].split()[-1] == "FAILED" and "UAV 2 at 3.10 s" in rows[1], rows
    args.sweep = [("link-delay-ms", (0.0, 500.0))]
    assert link.main(args, load(PAPER)) == 1  # a process failed: as corral up's exit status
    out, err = capsys.readouterr()
    assert out.strip().splitlines()[-1] == (
        "FAILED: at link-delay-ms=500: the run did not finish (corral up: ended with 1); consensus at link-delay-ms=0"
    )
    assert "did not finish: corral up: ended with 1" in out


def test_a_two_second_stall_puts_the_uav_on_the_failsafe_and_the_swarm_recovers(up_factory):
    up = up_factory("--clock", "realtime", "--duration", "17", "--link-stall", "agent/3=5:2")
    info = _run_json(up)
    watch = Watcher(info["router"], info["swarm"])
    try:
        wait_for(lambda: watch.has("alive/agent/3") and watch.tick > 400, what="4 s of flight")
        assert "5.0 s for 2 s" in _link(up, "agent/3").stdout
        # the stall outlasts the 1 s link lease: the router drops the agent's session, which
        # comes back through the proxy when the stall ends
        wait_for(lambda: not watch.has("alive/agent/3"), timeout_s=5.0, what="agent 3's session to drop")
        gone_at = watch.tick
        wait_for(lambda: watch.has("alive/agent/3"), timeout_s=5.0, what="agent 3 back")
        assert 500 < gone_at < 700 and watch.tick >= 650, (gone_at, watch.tick)  # (the plant may lag the wall)
    finally:
        watch.close()
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    failsafe = {uid: u["failsafe_ticks"] for uid, u in s["uav"].items()}
    # 2 s less the 1 s the vehicle flies its last reference (reference_horizon_s, tracking
    # onboard); the others only where a loaded machine's latency spikes pass it (none on an
    # idle one), and UAV 3 has those too
    others = max(failsafe[u] for u in ("1", "2", "4"))
    assert failsafe["3"] - others >= 70 and failsafe["3"] <= 160 + others, failsafe
    assert s["violations"] == 0 and s["final_spread_m"] < 0.05 and not s["flipped"]
    # agent 3's clock stood still for the stall: the plant's jump and agent 2's shares ahead of it
    # are out of sync, not rejected
    assert s["rejected"] == {}, (s["rejected"], s["out_of_sync"])
    assert set(s["out_of_sync"]) <= {"uav/3/state", "uav/2/share"}, s["out_of_sync"]
    proxy = s["processes"]["proxy-agent-3"]
    assert proxy["connections"] == 2 and proxy["up_stalled_chunks"] > 0 and proxy["down_stalled_chunks"] > 0


@pytest.mark.process
def test_corral_link_says_when_no_proxy_answers(tmp_path):
    nobody = socket.create_server(("127.0.0.1", 0))
    port = nobody.getsockname()[1]
    nobody.close()
    run = {"router": f"tcp/127.0.0.1:{port}", "swarm": "gone", "link_faults": {"agent/1": {"endpoint": None}}}
    (tmp_path / "run.json").write_text(json.dumps(run))
    done = subprocess.run(
        [sys.executable, "-m", "corral", "link", str(tmp_path), "agent/1", "--delay-ms", "5"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "corral link: error: argument RUN-DIR: no supervisor answered" in done.stderr, done.stderr


def test_a_link_delay_on_an_agent_without_a_proxy_starts_one_and_its_uav_stays_in_the_box(up_factory):
    """No --link-* at the start: corral link gives agent 2 a proxy during the run and restarts
    it behind it (fault/link, corral/up/link_faults.py); UAV 2's command delay rises to the
    round trip, the others' do not, and the restart keeps the UAV in the box."""
    up = up_factory("--clock", "realtime", "--duration", "25")
    info = _run_json(up)
    assert info.get("link_faults", {}) == {}
    watch = Watcher(info["router"], info["swarm"])
    try:
        wait_for(lambda: watch.tick > 300, what="3 s of flight")
        old_pid = _pid(up, "agent", 2)
        set_ = _link(up, "agent/2", "--delay-ms", "100")
        assert set_.returncode == 0, (set_.stdout, set_.stderr)
        assert set_.stdout.startswith("started a link proxy for agent/2 and restarted agent/2: pid "), set_.stdout
        assert "agent/2: delay 100 ms" in set_.stdout
        assert _pid(up, "agent", 2) != old_pid and not pid_alive(old_pid)
        links = _run_json(up)["link_faults"]
        assert list(links) == ["agent/2"] and links["agent/2"]["settings"]["delay_ms"] == 100.0
        shown = json.loads(_link(up, "agent/2", "--json").stdout)  # now forwarded to its proxy
        assert shown["accepted"] and shown["settings"]["delay_ms"] == 100.0 and shown["counts"]["connections"] >= 1
        plant = _link(up, "plant", "--delay-ms", "5")
        assert plant.returncode == 1 and "only an agent's can be started during a run" in plant.stdout, plant
        bad = _link(up, "agent/3", "--delay-ms", "-1")  # the command line's refusal first
        assert bad.returncode == 2 and "--delay-ms" in bad.stderr
    finally:
        watch.close()
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    delay = {uid: u["command_delay_s"] for uid, u in s["uav"].items()}
    assert delay["2"] >= 0.18 and all(delay[u] < 0.1 for u in ("1", "3", "4")), delay
    assert s["uav"]["2"]["control_latency_us"]["p99"] >= 150_000  # (p50: how much of the run was delayed)
    assert s["violations"] == 0 and not s["flipped"], s.get("verdict")
    assert [(f["action"], f["process"]) for f in s["process_faults"]] == [("restart", "agent/2")]
    assert [r["process"] for r in s["restarts"]] == ["agent/2"] and s["failures"] == []
    assert s["processes"]["proxy-agent-2"]["up_chunks"] > 500 and s["processes"]["proxy-agent-2"]["changes"] == 0
    assert s["predicted_for"] == "a link changed during the run (corral link)"
    assert not any(pid_alive(p) for p in up.pids())


# -- the README's example -------------------------------------------------------------------------


def _example_lines(page: str) -> list[str]:
    text = (ROOT / page).read_text()
    return [x for x in text.splitlines() if x.startswith("corral up ") and "--link-stall" in x]


def _readme_example() -> list[str]:
    """The README's link-fault example, as written (its line in a code block)."""
    import shlex

    lines = _example_lines("README.md")
    assert len(lines) == 1, lines
    return shlex.split(lines[0])[1:]


def test_the_fault_page_shows_the_readme_example_as_written():
    """docs/faults.md tells the same flight in full: the same command, character for character."""
    assert _example_lines("docs/faults.md") == _example_lines("README.md")


def _fly_example(tmp_path: Path, argv: list[str]) -> tuple[int, str, dict]:
    summary = tmp_path / "summary.json"
    done = subprocess.run(
        [sys.executable, "-m", "corral", *argv, "--run-dir", str(tmp_path / "run"), "--summary", str(summary)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    return (
        done.returncode,
        done.stdout.strip().splitlines()[-1],
        json.loads(summary.read_text()),
    )  # (stdout: the result)


@pytest.mark.process
def test_the_readme_link_fault_example_as_written_ends_with_its_verdict(tmp_path):
    """The shipped vehicle flies its last reference for 1 s of the 2 s stall (reference_horizon_s)
    and rides the rest out on its failsafe: the last line says so, with the failsafe's time,
    and the flight did not fail (exit 0), as the README says."""
    argv = _readme_example()
    assert argv[:2] == ["up", "topologies/paper-sim.toml"]
    code, last, s = _fly_example(tmp_path, argv)
    assert last.startswith("corral up: 15.0 s simulated; ok: 0 violations, failsafe "), last
    assert code == 0 and s["verdict"] in last and s["flight_failed"] is False
    failsafe_s = float(last.split("failsafe ")[1].split(" s")[0])
    assert 0.9 <= failsafe_s <= 2.0, last  # the 2 s stall less the 1 s horizon, and the session's return


@pytest.mark.process
def test_the_readme_example_on_a_vehicle_without_its_protections_names_the_flip_and_exits_3(tmp_path):
    """Not the product: the same command on paper-sim tracked on the agent, with the delay
    prediction off and torques flown however old (as corral flew before its watchdog had an
    onboard step and its vehicles their own loops); UAV 3
    flips. The last line names the flip (UAV and time) and any ground contact, the exit
    status is the failed flight's."""
    text = (ROOT / "topologies" / "paper-sim.toml").read_text()
    bare = text.replace(
        'mode = "torque"',
        'mode = "torque"\ntracking = "agent"\ndelay_prediction = "off"\n\n[failsafe]\ntorque_age_s = 1.0',
    )
    assert bare != text
    scenario = tmp_path / "paper-sim-bare.toml"
    scenario.write_text(bare)
    argv = _readme_example()
    argv[1] = str(scenario)
    code, last, s = _fly_example(tmp_path, argv)
    assert code == 3 and s["flight_failed"] is True and s["verdict"] in last, last
    assert "FAILED: UAV 3 flipped at " in last and s["uav"]["3"]["flipped"] is True
    flipped_at_s = s["uav"]["3"]["flipped_at_s"]
    assert f"UAV 3 flipped at {flipped_at_s:.2f} s" in last
    touching = [uid for uid, u in s["uav"].items() if u["ground_contact"] is not None]
    assert ("at the box's floor from" in last) == bool(touching), (last, touching)

"""Hostile input on an open swarm (no ``--secure``): a Zenoh client that is not part of corral
puts the attacks of issue 10 on the wire of a real ``corral up`` (router, plant, agents).

- a torque command on ``uav/2/cmd`` stamped with tick 10^9 (zero thrust, and hover thrust);
- the same with NaN thrust and torque;
- shares with p-bar = 10^9 on ``uav/1/share`` (UAV 2 hears UAV 1).

Every receiver validates (corral.validate), so in lockstep the run equals the undisturbed
one to 1e-9 (``corral sim``, which lockstep ``corral up`` reproduces exactly), and in
realtime, under a flood of all three at ten times the control rate, no tick flies on the
failsafe and the consensus stays within 1 cm of where the swarm had gathered before it. The summary
counts what was dropped, per key and reason.
"""

from __future__ import annotations

import json
import math
import threading

import pytest
import zenoh

from corral import keys
from corral.codec import decoder, encode
from corral.commands.edit import send
from corral.config import initial_config
from corral.messages import Pause, Share, Status, TorqueCommand
from corral.metrics import spread
from corral.net.plant_states import ask_states
from corral.net.receive import Counts
from corral.net.session import client_config
from corral.scenario import load
from corral.sim.runner import run
from corral.swarm import SwarmView

from conftest import PAPER, Watcher
from procs import wait_for

LOCKSTEP_S = 60.0  # simulated: about 1-2 s of wall time here
REALTIME_S = 20.0  # paper-sim is together (spread < 5 mm) after about 8 s; the flood has the rest


def attack_messages(swarm: str, attack: str) -> list[tuple[str, bytes]]:
    """(key, payload) of one round of ``attack``."""
    big = 1e9
    if attack == "future-tick command":
        return [
            (keys.cmd(swarm, 2), encode(TorqueCommand(10**9, 0.0, (0.0, 0.0, 0.0)))),
            (keys.cmd(swarm, 2), encode(TorqueCommand(10**9, 0.3, (0.0, 0.0, 0.0)))),  # plausible thrust
        ]
    if attack == "NaN command":
        return [(keys.cmd(swarm, 2), encode(TorqueCommand(10, math.nan, (math.nan, math.nan, math.nan))))]
    if attack == "huge shares":
        return [(keys.share(swarm, 1), encode(Share(10, 0.1, (big, big, big), (big, big, big), 0.0, 0.0)))]
    raise ValueError(attack)


class Attacker:
    """A foreign client that puts ``messages`` round after round, ``rate_hz`` rounds a
    second, until :meth:`stop` (the rate is paced on an Event's timeout, not a sleep used
    to synchronise anything)."""

    def __init__(self, router: str, messages: list[tuple[str, bytes]], rate_hz: float) -> None:
        self.session = zenoh.open(client_config(router))
        self.messages, self.period_s = messages, 1.0 / rate_hz
        self.done = threading.Event()
        self.rounds = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.done.is_set():
            for key, payload in self.messages:
                self.session.put(key, payload)
            self.rounds += 1
            self.done.wait(self.period_s)

    def stop(self) -> None:
        self.done.set()
        self.thread.join(5.0)
        self.session.close()


def dropped(summary: dict, key: str) -> int:
    return sum(summary["rejected"].get(key, {}).values())


@pytest.mark.parametrize("attack", ["future-tick command", "NaN command", "huge shares"])
def test_an_attack_in_lockstep_changes_nothing(up_factory, attack):
    """The attack starts at a known point, not in a race with the run's end (a lockstep run of
    60 s can take a second of wall time): the run is paused at tick 5 or later, the attack
    starts, the run resumes once a process's status counts a message of it dropped, and the
    attack goes on to the run's end."""
    up = up_factory("--clock", "lockstep", "--duration", str(LOCKSTEP_S))
    swarm, router = up.info["swarm"], up.info["router"]
    key = keys.relative(swarm, attack_messages(swarm, attack)[0][0])
    watch = Watcher(router, swarm)
    dropping: list[str] = []  # the processes whose status counts the attack's key dropped
    decode = decoder(Status)

    def on_status(sample) -> None:
        status = decode(sample.payload.to_bytes())
        if type(status) is Status and sum(status.rejected.get(key, {}).values()) > 0:
            dropping.append(f"{status.role}/{status.ident}")

    try:
        watch.session.declare_subscriber(keys.status(swarm, "*", "*"), on_status)
        wait_for(lambda: watch.tick > 5, what="states")
        assert send(router, swarm, Pause(True)).accepted
        attacker = Attacker(router, attack_messages(swarm, attack), rate_hz=100.0)
        try:
            wait_for(lambda: dropping, what=f"a status counting {key} dropped")
            assert send(router, swarm, Pause(False)).accepted
            rounds = attacker.rounds
            wait_for(lambda: attacker.rounds > rounds + 10, what="the attack going on after the resume")
            code, err = up.finish()
        finally:
            attacker.stop()
    finally:
        watch.close()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert dropped(s, key) > 0, s["rejected"]  # the attack landed
    assert s["violations"] == 0
    undisturbed = run(load(PAPER), plant="mujoco", duration_s=LOCKSTEP_S)
    for uid, uav in undisturbed.uav.items():
        got = s["uav"][uid]["final_position_m"]
        assert max(abs(a - b) for a, b in zip(got, uav.final_position_m)) <= 1e-9, uid


def test_a_flood_of_every_attack_in_realtime_changes_nothing(up_factory):
    """Realtime runs are not reproducible to the millimetre: which share reaches an agent first
    during the transient is a race, and it moves the consensus point (two undisturbed
    paper-sim runs measured here end about 1 cm apart, in two modes). So the reference is the
    run's own consensus: the flood starts once the swarm is together, and the consensus must
    stay within 1 cm of where it was, with 0 violations and no tick more on the failsafe."""
    scenario = load(PAPER)
    up = up_factory("--clock", "realtime", "--duration", str(REALTIME_S))
    swarm = up.info["swarm"]
    view = SwarmView(scenario.ids, initial_config(scenario))
    session = zenoh.open(client_config(up.info["router"]))
    messages = [m for a in ("future-tick command", "NaN command", "huge shares") for m in attack_messages(swarm, a)]
    together: list[list[float]] = []

    def consensus_now() -> bool:
        states = ask_states(session, swarm, timeout_s=1.0, counts=Counts())
        if not states or states[0].t_s < 2.0:
            return False
        betas = [view.beta(uid, st) for uid, st in zip(scenario.ids, states)]
        if spread(betas) > 0.005:
            return False
        together.append([sum(b[k] for b in betas) / len(betas) for k in range(3)])
        return True

    try:
        wait_for(consensus_now, timeout_s=REALTIME_S, what="the swarm to reach consensus")
        attacker = Attacker(up.info["router"], messages, rate_hz=1000.0)  # 10x the control rate, per key
        try:
            code, err = up.finish()
        finally:
            attacker.stop()
    finally:
        session.close()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert dropped(s, keys.relative(swarm, keys.cmd(swarm, 2))) > 1000, s["rejected"]
    assert dropped(s, keys.relative(swarm, keys.share(swarm, 1))) > 1000, s["rejected"]
    assert s["violations"] == 0
    assert s["processes"]["plant"]["failsafe_ticks"] <= 1  # no control loop was late (tick 0 flies it)
    shift = math.dist(s["final_consensus_beta_m"], together[0])
    assert shift < 0.01, (s["final_consensus_beta_m"], together[0])

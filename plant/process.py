"""``corral plant``: the MuJoCo plant as its own OS process on Zenoh, and the clock.

Reads   ``uav/<i>/cmd`` for every UAV, ``config``; liveliness ``alive/agent/*``.
Writes  ``uav/<i>/state`` for every UAV, ``status/plant/0`` (1 Hz); liveliness ``alive/plant/0``.
Answers ``plant/states`` (a queryable): the current state of every UAV (its tick's, paused or not).

lockstep: publish every state of tick k, wait for every command answering tick k
  (re-sending the states every ``RESEND_S`` while some are missing, so a message lost at
  start-up cannot stall the run), then step. After ``GIVE_UP_S`` a UAV without a command
  gets the failsafe and the tick is counted as late. Reproduces ``corral sim`` exactly.
realtime: paced on the wall clock; each tick applies the latest command of each UAV
  (zero-order hold); a UAV whose newest command answers a state older than
  ``STALE_S`` is held level at hover thrust (failsafe) until commands come again.

Every state carries the configuration version the plant adopted at that tick. The plant
keeps the run's metrics (spread, margin, violations) and, at the end, writes its part of
the summary, including the control latency: from publishing a state to receiving the
command that answers it, on the plant's own clock.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from array import array
from pathlib import Path
from typing import Any, Optional, Sequence

import msgspec
import zenoh

from agents.controller import bounds_of
from corral import keys
from corral.config import Config, initial_config, offset_for_time
from corral.messages import AttitudeCommand, Codec, RunControl, State, StateSnapshot, Status
from corral.metrics import SwarmMetrics
from corral.offsets import offset_at
from corral.rotation import euler_from_quat
from corral.scenario import load
from corral.zenoh_config import node_config, use_loop_runtime
from plant.mujoco_plant import MujocoPlant

RESEND_S = 0.5
GIVE_UP_S = 10.0
STALE_S = 0.1
START_TIMEOUT_S = 60.0


def percentile(values: Sequence[float], q: float) -> Optional[float]:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


class PlantNode:
    def __init__(self, scenario_path: str, *, router: str, swarm: str, clock: str, peer: bool = True) -> None:
        self.scenario = load(scenario_path)
        self.ids = self.scenario.ids
        self.index = {uid: k for k, uid in enumerate(self.ids)}
        self.swarm, self.clock = swarm, clock
        self.lockstep = clock == "lockstep"
        self.plant = MujocoPlant(self.scenario)
        self.codec = Codec()
        self.config_decoder = msgspec.msgpack.Decoder(Config)
        self.cond = threading.Condition()
        self.commands: dict[int, dict[int, Any]] = {uid: {} for uid in self.ids}  # id -> tick -> command
        self.answered: dict[int, int] = {}  # tick -> how many UAVs' commands for it have come
        self.latest: dict[int, Any] = {}
        self.configs: dict[int, Config] = {0: initial_config(self.scenario)}
        self.version = 0
        self.offsets = {u.id: u.offset for u in self.scenario.uav}
        self.alive_agents: set[int] = set()
        self.newest_states: list[State] = []  # of the current tick, for plant/states queries
        self.published_ns: dict[int, int] = {}  # tick -> time its states went out
        self.latency_us = array("d")  # every tick's, 8 bytes each (a list of floats takes 4x that)
        self.counts = {"sent": 0, "received": 0, "malformed": 0, "late_ticks": 0, "failsafe_ticks": 0}
        self.stop = threading.Event()
        self.running = threading.Event()  # cleared while paused (lockstep)
        self.running.set()
        use_loop_runtime()
        self.session = zenoh.open(node_config(router, peer=peer))

    def _cmd_callback(self, uid: int):
        def on_cmd(sample: zenoh.Sample) -> None:
            now = time.monotonic_ns()
            self.counts["received"] += 1
            try:
                command = self.codec.command.decode(sample.payload.to_bytes())
            except (msgspec.DecodeError, msgspec.ValidationError):
                self.counts["malformed"] += 1
                return
            with self.cond:
                latest = self.latest.get(uid)
                if latest is None or command.tick > latest.tick:  # the first answer to its tick
                    sent = self.published_ns.get(command.tick)
                    if sent is not None:
                        self.latency_us.append((now - sent) / 1e3)
                if latest is None or command.tick >= latest.tick:
                    self.latest[uid] = command
                if not self.lockstep:
                    return
                if command.tick not in self.commands[uid]:
                    answered = self.answered[command.tick] = self.answered.get(command.tick, 0) + 1
                    if answered == len(self.ids):  # wake the stepping thread once a tick, not per command
                        self.cond.notify_all()
                self.commands[uid][command.tick] = command

        return on_cmd

    def _on_config(self, sample: zenoh.Sample) -> None:
        try:
            config = self.config_decoder.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.counts["malformed"] += 1
            return
        with self.cond:
            self.configs[config.version] = config

    def _on_states_query(self, query: zenoh.Query) -> None:
        query.reply(keys.plant_states(self.swarm), self.codec.encode(StateSnapshot(self.newest_states)))

    def _on_run_control(self, sample: zenoh.Sample) -> None:
        try:
            control = msgspec.msgpack.decode(sample.payload.to_bytes(), type=RunControl)
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.counts["malformed"] += 1
            return
        (self.running.clear if control.paused else self.running.set)()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            uid = int(str(sample.key_expr).rsplit("/", 1)[1])
        except ValueError:
            return
        with self.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive_agents.add(uid)
            else:
                self.alive_agents.discard(uid)
            self.cond.notify_all()

    def _adopt_newest_config(self, t_s: float) -> None:
        with self.cond:
            newest = max(self.configs)
        if newest != self.version:
            config = self.configs[newest]
            self.version = newest
            self.offsets = {uid: offset_for_time(config.offsets.get(uid), t_s) for uid in self.ids}

    def _publish(self, pubs, states: list[State]) -> None:
        with self.cond:
            self.published_ns[states[0].tick] = time.monotonic_ns()
            self.published_ns.pop(states[0].tick - 1000, None)
        for pub, st in zip(pubs, states):
            pub.put(self.codec.encode(st))
        self.counts["sent"] += len(states)

    def _failsafe(self, state: State) -> AttitudeCommand:
        """Level at hover thrust, holding the current yaw."""
        return AttitudeCommand(state.tick, self.plant.params.hover_thrust_n, 0.0, 0.0, euler_from_quat(state.quat_wxyz)[2])

    def run(self, duration_s: float) -> SwarmMetrics:
        s = self.session
        pubs = [s.declare_publisher(keys.state(self.swarm, uid), congestion_control=zenoh.CongestionControl.BLOCK, express=True) for uid in self.ids]
        for uid in self.ids:
            s.declare_subscriber(keys.cmd(self.swarm, uid), self._cmd_callback(uid))
        s.declare_subscriber(keys.config(self.swarm), self._on_config)
        s.declare_subscriber(keys.run_control(self.swarm), self._on_run_control)
        s.declare_queryable(keys.plant_states(self.swarm), self._on_states_query)
        s.liveliness().declare_subscriber(keys.alive(self.swarm, "agent", "*"), self._on_alive, history=True)
        alive = s.liveliness().declare_token(keys.alive(self.swarm, "plant", 0))
        with self.cond:  # every agent must be listening before tick 0
            self.cond.wait_for(lambda: self.alive_agents >= set(self.ids) or self.stop.is_set(), timeout=START_TIMEOUT_S)
        status_pub = s.declare_publisher(keys.status(self.swarm, "plant", 0))
        next_status = 0.0
        metrics = SwarmMetrics(bounds_of(self.scenario))
        n_ticks = round(duration_s / self.scenario.control_period_s)
        period_ns = round(self.scenario.control_period_s * 1e9)
        t0 = time.monotonic_ns()
        for tick in range(n_ticks + 1):
            self._adopt_newest_config(self.plant.t_s)
            states = [msgspec.structs.replace(x, config_version=self.version) for x in self.plant.states()]
            self.newest_states = states
            if tick == n_ticks or self.stop.is_set():
                self._observe(metrics, states)
                break
            if time.monotonic() >= next_status:
                next_status = time.monotonic() + 1.0
                c = self.counts
                status_pub.put(msgspec.msgpack.encode(Status("plant", 0, c["sent"], c["received"], c["malformed"],
                                                             states[0].t_s, self.version)))
            while self.clock == "lockstep" and not self.running.is_set() and not self.stop.is_set():
                self.running.wait(0.1)  # paused: hold the clock
            self._publish(pubs, states)
            self._observe(metrics, states)  # while the agents work on this tick
            if self.clock == "lockstep":
                self._lockstep_commands(pubs, states)
            else:
                self._realtime_commands(states)
                self.plant.step()
                delay = t0 + (tick + 1) * period_ns - time.monotonic_ns()
                if delay > 0:
                    self.stop.wait(delay / 1e9)
                continue
            self.plant.step()
        self.final_states = self.plant.states()
        alive.undeclare()
        return metrics

    def _observe(self, metrics: SwarmMetrics, states: list[State]) -> None:
        metrics.observe(states[0].t_s, [self._beta(u, x) for u, x in zip(self.ids, states)],
                        [euler_from_quat(x.quat_wxyz)[2] for x in states])

    def _beta(self, uid: int, state: State) -> tuple[float, float, float]:
        """beta = p - Delta(t) of UAV ``uid`` under the adopted offsets, m."""
        delta = offset_at(self.offsets.get(uid), state.t_s).value
        p = state.pos_world_m
        return p[0] - delta[0], p[1] - delta[1], p[2] - delta[2]

    def _lockstep_commands(self, pubs, states: list[State]) -> None:
        tick = states[0].tick
        deadline = time.monotonic() + GIVE_UP_S
        with self.cond:
            while True:
                missing = [uid for uid in self.ids if tick not in self.commands[uid]]
                if not missing or self.stop.is_set():
                    break
                if time.monotonic() > deadline:
                    self.counts["late_ticks"] += 1
                    break
                if not self.cond.wait_for(lambda: all(tick in self.commands[u] for u in self.ids), timeout=RESEND_S):
                    self.cond.release()
                    try:
                        self._publish(pubs, states)
                    finally:
                        self.cond.acquire()
            answers = [self.commands[uid].pop(tick, None) for uid in self.ids]
            for uid in self.ids:
                for old in [t for t in self.commands[uid] if t < tick]:
                    del self.commands[uid][old]
            for old in [t for t in self.answered if t <= tick]:
                del self.answered[old]
        for k, (state, command) in enumerate(zip(states, answers)):
            self.plant.apply(k, command if command is not None else self._failsafe(state))

    def _realtime_commands(self, states: list[State]) -> None:
        stale_ticks = max(1, round(STALE_S / self.scenario.control_period_s))
        with self.cond:
            latest = dict(self.latest)
        failsafe = False
        for k, (uid, state) in enumerate(zip(self.ids, states)):
            command = latest.get(uid)
            if command is None or state.tick - command.tick > stale_ticks:
                self.plant.apply(k, self._failsafe(state))
                failsafe = True
            else:
                self.plant.apply(k, command)
        self.counts["failsafe_ticks"] += failsafe

    def close(self) -> None:
        self.session.close()


def main(scenario_path: str, *, router: str, swarm: str, clock: str = "lockstep", duration_s: Optional[float] = None,
         summary_out: Optional[str] = None, peer: bool = True) -> int:
    node = PlantNode(scenario_path, router=router, swarm=swarm, clock=clock, peer=peer)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: node.stop.set())
    duration_s = node.scenario.duration_s if duration_s is None else duration_s
    wall0 = time.perf_counter()
    try:
        metrics = node.run(duration_s)
        wall_s = time.perf_counter() - wall0
        if summary_out:
            Path(summary_out).write_text(json.dumps(plant_summary(node, metrics, wall_s)))
    finally:
        node.close()
    return 0


def plant_summary(node: PlantNode, metrics: SwarmMetrics, wall_s: float) -> dict[str, Any]:
    sim_s = metrics.last_t_s
    out: dict[str, Any] = {
        "sim_time_s": sim_s, "wall_time_s": wall_s, "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
        "config_version": node.version,
    }
    out.update(metrics.summary())
    out["uav"] = {
        str(uid): {"final_position_m": list(st.pos_world_m), "final_beta_m": list(node._beta(uid, st)),
                   "final_yaw_rad": euler_from_quat(st.quat_wxyz)[2]}
        for uid, st in zip(node.ids, node.final_states)
    }
    out["counts"] = dict(node.counts)
    if node.clock == "realtime":
        out["control_latency_us"] = {"p50": percentile(node.latency_us, 0.5), "p99": percentile(node.latency_us, 0.99),
                                     "n": len(node.latency_us)}
    return out

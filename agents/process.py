"""``corral agent``: UAV i's controller as its own OS process on Zenoh.

Reads   ``uav/<i>/state`` (its own state), ``uav/<j>/share`` for each in-neighbour j
        (one subscriber per neighbour, never a wildcard), ``config``.
Writes  ``uav/<i>/share``, ``uav/<i>/cmd``, ``status/agent/<i>`` (1 Hz); liveliness ``alive/agent/<i>`` and
        ``wire/<j>/<i>`` for every neighbour subscription it holds.

Per state of tick k (lockstep, DESIGN.md): publish the share of tick k, wait (bounded)
for every in-neighbour's share of tick k, compute and publish the command. A state seen a
second time (the plant re-sends when commands are late) gets the same share and command
again. Realtime: the command uses the latest share of each neighbour.

The plant stamps every state with the configuration version it adopted; the agent adopts
exactly that version at exactly that tick (it has it already: the supervisor's put
reaches it through the router before the plant's next state does), so every agent
switches graph and offsets at the same tick. Undecodable messages are counted and dropped.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path
from typing import Optional

import msgspec
import zenoh

from agents.controller import from_scenario
from corral import keys
from corral.config import Config, initial_config, neighbours_of, offset_for_time
from corral.messages import Codec, Share, State, Status
from corral.scenario import load
from corral.zenoh_config import node_config, use_loop_runtime

SHARE_WAIT_S = 10.0  # lockstep: longest wait for a neighbour's share of the same tick
KEEP_TICKS = 64  # lockstep: shares kept per neighbour
STATUS_S = 1.0  # period of the status message


class Counts:
    def __init__(self) -> None:
        self.sent = 0
        self.received = 0
        self.malformed = 0
        self.missing_shares = 0
        self.shares_from: dict[int, dict[str, int]] = {}  # j -> {"count", "last_tick"}

    def share_from(self, j: int, tick: int) -> None:
        entry = self.shares_from.setdefault(j, {"count": 0, "last_tick": -1})
        entry["count"] += 1
        entry["last_tick"] = max(entry["last_tick"], tick)

    def as_dict(self) -> dict:
        out = dict(vars(self))
        out["shares_from"] = {str(j): v for j, v in self.shares_from.items()}
        return out


class Agent:
    """The wiring of one agent process; ``run`` blocks until ``stop`` is set.

    The hot path runs in Zenoh's callbacks, under one lock and without hand-off to another
    thread: a state computes and publishes the share, then the command as soon as every
    neighbour's share of that tick is there (in lockstep, often in the callback of the last
    share to arrive). The main thread only handles the rare cases: a state that carries a
    new configuration version (re-wiring declares subscribers, which is not done inside a
    callback) and a neighbour's share that does not come within ``SHARE_WAIT_S``.
    """

    def __init__(self, scenario_path: str, *, uav_id: int, router: str, swarm: str, clock: str, peer: bool = True) -> None:
        self.scenario = load(scenario_path)
        index = self.scenario.ids.index(uav_id)
        self.uav_id, self.swarm, self.lockstep = uav_id, swarm, clock == "lockstep"
        self.controller = from_scenario(self.scenario, index)
        self.codec = Codec()
        self.config_decoder = msgspec.msgpack.Decoder(Config)
        self.counts = Counts()
        self.stop = threading.Event()
        self.wake = threading.Event()  # the main thread has work: a parked state
        self.lock = threading.Lock()
        self.shares: dict[int, dict[int, Share]] = {}  # j -> tick -> share (lockstep)
        self.latest: dict[int, Share] = {}  # j -> newest share (realtime)
        self.configs: dict[int, Config] = {0: initial_config(self.scenario)}
        self.version = 0
        self.parked: list[State] = []  # states waiting for the main thread (new config)
        self.current: Optional[State] = None  # the state whose command waits for shares
        self.current_since = 0.0
        self.answered: dict[int, tuple[bytes, bytes]] = {}  # tick -> (share, cmd) bytes
        use_loop_runtime()
        self.session = zenoh.open(node_config(router, peer=peer))
        self.subs: dict[int, tuple[zenoh.Subscriber, zenoh.LivelinessToken]] = {}

    # -- callbacks ------------------------------------------------------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        self.counts.received += 1
        try:
            state = self.codec.state.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.counts.malformed += 1
            return
        with self.lock:
            if state.config_version != self.version or self.parked:
                self.parked.append(state)
                self.wake.set()
                return
            self._take_state(state)

    def _share_callback(self, j: int):
        def on_share(sample: zenoh.Sample) -> None:
            self.counts.received += 1
            try:
                share = self.codec.share.decode(sample.payload.to_bytes())
            except (msgspec.DecodeError, msgspec.ValidationError):
                self.counts.malformed += 1
                return
            with self.lock:
                self.counts.share_from(j, share.tick)
                self.latest[j] = share
                ticks = self.shares.setdefault(j, {})
                ticks[share.tick] = share
                if len(ticks) > KEEP_TICKS:
                    del ticks[min(ticks)]
                if self.current is not None and self.current.tick == share.tick:
                    self._try_command()

        return on_share

    def _on_config(self, sample: zenoh.Sample) -> None:
        try:
            config = self.config_decoder.decode(sample.payload.to_bytes())
        except (msgspec.DecodeError, msgspec.ValidationError):
            self.counts.malformed += 1
            return
        with self.lock:
            self.configs[config.version] = config
            if self.parked:
                self.wake.set()

    # -- the law, with the lock held ---------------------------------------------------
    def _take_state(self, state: State) -> None:
        answered = self.answered.get(state.tick)
        if answered is not None:  # the plant re-sent: answer the same again
            self.share_pub.put(answered[0])
            if answered[1]:
                self.cmd_pub.put(answered[1])
            self.counts.sent += 2
            return
        if self.current is not None:  # a newer state overtakes one still waiting
            self._command(self._available(self.current.tick))
        share_bytes = self.codec.encode(self.controller.share(state))
        self.share_pub.put(share_bytes)
        self.counts.sent += 1
        self.answered[state.tick] = (share_bytes, b"")
        self.answered.pop(state.tick - KEEP_TICKS, None)
        self.current, self.current_since = state, time.monotonic()
        self._try_command()

    def _available(self, tick: int) -> dict[int, Share]:
        return {j: self.shares[j][tick] for j in self.controller.neighbours if tick in self.shares.get(j, ())}

    def _try_command(self) -> None:
        if not self.lockstep:
            self._command(dict(self.latest))
            return
        shares = self._available(self.current.tick)
        if len(shares) == len(self.controller.neighbours):
            self._command(shares)

    def _command(self, shares: dict[int, Share]) -> None:
        state = self.current
        self.current = None
        if self.lockstep:
            self.counts.missing_shares += len(self.controller.neighbours) - len(shares)
        cmd_bytes = self.codec.encode(self.controller.command(state, shares))
        self.cmd_pub.put(cmd_bytes)
        self.counts.sent += 1
        self.answered[state.tick] = (self.answered[state.tick][0], cmd_bytes)

    # -- wiring (main thread) ------------------------------------------------------
    def _wire(self, neighbours: dict[int, float]) -> None:
        """Declare a subscriber and a wire token per in-neighbour; drop the others."""
        for j in list(self.subs):
            if j not in neighbours:
                sub, token = self.subs.pop(j)
                token.undeclare()
                sub.undeclare()
                with self.lock:
                    self.shares.pop(j, None)
                    self.latest.pop(j, None)
        for j in neighbours:
            if j not in self.subs:
                sub = self.session.declare_subscriber(keys.share(self.swarm, j), self._share_callback(j))
                token = self.session.liveliness().declare_token(keys.wire(self.swarm, j, self.uav_id))
                self.subs[j] = (sub, token)
        with self.lock:
            self.controller.neighbours = dict(neighbours)

    def _fetch_config(self) -> None:
        """Ask the supervisor for the configuration in force (a late or restarted agent)."""
        for reply in self.session.get(keys.config(self.swarm), timeout=1.0):
            if reply.ok is not None:
                self._on_config(reply.ok)

    def _unpark(self) -> None:
        """Take the parked states in order, adopting each new configuration version."""
        while True:
            with self.lock:
                if not self.parked:
                    return
                state = self.parked[0]
                version = state.config_version
                if version == self.version:
                    self.parked.pop(0)
                    self._take_state(state)
                    continue
                config = self.configs.get(version)
                if config is None:
                    return  # not here yet: _on_config wakes us
            self._wire(neighbours_of(config, self.uav_id))
            with self.lock:
                self.controller.offset = offset_for_time(config.offsets.get(self.uav_id), state.t_s)
                self.version = version

    # -- the loop ---------------------------------------------------------------------
    def run(self) -> None:
        s, i = self.session, self.uav_id
        self._wire(neighbours_of(self.configs[0], i))
        self.share_pub = s.declare_publisher(keys.share(self.swarm, i), congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        self.cmd_pub = s.declare_publisher(keys.cmd(self.swarm, i), congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        s.declare_subscriber(keys.config(self.swarm), self._on_config)
        self._fetch_config()
        s.declare_subscriber(keys.state(self.swarm, i), self._on_state)
        alive = s.liveliness().declare_token(keys.alive(self.swarm, "agent", i))
        status_pub = s.declare_publisher(keys.status(self.swarm, "agent", i))
        next_status = 0.0
        while not self.stop.is_set():
            if self.wake.wait(0.1):
                self.wake.clear()
                self._unpark()
            if time.monotonic() >= next_status:
                next_status = time.monotonic() + STATUS_S
                c = self.counts
                status_pub.put(msgspec.msgpack.encode(Status("agent", i, c.sent, c.received, c.malformed,
                                                             self.controller.t_last_s or 0.0, self.version)))
            with self.lock:  # a neighbour that stays silent: go on without it
                if self.current is not None and time.monotonic() - self.current_since > SHARE_WAIT_S:
                    self._command(self._available(self.current.tick))
        alive.undeclare()

    def close(self) -> None:
        self.session.close()


def main(scenario_path: str, *, uav_id: int, router: str, swarm: str, clock: str = "lockstep",
         counts_out: Optional[str] = None, peer: bool = True) -> int:
    agent = Agent(scenario_path, uav_id=uav_id, router=router, swarm=swarm, clock=clock, peer=peer)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: agent.stop.set())
    try:
        agent.run()
    finally:
        if counts_out:
            Path(counts_out).write_text(json.dumps({"role": "agent", "id": uav_id, **agent.counts.as_dict()}))
        agent.close()
    return 0

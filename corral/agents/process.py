"""``corral agent``: UAV i's controller as its own OS process on Zenoh (the wiring only).

Reads   ``uav/<i>/state`` (its own state), ``uav/<j>/share`` for each in-neighbour j
        (one subscriber per neighbour, never a wildcard), ``config`` (and one ``config``
        query at start, for the version in force).
Writes  ``uav/<i>/share``, ``uav/<i>/cmd``, ``status/agent/<i>`` (1 Hz); liveliness
        ``alive/agent/<i>`` and ``wire/<j>/<i>`` for every neighbour subscription it holds.
Started by hand (not by ``corral up``) it also reads ``plant/end``, ``status/plant/0`` and
the liveliness token ``alive/plant/0``, and leaves at the plant's end of run or after
``--plant-silence-s`` without a plant (:mod:`corral.net.plant_watch`).

The protocol itself (share of tick k, wait for the in-neighbours' shares of tick k,
command; re-answer a re-sent state; adopt a configuration version at the tick the plant
stamps) is :class:`corral.agents.lockstep.AgentProtocol`. Its events come from Zenoh's callbacks
and run there, under one lock and without hand-off to another thread (in lockstep the
command often goes out in the callback of the last share to arrive). The main thread only
does what a callback must not: re-wiring the subscriptions when a state carries a new
configuration version, the status message, and going on without a neighbour whose share
does not come within ``SHARE_WAIT_S``; it sleeps until one of those is due (no polling, so a
paused or waiting agent costs next to nothing). Undecodable messages are counted and dropped.

An agent whose first state is not tick 0 (restarted by the supervisor, or started late)
joins the flight under way: its reference starts at its UAV's own p-bar
(:mod:`corral.agents.rejoin`). It asks ``config`` for the version in force and wires its
in-neighbours as any agent does.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Optional

import zenoh

from corral import keys
from corral.agents.lockstep import AgentProtocol
from corral.agents.rejoin import joins_under_way, rejoin
from corral.codec import decoder, encode
from corral.config import initial_config
from corral.law_interface import Law, share_bounds
from corral.messages import Command, Config, Share, State, Status
from corral.net.connect import open_session
from corral.net.plant_watch import PlantWatch
from corral.net.receive import Counts, get, subscribe
from corral.net.session import hot_publisher
from corral.scenario import load
from corral.swarm import SwarmView
from corral.validate import combined, limits_of

MakeLaw = Callable[..., Law]  # (scenario, index, *, rigid_body) -> the UAV's law
SHARE_WAIT_S = 10.0  # lockstep: longest wait for a neighbour's share of the same tick
STATUS_S = 1.0  # period of the status message
CONFIG_QUERY_S = 1.0


class Agent:
    """The wiring of one agent process on an open session; ``run`` blocks until ``stop``."""

    def __init__(
        self, session: zenoh.Session, scenario_path: str, *, uav_id: int, swarm: str, clock: str, make_law: MakeLaw
    ) -> None:
        scenario = load(scenario_path)
        self.session, self.uav_id, self.swarm = session, uav_id, swarm
        controller = make_law(scenario, scenario.ids.index(uav_id), rigid_body=True)
        self.period_s = scenario.control_period_s
        view = SwarmView(scenario.ids, initial_config(scenario))
        self.protocol = AgentProtocol(
            controller,
            view,
            limits=limits_of(scenario),
            lockstep=clock == "lockstep",
            send_share=self._send_share,
            send_command=self._send_command,
            bounds=share_bounds(scenario),  # (a lying agent's, in its law's coordinates)
            share_delay_ticks=scenario.clock.share_delay_ticks,
        )
        self.counts = Counts()
        self.stop = threading.Event()
        self.wake = threading.Event()  # the main thread has work: a parked state
        self.lock = threading.Lock()
        self.decode_state, self.decode_share = decoder(State), decoder(Share)
        self.decode_config = decoder(Config)
        self.subs: dict[int, tuple[zenoh.Subscriber, zenoh.LivelinessToken]] = {}
        self.first_share = True
        self.watch: Optional[PlantWatch] = None  # started by hand: leaves with the plant

    # -- sending (called by the protocol, with the lock held) ------------------------------
    def _send_share(self, share: Share) -> None:
        wire = share
        if self.first_share:  # (the protocol sends a tick's share before it computes the command)
            self.first_share = False
            share = self.protocol.true_share or share  # (a liar's own UAV rejoins where it truly is)
            if joins_under_way(share) and self.protocol.onboard:  # the reference is the vehicle's: kept
                print(
                    f"agent {self.uav_id}: joins the flight at tick {share.tick}; its vehicle keeps its reference",
                    file=sys.stderr,
                    flush=True,
                )
            elif joins_under_way(share) and hasattr(self.protocol.controller, "pbar_d"):  # (the paper's reference)
                rejoin(self.protocol.controller, share)
                print(
                    f"agent {self.uav_id}: joins the flight at tick {share.tick}; its reference starts at its "
                    f"p-bar {[round(x, 4) for x in share.pbar]}",
                    file=sys.stderr,
                    flush=True,
                )
        self.share_pub.put(encode(wire))
        self.counts.sent += 1

    def _send_command(self, command: Command) -> None:
        self.cmd_pub.put(encode(command))
        self.counts.sent += 1

    # -- callbacks ------------------------------------------------------------------------
    def _on_state(self, state: State) -> None:
        with self.lock:
            if not self.protocol.on_state(state, time.monotonic()):
                self.wake.set()

    def _share_handler(self, j: int):
        protocol, lock = self.protocol, self.lock

        def on_share(share: Share) -> None:
            with lock:
                protocol.on_share(j, share, time.monotonic())

        return on_share

    def _on_config(self, config: Config) -> None:
        with self.lock:
            if self.protocol.on_config(config):
                self.wake.set()

    # -- wiring (main thread) ----------------------------------------------------------------
    def _wire(self, neighbours: dict[int, float]) -> None:
        """Declare a subscriber and a wire token per in-neighbour; drop the others."""
        for j in list(self.subs):
            if j not in neighbours:
                sub, token = self.subs.pop(j)
                token.undeclare()
                sub.undeclare()
        for j in neighbours:
            if j not in self.subs:
                sub = subscribe(
                    self.session, keys.share(self.swarm, j), self.decode_share, self._share_handler(j), self.counts
                )
                token = self.session.liveliness().declare_token(keys.wire(self.swarm, j, self.uav_id))
                self.subs[j] = (sub, token)

    def _unpark(self) -> None:
        """Take the parked states in order, wiring and adopting each new version."""
        while True:
            with self.lock:
                due = self.protocol.unpark(time.monotonic())
            if due is None:
                return
            version, neighbours = due
            self._wire(neighbours)
            with self.lock:
                self.protocol.adopt(version, neighbours)

    # -- the loop -------------------------------------------------------------------------
    def run(self) -> None:
        s, i, swarm = self.session, self.uav_id, self.swarm
        self._wire(dict(self.protocol.controller.neighbours))
        self.share_pub = hot_publisher(s, keys.share(swarm, i))
        self.cmd_pub = hot_publisher(s, keys.cmd(swarm, i))
        subscribe(s, keys.config(swarm), self.decode_config, self._on_config, self.counts)
        for config in get(s, keys.config(swarm), self.decode_config, timeout_s=CONFIG_QUERY_S, counts=self.counts):
            self._on_config(config)  # the version in force, for an agent that starts late
        subscribe(s, keys.state(swarm, i), self.decode_state, self._on_state, self.counts)
        alive = s.liveliness().declare_token(keys.alive(swarm, "agent", i))
        status_pub = s.declare_publisher(keys.status(swarm, "agent", i))
        next_status = 0.0
        protocol = self.protocol
        while not self.stop.is_set():
            with self.lock:  # (no polling: sleep until there is work, a status or a deadline)
                due = protocol.overdue_at(SHARE_WAIT_S)
            if self.wake.wait(max(0.0, min(next_status, due or next_status) - time.monotonic())):
                self.wake.clear()
                self._unpark()
            now = time.monotonic()
            if now >= next_status:
                next_status = now + STATUS_S
                c = self.counts
                status_pub.put(
                    encode(
                        Status(
                            "agent",
                            i,
                            c.sent,
                            c.received,
                            c.malformed,
                            protocol.newest_state.t_s if protocol.newest_state is not None else 0.0,
                            protocol.version,
                            protocol.controller.governor_ticks * self.period_s,
                            protocol.controller.saturated_ticks,
                            self.rejected(),
                            protocol.share_age_s(),
                        )
                    )
                )
            with self.lock:  # a neighbour that stays silent: go on without it
                protocol.overdue(time.monotonic(), SHARE_WAIT_S)
        alive.undeclare()

    def leave(self) -> None:
        """End :meth:`run` (from a signal handler or another thread)."""
        self.stop.set()
        self.wake.set()

    def rejected(self) -> dict[str, dict[str, int]]:
        """Every message this agent dropped: undecodable (``counts``) or not valid (the protocol)."""
        watched = self.watch.rejected() if self.watch is not None else {}
        with self.lock:
            return combined(self.counts.rejections.by_key, self.protocol.rejected.by_key, watched)

    def counts_report(self) -> dict:
        """What ``--counts-out`` writes at exit."""
        c, p = self.counts, self.protocol
        return {
            "role": "agent",
            "id": self.uav_id,
            "sent": c.sent,
            "received": c.received,
            "malformed": c.malformed,
            "rejected": self.rejected(),
            "out_of_sync": p.out_of_sync.by_key,  # dropped while its own clock was behind (lockstep.py)
            "missing_shares": p.controller.missing_shares,
            "governor_active_s": p.controller.governor_ticks * self.period_s,
            "saturated_ticks": p.controller.saturated_ticks,
            "max_thrust_fraction": p.controller.max_thrust_fraction,
            "lost_shares": p.lost_shares(),  # by the edge faults
            # W-MSR (agents.msr): the values this agent left out, per in-neighbour; a liar's lies sent
            "trimmed_from": {str(j): n for j, n in sorted(p.controller.trimmed.items())},
            "lies": p.lies if p.ever_lied else None,  # (None: never a liar)
            "law_faults": p.law_faults,  # ticks its law failed (corral.messages.LawFault)
            "shares_from": {str(j): {"count": n, "last_tick": last} for j, (n, last) in p.shares_from.items()},
        }


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    uav_id: int,
    swarm: str,
    clock: str = "lockstep",
    counts_out: Optional[str] = None,
    plant_silence_s: Optional[float] = None,
    make_law: MakeLaw,
) -> int:
    """``make_law``: the factory of the scenario's law (corral.laws.load.make_law).
    ``plant_silence_s``: started by hand, leave at the plant's end of run or after this
    long without it (:mod:`corral.net.plant_watch`; exit 1 after the silence); None: a child of
    ``corral up``, which leaves with its supervisor."""
    with open_session(conf) as session:
        agent = Agent(session, scenario_path, uav_id=uav_id, swarm=swarm, clock=clock, make_law=make_law)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: agent.leave())
        if plant_silence_s is not None:
            agent.watch = PlantWatch(
                session,
                swarm,
                period_s=agent.period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: agent.leave(),
                who=f"agent {uav_id}",
                counts=agent.counts,
            )
        try:
            agent.run()
        finally:
            if counts_out:
                Path(counts_out).write_text(json.dumps(agent.counts_report()))
    return agent.watch.exit_code() if agent.watch is not None else 0

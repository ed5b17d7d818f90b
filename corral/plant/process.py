"""``corral plant``: the MuJoCo plant as its own OS process on Zenoh, and the clock.

Reads   ``uav/<i>/cmd`` for every UAV, ``config``, ``run`` (pause / resume, either clock); liveliness
        ``alive/agent/*`` and, with ``--await-recorder``, ``alive/recorder/0`` (tick 0 waits for them).
Writes  ``uav/<i>/state`` for every UAV, ``status/plant/0`` (1 Hz, at once on a new flight event,
        and once at the end: counts, the watchdog's steps, the flight's events: flips and
        ground contacts); liveliness ``alive/plant/0``;
        at the normal end of its run (``--duration`` flown, or SIGINT / SIGTERM) one
        ``plant/end`` (:class:`corral.messages.PlantEnd`), just before it undeclares that
        token: processes started by hand leave on the two (:mod:`corral.plant_presence`).
Answers ``plant/states`` (a queryable): the current state of every UAV (its tick's, paused or not).

The protocol (which commands fly at each tick, the failsafe, the configuration version
stamped on each state, the latency) is :class:`corral.plant.clock.PlantClock`; this module does
the timing and the wire around it:

lockstep: publish every state of tick k, wait for every command answering tick k
  (re-sending the states every ``RESEND_S`` while some are missing, so a message lost at
  start-up cannot stall the run), then step. After ``GIVE_UP_S`` a UAV without a command
  gets the failsafe and the tick is counted as late. Reproduces ``corral sim`` exactly.
realtime: paced on the wall clock; each tick applies the latest command of each UAV
  (zero-order hold) as the vehicle's watchdog allows (:mod:`corral.watchdog`: the time since
  the newest command *arrived*, on this process's clock, and the age of the state it answers,
  step a UAV down to its set-point, a position hold, a landing, and back up). Each state
  carries its UAV's measured command delay (``command_delay_s``, the median age of the states
  its recent commands answer), which the agent predicts over.

Pause (``run``, either clock): the plant stops before publishing the next tick, so the
physics, every UAV and the agents (which act on states) stand still until resume. In
realtime the pause is taken out of the wall-clock schedule and out of every watchdog
(:meth:`corral.plant.clock.PlantClock.resumed`): a UAV does not land for a pause.

The plant keeps the run's metrics (spread, margin, violations) and, at the end, writes its
part of the summary (:class:`corral.summary.PlantPart`), including the control latency.

Shards (``--shard K --shards N``, lockstep; ``corral up --plant-shards N`` starts them): N
plant processes, each flying a contiguous range of the UAVs (:mod:`corral.plant.shards`).
Shard 0, the lead, is the plant as above (its clock, the pause, the configuration versions,
``plant/states``, ``status/plant/0``, ``plant/end``, the metrics of every UAV, the summary);
before each tick it puts a :class:`corral.messages.PlantTick` on ``plant/tick``; each other
shard flies that tick with that version (states of its UAVs, their commands, its physics),
puts its states on ``plant/shard/<k>/states`` (:class:`corral.messages.ShardStates`, which
the lead checks as an agent checks a state) and holds ``alive/plant/<k>``. The lead waits
for every shard's token before tick 0 and for every shard's states of each tick, at most
``GIVE_UP_S``: a shard that falls silent ends the run, failed (exit 1). A shard leaves on
the lead's end tick, when the lead's token goes, or on a signal, and writes
:class:`corral.summary.ShardPart`.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Optional

import msgspec
import zenoh

from corral import keys
from corral.codec import decoder, encode
from corral.config import initial_config
from corral.messages import (
    Command,
    Config,
    GroundContact,
    PlantEnd,
    PlantTick,
    RunControl,
    ShardStates,
    State,
    StateSnapshot,
    Status,
)
from corral.metrics import SwarmMetrics
from corral.net.connect import open_session
from corral.net.receive import Counts, subscribe
from corral.net.session import hot_publisher
from corral.plant.clock import PlantClock, Tracker
from corral.plant.mujoco_plant import MujocoPlant
from corral.plant.shards import shard_range
from corral.rotation import euler_from_quat
from corral.scenario import Adversary, Scenario, load
from corral.summary import Latency, Outcome, PlantPart, ShardPart, UavResult, normal_indices, normals_of, with_liars
from corral.swarm import SwarmView
from corral.theory.prediction import predicted_consensus_beta
from corral.validate import COMMAND_BEHIND_S, OUT_OF_ORDER, check_plant_tick, check_state, combined, limits_of

RESEND_S = 0.5
GIVE_UP_S = 10.0
GATHER_S = 2 * GIVE_UP_S + 5.0  # the lead's wait for a shard's states: longer than the shard waits for a command
STALE_S = 0.1
START_TIMEOUT_S = 60.0  # the longest tick 0 waits for the next agent (or shard) to come up
STATUS_S = 1.0
END_LINGER_S = 0.5  # the session stays open this long after the end of the run


def percentile(values: Sequence[float], q: float) -> Optional[float]:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


class PlantNode:
    """The plant process on an open session; ``run`` flies until the end or ``stop``."""

    def __init__(
        self,
        session: zenoh.Session,
        scenario_path: str,
        *,
        swarm: str,
        clock: str,
        await_recorder: bool = False,
        trackers: Optional[Callable[[Scenario], Mapping[int, Tracker]]] = None,
        shard: int = 0,
        shards: int = 1,
    ) -> None:
        self.session = session
        self.scenario = load(scenario_path)
        self.all_ids = list(self.scenario.ids)  # the swarm's; the metrics are of all of them
        self.shard, self.shards = shard, shards
        own = shard_range(len(self.all_ids), shard, shards)
        self.ids = self.all_ids[own.start : own.stop]  # the UAVs this process flies
        self.swarm, self.clock = swarm, clock
        self.lockstep = clock == "lockstep"
        flown = (
            self.scenario
            if shards == 1
            else msgspec.structs.replace(self.scenario, uav=self.scenario.uav[own.start : own.stop])
        )
        self.plant = MujocoPlant(flown)
        self.view = SwarmView(self.all_ids, initial_config(self.scenario))
        self.shard_states: dict[int, ShardStates] = {}  # the lead: each other shard's newest
        self.shard_ranges = [shard_range(len(self.all_ids), k, shards) for k in range(shards)]
        self.alive_shards: set[int] = set()
        self.ticks: list[PlantTick] = []  # a shard: the lead's ticks not yet flown
        self.next_tick = 0  # a shard: the tick the lead's next PlantTick must be
        self.lead_seen = False  # a shard: the lead's liveliness token was seen (its going ends the run)
        self.failure = ""  # why this process ended its run early (exit 1)
        # shards (the lead): tick 0 also waits for every edge's wire token, so that over a mesh
        # of routers every share subscription has reached the routers before the first share
        self.wires: set[tuple[int, int]] = set()
        self.edges_in_force = (
            {(e.from_id, e.to_id) for e in initial_config(self.scenario).edges} if shards > 1 and shard == 0 else set()
        )
        self.liars: dict[int, Adversary] = {}  # every UAV whose agent lied in the run, its first lie
        period_s = self.scenario.control_period_s
        stale_ticks = max(1, round((STALE_S if self.lockstep else COMMAND_BEHIND_S) / period_s))
        self.protocol = PlantClock(
            self.ids,
            self.view,
            limits=limits_of(self.scenario),
            lockstep=self.lockstep,
            stale_ticks=stale_ticks,
            bounds=self.scenario.box.bounds,
            failsafe=self.scenario.failsafe,
            period_s=period_s,
            trackers=(
                {uid: t for uid, t in trackers(self.scenario).items() if uid in self.ids}
                if trackers is not None
                else None
            ),  # (tracking "onboard")
        )
        self.cond = threading.Condition()
        self.alive_agents: set[int] = set()
        self.await_recorder = await_recorder  # tick 0 waits for alive/recorder/0 too: it records from tick 0
        self.recorder_alive = False
        self.newest_states: list[State] = []  # of the current tick, for plant/states queries
        self.counts = Counts()
        self.states_queries = 0  # plant/states queries answered: what the off-loop clients ask
        self.queries_lock = threading.Lock()
        self.stop = threading.Event()
        self.running = threading.Event()  # cleared while paused
        self.running.set()
        self.final_states: list[State] = []

    # -- callbacks ----------------------------------------------------------------------
    def _cmd_handler(self, uid: int):
        protocol, cond = self.protocol, self.cond

        def on_cmd(command: Command) -> None:
            now = time.monotonic_ns()
            with cond:
                if protocol.on_command(uid, command, now):
                    cond.notify_all()  # wake the stepping thread once a tick, not per command

        return on_cmd

    def _on_config(self, config: Config) -> None:
        with self.cond:
            self.protocol.on_config(config)

    def _on_states_query(self, query: zenoh.Query) -> None:
        with self.queries_lock:  # (Zenoh may call back from more than one thread)
            self.states_queries += 1
        query.reply(keys.plant_states(self.swarm), encode(StateSnapshot(self.newest_states)))

    def _on_run_control(self, control: RunControl) -> None:
        (self.running.clear if control.paused else self.running.set)()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse_alive(str(sample.key_expr))
        if parsed is None or not parsed[1].isdigit():
            return
        with self.cond:
            if parsed[0] == "recorder":
                self.recorder_alive = sample.kind == zenoh.SampleKind.PUT
            elif parsed[0] == "plant":  # (the shards of one plant)
                if sample.kind == zenoh.SampleKind.PUT:
                    self.alive_shards.add(int(parsed[1]))
                    self.lead_seen = self.lead_seen or parsed[1] == "0"
                else:
                    self.alive_shards.discard(int(parsed[1]))
            elif sample.kind == zenoh.SampleKind.PUT:
                self.alive_agents.add(int(parsed[1]))
            else:
                self.alive_agents.discard(int(parsed[1]))
            self.cond.notify_all()

    # -- the loop -----------------------------------------------------------------------
    def _on_wire(self, sample: zenoh.Sample) -> None:
        edge = keys.parse_wire(str(sample.key_expr))
        if edge is None:
            return
        with self.cond:
            (self.wires.add if sample.kind == zenoh.SampleKind.PUT else self.wires.discard)(edge)
            self.cond.notify_all()

    def _all_up(self) -> bool:
        shards_up = self.alive_shards >= set(range(1, self.shards)) and self.wires >= self.edges_in_force
        return self.alive_agents >= set(self.all_ids) and shards_up and (self.recorder_alive or not self.await_recorder)

    # -- shards (corral up --plant-shards) --------------------------------------------------
    def _shard_handler(self, k: int):
        """The lead's receiver of shard ``k``'s states: its range, this tick's, valid."""
        size, key = len(self.shard_ranges[k]), f"plant/shard/{k}/states"  # (relative to the swarm: the counts')
        limits = self.protocol.limits

        def on_states(message: ShardStates) -> None:
            reason = None
            if len(message.states) != size:
                reason = f"{len(message.states)} states, the shard flies {size}"
            elif any(st.tick != message.tick for st in message.states):
                reason = "a state of another tick"
            else:
                reason = next((r for r in (check_state(st, limits) for st in message.states) if r), None)
            with self.cond:
                if reason is not None:
                    self.protocol.rejected.add(key, reason)
                    return
                newest = self.shard_states.get(k)
                if newest is None or message.tick > newest.tick:
                    self.shard_states[k] = message
                    self.cond.notify_all()

        return on_states

    def _on_tick(self, message: PlantTick) -> None:
        """A shard's receiver of the lead's ticks: the next one in order, on time."""
        with self.cond:
            expected = self.next_tick
            reason = check_plant_tick(message, self.protocol.limits)
            if reason is None and message.tick != expected:
                reason = OUT_OF_ORDER
            if reason is not None:
                self.protocol.rejected.add("plant/tick", reason)
                return
            self.ticks.append(message)
            self.next_tick += 1
            self.cond.notify_all()

    def _gather(self, own: list[State]) -> Optional[list[State]]:
        """The lead: every UAV's state of the tick of ``own`` (its shards' in order after its
        own), waiting up to ``GIVE_UP_S`` for them; None (and ``failure`` said) if a shard
        did not send."""
        if self.shards == 1:
            return own
        tick = own[0].tick

        def have() -> bool:
            return all(k in self.shard_states and self.shard_states[k].tick == tick for k in range(1, self.shards))

        deadline = time.monotonic() + GATHER_S
        with self.cond:
            while not have() and not self.stop.is_set() and time.monotonic() < deadline:
                self.cond.wait(RESEND_S)  # (a signal sets stop between waits)
            if not have():
                silent = [
                    k for k in range(1, self.shards) if k not in self.shard_states or self.shard_states[k].tick != tick
                ]
                if not self.stop.is_set():
                    self.failure = f"plant shard {silent[0]} sent no states for tick {tick} within {GATHER_S:g} s"
                return None
            return own + [st for k in range(1, self.shards) for st in self.shard_states[k].states]

    def _publish(self, pubs, states: list[State]) -> None:
        with self.cond:
            self.protocol.published(states[0].tick, time.monotonic_ns())
        for pub, st in zip(pubs, states):
            pub.put(encode(st))
        self.counts.sent += len(states)

    def run(self, duration_s: float) -> Optional[SwarmMetrics]:
        """Fly the run: the metrics; None for a shard that is not the lead (it keeps none)."""
        s, swarm, counts = self.session, self.swarm, self.counts
        pubs = [hot_publisher(s, keys.state(swarm, uid)) for uid in self.ids]
        decode_cmd = decoder(Command)
        for uid in self.ids:
            subscribe(s, keys.cmd(swarm, uid), decode_cmd, self._cmd_handler(uid), counts)
        subscribe(s, keys.config(swarm), decoder(Config), self._on_config, counts)
        if self.shards > 1:
            s.liveliness().declare_subscriber(keys.alive(swarm, "plant", "*"), self._on_alive, history=True)
        if self.shard > 0:
            return self._follow(pubs)
        tick_pub, end_pub, alive = self._declare_lead()
        self._await_all_up()
        status_pub = s.declare_publisher(keys.status(swarm, "plant", 0))
        next_status = 0.0
        metrics = SwarmMetrics(
            self.scenario.box.bounds,
            len(self.all_ids),
            predicted_consensus_beta(self.scenario),
            normals=normal_indices(self.scenario),  # (with W-MSR or a liar: corral.summary.Normals)
        )
        events = 0  # the flight's events (flips, ground contacts) the newest status carries
        n_ticks = round(duration_s / self.scenario.control_period_s)
        period_ns = round(self.scenario.control_period_s * 1e9)
        adopted = 0  # the version in force (0: the scenario's)
        t0 = time.monotonic_ns()
        for tick in range(n_ticks + 1):
            with self.cond:
                version = self.protocol.adopt_newest(self.plant.t_s)
                config = self.view.configs[version]
            if version != adopted:  # a live lie: the normals are those that never lied
                adopted = version
                for a in config.adversaries:
                    self.liars.setdefault(a.id, a)
                metrics.set_normals(normal_indices(with_liars(self.scenario, self.liars.values())))
            if self.lockstep:
                states = [msgspec.structs.replace(x, config_version=version) for x in self.plant.states()]
            else:  # each UAV's command delay, for its agent to predict over
                with self.cond:
                    delays = [self.protocol.delay_s[uid] for uid in self.ids]
                states = [
                    msgspec.structs.replace(x, config_version=version, command_delay_s=d)
                    for x, d in zip(self.plant.states(), delays)
                ]
            if self.shards == 1:
                self.newest_states = states
            if tick == n_ticks or self.stop.is_set():
                if self.shards > 1:
                    tick_pub.put(encode(PlantTick(tick, states[0].t_s, version, end=True)))
                    gathered = self._gather(states)
                    if gathered is None:
                        end = PlantEnd(states[0].tick, states[0].t_s, "stopped")
                        break
                    states = self.newest_states = gathered
                self._observe(metrics, states)
                status_pub.put(encode(self._status(states[0].t_s, version, metrics)))  # the run's last
                end = PlantEnd(states[0].tick, states[0].t_s, "duration" if tick == n_ticks else "stopped")
                break
            # once a second, and at once on a new event: a watcher hears it as it happens, however
            # fast the loop (a lockstep run may end within a second of its first contact)
            if time.monotonic() >= next_status or metrics.event_count != events:
                next_status, events = time.monotonic() + STATUS_S, metrics.event_count
                status_pub.put(encode(self._status(states[0].t_s, version, metrics)))
            if not self.running.is_set():
                t_s = states[0].t_s
                t0 += self._hold(lambda t_s=t_s, v=version: status_pub.put(encode(self._status(t_s, v, metrics))))
            if self.shards > 1:  # the shards fly the tick too, at the version stamped here
                tick_pub.put(encode(PlantTick(tick, states[0].t_s, version)))
            self._publish(pubs, states)
            swarm_states = self._gather(states)
            if swarm_states is None:  # (a shard fell silent: the run ends, failed)
                end = PlantEnd(states[0].tick, states[0].t_s, "stopped")
                break
            self.newest_states = swarm_states
            self._observe(metrics, swarm_states)  # while the agents work on this tick
            if self.lockstep:
                self._apply(states, self._lockstep_commands(pubs, states))
                self.plant.step()
            else:
                with self.cond:
                    commands = self.protocol.held(states, time.monotonic_ns())
                self._apply(states, commands)
                self.plant.step()
                delay = t0 + (tick + 1) * period_ns - time.monotonic_ns()
                if delay > 0:
                    self.stop.wait(delay / 1e9)
        self.final_states = self.plant.states() if self.shards == 1 else self.newest_states
        end_pub.put(encode(end))  # the end of the run, then the token: a process by hand leaves on both
        alive.undeclare()
        # A moment before the session closes: what is still queued when it closes is lost (measured:
        # 1 agent of 256 over four namespaces heard the token go and no end, and left on the silence)
        time.sleep(END_LINGER_S)
        return metrics

    def _await_all_up(self) -> None:
        """Until every agent (and shard, and the recorder) listens: tick 0 waits for them, as long
        as they keep coming up (``START_TIMEOUT_S`` for the next one; woken every 0.1 s: SIGTERM)."""
        deadline, up = time.monotonic() + START_TIMEOUT_S, 0
        with self.cond:
            while not (self._all_up() or self.stop.is_set()) and time.monotonic() < deadline:
                self.cond.wait(0.1)
                if len(self.alive_agents) + len(self.alive_shards) > up:  # (a big swarm still coming up)
                    up = len(self.alive_agents) + len(self.alive_shards)
                    deadline = time.monotonic() + START_TIMEOUT_S

    def _hold(self, still_here: Callable[[], None]) -> int:
        """Paused: hold the clock (``still_here`` once a second) until resumed or stopped; the
        pause in ns, which realtime takes out of its schedule and every watchdog (lockstep: 0)."""
        paused_from_ns = time.monotonic_ns()
        while not self.running.is_set() and not self.stop.is_set():
            if self.running.wait(STATUS_S) or self.stop.is_set():
                break
            still_here()
        resumed_ns = time.monotonic_ns()
        if self.lockstep:
            return 0
        with self.cond:
            self.protocol.resumed(paused_from_ns, resumed_ns)
        return resumed_ns - paused_from_ns

    def _declare_lead(self) -> tuple:
        """What only the lead (or the one plant) declares: the pause, ``plant/states``, the
        liveliness it waits on, its shards' states; its tick, end and token."""
        s, swarm, counts, block = self.session, self.swarm, self.counts, zenoh.CongestionControl.BLOCK
        subscribe(s, keys.run_control(swarm), decoder(RunControl), self._on_run_control, counts)
        s.declare_queryable(keys.plant_states(swarm), self._on_states_query)
        s.liveliness().declare_subscriber(keys.alive(swarm, "agent", "*"), self._on_alive, history=True)
        tick_pub = None  # (one plant: no shards to tell)
        if self.shards > 1:
            tick_pub = hot_publisher(s, keys.plant_tick(swarm))
            s.liveliness().declare_subscriber(keys.wire(swarm, "*", "*"), self._on_wire, history=True)
        for k in range(1, self.shards):
            subscribe(s, keys.shard_states(swarm, k), decoder(ShardStates), self._shard_handler(k), counts)
        if self.await_recorder:
            s.liveliness().declare_subscriber(keys.alive(swarm, "recorder", 0), self._on_alive, history=True)
        end_pub = s.declare_publisher(keys.plant_end(swarm), congestion_control=block)
        alive = s.liveliness().declare_token(keys.alive(swarm, "plant", 0))
        return tick_pub, end_pub, alive

    def _follow(self, pubs) -> None:
        """A shard (not the lead): fly each of the lead's ticks as it comes, in lockstep, with
        the version it stamps; send the lead the states of each; end on its end, when it
        goes, or on a signal."""
        s, swarm = self.session, self.swarm
        states_pub = hot_publisher(s, keys.shard_states(swarm, self.shard))
        subscribe(s, keys.plant_tick(swarm), decoder(PlantTick), self._on_tick, self.counts)
        alive = s.liveliness().declare_token(keys.alive(swarm, "plant", self.shard))
        status_pub = s.declare_publisher(keys.status(swarm, "plant", self.shard))
        protocol = self.protocol
        while True:
            with self.cond:  # (woken by the lead's tick, a configuration, the lead's going, a signal)

                def ready() -> bool:
                    known = bool(self.ticks) and self.ticks[0].config_version in self.view.configs
                    return known or self.stop.is_set() or (self.lead_seen and 0 not in self.alive_shards)

                self.cond.wait_for(ready, timeout=STATUS_S)
                if self.stop.is_set() or (self.lead_seen and 0 not in self.alive_shards):
                    break
                if not ready():
                    status_pub.put(encode(self._shard_status()))
                    continue
                tick = self.ticks.pop(0)
                protocol.adopt(tick.config_version, tick.t_s)
            states = [msgspec.structs.replace(x, config_version=tick.config_version) for x in self.plant.states()]
            states_pub.put(encode(ShardStates(tick.tick, states, protocol.late_ticks)))
            self.counts.sent += 1
            if tick.end:
                break
            self._publish(pubs, states)
            self._apply(states, self._lockstep_commands(pubs, states))
            self.plant.step()
        status_pub.put(encode(self._shard_status()))
        self.final_states = self.plant.states()
        alive.undeclare()

    def _shard_status(self) -> Status:
        counts = self.counts
        t_s = self.plant.t_s
        return Status(
            "plant",
            self.shard,
            counts.sent,
            counts.received,
            counts.malformed,
            t_s,
            self.protocol.version,
            rejected=self.rejected(),
        )

    def shard_part(self) -> ShardPart:
        """A shard's part of the run summary."""
        protocol, period_s = self.protocol, self.scenario.control_period_s
        uav = {
            str(uid): {**self._vehicle_figures(uid), **protocol.law_fault_figures(uid, period_s)} for uid in self.ids
        }
        counts = {
            "sent": self.counts.sent,
            "received": self.counts.received,
            "malformed": self.counts.malformed,
            "late_ticks": protocol.late_ticks,
            "rejected": self.rejected(),
        }
        return ShardPart(self.shard, {k: v for k, v in uav.items() if v}, counts)

    def _status(self, t_s: float, version: int, metrics: SwarmMetrics) -> Status:
        counts, ids = self.counts, self.all_ids
        contacts = {ids[k]: GroundContact(*c) for k, c in enumerate(metrics.contact) if c is not None}
        return Status(
            "plant",
            0,
            counts.sent,
            counts.received,
            counts.malformed,
            t_s,
            version,
            rejected=self.rejected(),
            watchdog={} if self.lockstep else self.watchdog(),
            flipped_at_s={ids[k]: t for k, t in enumerate(metrics.flip_t_s) if t is not None},
            ground_contact=contacts,
        )

    def watchdog(self) -> dict[int, str]:
        """Each UAV's step on the watchdog's ladder now (realtime)."""
        with self.cond:
            return dict(self.protocol.step)

    def rejected(self) -> dict[str, dict[str, int]]:
        """Every message the plant dropped: undecodable (``counts``) or not valid (the clock)."""
        with self.cond:
            return combined(self.counts.rejections.by_key, self.protocol.rejected.by_key)

    def _observe(self, metrics: SwarmMetrics, states: list[State]) -> None:
        metrics.observe_attitude(states)
        metrics.observe(
            states[0].t_s,
            [self.view.beta(u, x) for u, x in zip(self.all_ids, states)],
            [euler_from_quat(x.quat_wxyz)[2] for x in states],
        )

    def _lockstep_commands(self, pubs, states: list[State]) -> list[Optional[Command]]:
        """Wait for every command answering the tick (re-sending the states while some are
        missing), at most ``GIVE_UP_S``; the commands, None where none came."""
        tick = states[0].tick
        deadline = time.monotonic() + GIVE_UP_S
        protocol = self.protocol
        with self.cond:
            while not protocol.complete(tick) and not self.stop.is_set() and time.monotonic() <= deadline:
                if not self.cond.wait_for(lambda: protocol.complete(tick), timeout=RESEND_S):
                    self.cond.release()
                    try:
                        self._publish(pubs, states)
                    finally:
                        self.cond.acquire()
            return protocol.take(tick)

    def _apply(self, states: list[State], commands: list[Optional[Command]]) -> None:
        with self.cond:
            flown = self.protocol.fly(states, commands, self.plant.params.hover_thrust_n)
        for k, command in enumerate(flown):
            self.plant.apply(k, command)

    def _vehicle_figures(self, uid: int) -> dict:
        """Where the vehicle tracks onboard, what its loops went through (else the agent's)."""
        tracker = self.protocol.trackers.get(uid)
        if tracker is None:
            return {}
        return {
            "governor_active_s": tracker.governor_ticks * self.scenario.control_period_s,
            "saturated_ticks": tracker.saturated_ticks,
            "max_thrust_fraction": tracker.max_thrust_fraction,
        }

    def summary(self, metrics: SwarmMetrics, wall_s: float) -> PlantPart:
        """This process's part of the run summary."""
        sim_s = metrics.last_t_s
        protocol = self.protocol
        uav = {
            str(uid): UavResult(
                st.pos_world_m,
                self.view.beta(uid, st),
                euler_from_quat(st.quat_wxyz)[2],
                max_tilt_deg=metrics.max_tilt_deg(k),
                flipped=metrics.flipped(k),
                max_body_rate_rad_s=metrics.max_body_rate_rad_s(k),
                **metrics.events(k),
                **self._vehicle_figures(uid),
                **(
                    protocol.law_fault_figures(uid, self.scenario.control_period_s)
                    if uid in protocol.law_faults
                    else {}
                ),
            )
            for k, (uid, st) in enumerate(zip(self.all_ids, self.final_states))
        }
        counts = {
            "sent": self.counts.sent,
            "received": self.counts.received,
            "malformed": self.counts.malformed,
            "late_ticks": protocol.late_ticks,
            "failsafe_ticks": protocol.failsafe_ticks,
            "states_queries": self.states_queries,
            "rejected": self.rejected(),
        }
        latency = None
        if not self.lockstep:
            lat = protocol.latency_us
            latency = Latency(percentile(lat, 0.5), percentile(lat, 0.99), len(lat))
            for uid in self.ids:  # each UAV's own: a faulted link shows in its UAV's figures
                mine = protocol.latency_us_by_uav[uid]
                uav[str(uid)] = msgspec.structs.replace(
                    uav[str(uid)],
                    control_latency_us=Latency(percentile(mine, 0.5), percentile(mine, 0.99), len(mine)),
                    failsafe_ticks=protocol.failsafe_ticks_by_uav[uid],
                    watchdog_ticks={k: n for k, n in protocol.step_ticks[uid].items() if n},
                    command_delay_s=protocol.delay_s[uid],
                )
        return PlantPart(
            sim_s,
            wall_s,
            sim_s / wall_s if wall_s > 0 else None,
            protocol.version,
            Outcome.of(metrics),
            uav,
            counts,
            latency,
            normals_of(with_liars(self.scenario, self.liars.values()), metrics),  # (the trimming: the supervisor's)
        )


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    clock: str = "lockstep",
    duration_s: Optional[float] = None,
    summary_out: Optional[str] = None,
    await_recorder: bool = False,
    trackers: Optional[Callable[[Scenario], Mapping[int, Tracker]]] = None,
    shard: int = 0,
    shards: int = 1,
) -> int:
    """``trackers``: the scenario -> each UAV's own loops, where it tracks its agent's
    references onboard (the law's, given by the caller: the plant assumes none).
    ``shard`` of ``shards``: this process flies that contiguous range of the UAVs
    (:mod:`corral.plant.shards`; 0 is the lead). Exit 1 if the run ended early (a shard fell
    silent)."""
    with open_session(conf) as session:
        node = PlantNode(
            session,
            scenario_path,
            swarm=swarm,
            clock=clock,
            await_recorder=await_recorder,
            trackers=trackers,
            shard=shard,
            shards=shards,
        )
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: node.stop.set())
        duration_s = node.scenario.duration_s if duration_s is None else duration_s
        wall0 = time.perf_counter()
        metrics = node.run(duration_s)
        wall_s = time.perf_counter() - wall0
        if summary_out:
            part = node.summary(metrics, wall_s) if metrics is not None else node.shard_part()
            Path(summary_out).write_bytes(msgspec.json.encode(part))
    if node.failure:
        print(f"corral plant: {node.failure}", file=sys.stderr, flush=True)
        return 1
    return 0

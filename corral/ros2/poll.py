"""What both live ROS 2 bridges share (``corral ros2 --rmw zenoh``, :mod:`corral.ros2.process`,
and ``--rmw dds``, :mod:`corral.ros2.dds`): reading the swarm, building and serialising a
poll's messages, and the process around it. They differ only in their :class:`Sink`, where
a topic's CDR goes and what says whether someone watches it.

Reads as the Foxglove bridge does (:mod:`corral.foxglove.process`): the states by asking the
plant's ``plant/states`` ``rate_hz`` times a second of wall time (never a subscriber on
``uav/<i>/state``: that would add a receiver to every state the plant sends), but only while
the sink says someone watches one of its topics, and it builds and sends a topic's messages
only while someone watches it; ``config`` (and one ``config`` query at start). Everything
decoded is validated (:class:`corral.ros2.model.Ros2Model`, :mod:`corral.validate`); what is
refused or does not decode is counted and dropped, and printed on stderr at exit.

A poll's messages (:meth:`Poller.poll`): one ``/tf`` with every UAV's transform, each UAV's
pose and odometry, and for a complete tick ``/corral/swarm`` and, at most :data:`MARKERS_HZ`
times a second, ``/corral/markers``; each serialised once by :meth:`Ros2Model.serialize`
(CDR, little-endian, with its encapsulation header), the same bytes whatever the sink. Every
stamp is the wall clock when the states came (a live ROS 2 graph runs on wall time; the
simulation time is ``t_s`` in ``/corral/swarm``).

:func:`serve` is the process: the first line on stdout is ``ros2: <the bridge's line>`` once
the bridge is up; everything later goes to stderr. SIGINT / SIGTERM stop it; started by hand
(not by ``corral up``) it also stops at the plant's end of run or after ``--plant-silence-s``
without a plant (:mod:`corral.net.plant_watch`). At exit it prints on stderr the CPU time it
took while serving and while starting (``bench/ros2_cost.py`` reads it from the run dir's
``ros2-0.log``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Optional, Protocol

import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import Config
from corral.net.connect import open_session
from corral.net.plant_states import ask_states
from corral.net.plant_watch import PlantWatch
from corral.net.receive import Counts, get, subscribe
from corral.ros2.model import MARKERS, TF, Ros2Model
from corral.scenario import Scenario, load

MARKERS_HZ = 10.0  # /corral/markers at most this often (of wall time): it is for the eye, and the dearest
STATES_QUERY_S = 0.2  # longest wait for the plant's answer in one round
CONFIG_QUERY_S = 2.0


class Sink(Protocol):
    """Where a bridge's topics go: one publisher per topic of its :attr:`topics` (topic ->
    message type)."""

    topics: dict[str, str]

    def watched(self, topic: str) -> bool:
        """Whether a subscriber somewhere matches ``topic`` now."""

    def publish(self, topic: str, payload: bytes) -> None:
        """Send one message's CDR (with its encapsulation header) on ``topic``."""


class Bridge(Sink, Protocol):
    """A :class:`Sink` that is up: its first line (after ``ros2: ``), and its end."""

    line: str

    def close(self) -> None: ...


class Poller:
    """The swarm ``swarm`` on ``session``, read for ROS 2: the configuration (kept by the
    model), and :meth:`poll`, one round of states into a sink."""

    def __init__(self, session: zenoh.Session, swarm: str, scenario: Scenario) -> None:
        self.session, self.swarm = session, swarm
        self.ids = list(scenario.ids)
        self.model = Ros2Model(scenario)
        self.lock = threading.Lock()  # the model: the poller's states, Zenoh's config callback
        self.counts = Counts()
        self.last_tick = -1
        self.next_markers_s = 0.0

    def start(self) -> list:
        """Subscribe to the configuration and ask for the version in force; the handles (keep them)."""
        handles = [subscribe(self.session, keys.config(self.swarm), decoder(Config), self.on_config, self.counts)]
        for config in get(
            self.session, keys.config(self.swarm), decoder(Config), timeout_s=CONFIG_QUERY_S, counts=self.counts
        ):
            self.counts.received += 1
            self.on_config(config)
        return handles

    def on_config(self, config: Config) -> None:
        with self.lock:
            self.model.telemetry.config(config)

    def config_version(self) -> int:
        """The newest configuration version read (for a service that edits it)."""
        with self.lock:
            return self.model.telemetry.view.newest.version

    def poll(self, sink: Sink) -> None:
        """One ``plant/states`` query: the messages of its tick, on every topic of ``sink``
        someone watches (none: no query either, and the plant is not asked)."""
        watched = {topic for topic in sink.topics if sink.watched(topic)}
        if not watched:
            return
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, counts=self.counts)
        if not states or len(states) != len(self.ids) or states[0].tick == self.last_tick:
            return
        self.last_tick = states[0].tick
        self.counts.received += len(states)
        t_ns, now_s = time.time_ns(), time.monotonic()
        with self.lock:
            out = [
                pair for i, s in zip(self.ids, states) for pair in self.model.state(i, s, t_ns, watched.__contains__)
            ]
            ticked = self.model.tick(t_ns, markers=MARKERS in watched and now_s >= self.next_markers_s)
        if any(topic == MARKERS for topic, _ in ticked):
            self.next_markers_s = now_s + 1.0 / MARKERS_HZ
        transforms = [t for topic, m in out if topic == TF for t in m.transforms]
        if transforms:  # one /tf message a poll, with every UAV's transform (out: watched topics only)
            self.send(sink, TF, self.model.T["TFMessage"](transforms=transforms))
        for topic, message in out + ticked:
            if topic != TF and topic in watched:  # (ticked may hold /corral/swarm unwatched)
                self.send(sink, topic, message)

    def send(self, sink: Sink, topic: str, message: Any) -> None:
        sink.publish(topic, self.model.serialize(message, sink.topics[topic]))


def serve(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    rate_hz: float,
    plant_silence_s: Optional[float],
    open_bridge: Callable[[zenoh.Session, Poller], Bridge],
) -> int:
    """The bridge process (the module docstring): ``open_bridge(session, poller)`` makes the
    bridge once the configuration is read. ``plant_silence_s``: started by hand, stop at the
    plant's end of run or after this long without it (exit 1); None: a child of ``corral
    up``, which stops it."""
    line_out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # the first line goes here ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever libraries print, to stderr
    scenario = load(scenario_path)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_session(conf) as session:
        poller = Poller(session, swarm, scenario)
        handles = poller.start()
        bridge = open_bridge(session, poller)
        watch = None
        if plant_silence_s is not None:
            watch = PlantWatch(
                session,
                swarm,
                period_s=scenario.control_period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: stop.set(),
                who="ros2",
                counts=poller.counts,
            )
        alive = session.liveliness().declare_token(keys.alive(swarm, "ros2", 0))
        print(f"ros2: {bridge.line}", file=line_out, flush=True)
        period_s = 1.0 / rate_hz
        next_s = serving_s = time.monotonic()
        serving_cpu_s = time.process_time()
        try:
            while not stop.is_set():
                poller.poll(bridge)
                next_s = max(next_s + period_s, time.monotonic())
                stop.wait(max(0.0, next_s - time.monotonic()))
        finally:
            alive.undeclare()
            bridge.close()
        del handles
    rejected = poller.model.telemetry.rejected.by_key
    if rejected or poller.counts.malformed:
        print(f"corral ros2: rejected {rejected}, malformed {poller.counts.malformed}", file=sys.stderr)
    cpu_s, wall_s = time.process_time() - serving_cpu_s, time.monotonic() - serving_s
    print(
        f"corral ros2: serving {cpu_s:.3f} s of CPU in {wall_s:.3f} s ({100 * cpu_s / wall_s:.1f} % of a core), "
        f"starting {serving_cpu_s:.3f} s",
        file=sys.stderr,
    )
    line_out.close()
    return watch.exit_code() if watch is not None else 0

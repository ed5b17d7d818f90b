"""``corral foxglove SCENARIO --swarm ID [ZENOH] [--host H] [--port P]``: the live swarm on
Foxglove's WebSocket protocol (foxglove-sdk's server), a Zenoh client off the loop.

Reads, as the dashboard does (:mod:`corral.dashboard.process`): the states by asking the plant's
``plant/states`` at ``rate_hz`` of wall time (it does not subscribe to ``uav/<i>/state``:
a subscriber would add a receiver to every state the plant sends), but only while a
Foxglove client subscribes to a channel the states feed (``/uav/<i>/transform``,
``/uav/<i>/state``, ``/scene``, ``/swarm``; none: the plant is not asked), ``config`` (and one
``config`` query at start, for the version in force), the agents' ``status/agent/*``. The
agents' shares and commands only on demand: a Zenoh subscriber on ``uav/<i>/share`` or
``uav/<i>/cmd`` is declared when a Foxglove client subscribes to ``/uav/<i>/share`` or
``/uav/<i>/cmd`` and undeclared after the last one leaves (while it exists, agent i sends
each of those messages to one more receiver). Writes nothing on the wire but its
liveliness token ``alive/foxglove/0``.

Serves the channels of the export (:mod:`corral.foxglove.export`): ``/uav/<i>/transform``,
``/scene``, ``/scene/static``, ``/uav/<i>/state``, ``/uav/<i>/share``, ``/uav/<i>/cmd``,
``/uav/<i>/status``, ``/swarm``, ``/config`` (these two re-sent once a second, for
clients that join late). Messages are
logged at the wall clock of their arrival, Foxglove's live time; the simulation time is
in each JSON message's ``t_s``. Everything decoded is validated first
(:class:`corral.telemetry.Telemetry`); what is refused is counted and, at exit,
printed on stderr. The first line on stdout is ``foxglove: ws://HOST:PORT`` once the
server listens (the next free port if PORT is busy); everything later goes to stderr.
The server only sends: it offers no services, parameters or client publishing.
SIGINT / SIGTERM stop it; started by hand (not by ``corral up``) it also stops at the plant's
end of run or after ``--plant-silence-s`` without a plant (:mod:`corral.net.plant_watch`).
"""

from __future__ import annotations

import os
import queue
import signal
import sys
import threading
import time
from typing import Any, Optional

import foxglove
import msgspec
import zenoh
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel

from corral import keys
from corral.codec import decoder
from corral.foxglove.model import CONFIG, SCENE, STATIC, SWARM, topic_schemas, uav_topic
from corral.foxglove.scene import Scene, frame_transform
from corral.messages import Command, Config, Share, Status
from corral.net.connect import open_session
from corral.net.plant_states import ask_states
from corral.net.plant_watch import PlantWatch
from corral.net.receive import Counts, get, subscribe
from corral.scenario import load
from corral.telemetry import Telemetry

RATE_HZ = 30.0  # plant/states queries per second of wall time
STATES_QUERY_S = 0.2  # longest wait for the plant's answer in one round
CONFIG_QUERY_S = 2.0
EVERY_S = 1.0  # the configuration in force and /scene/static are logged again this often
PORT_TRIES = 20  # PORT, PORT + 1, ... while busy
_encode = msgspec.json.Encoder().encode


class Bridge:
    """The channels of one swarm on a foxglove-sdk context, fed from Zenoh."""

    def __init__(self, session: zenoh.Session, swarm: str, scenario, context: foxglove.Context) -> None:
        self.session, self.swarm, self.ids = session, swarm, list(scenario.ids)
        self.model = Telemetry(scenario)
        self.scene = Scene(self.ids, scenario.box.bounds)
        self.lock = threading.Lock()  # the model: the main thread's states, Zenoh's callbacks
        self.counts = Counts()
        self.channels: dict[str, Any] = {
            topic: foxglove.Channel(topic, schema=schema, context=context)
            for topic, schema in topic_schemas(self.ids).items()
        }
        self.transforms = {i: FrameTransformChannel(uav_topic(i, "transform"), context=context) for i in self.ids}
        self.scene_channel = SceneUpdateChannel(SCENE, context=context)
        self.static_channel = SceneUpdateChannel(STATIC, context=context)
        # what the states feed: a channel has sinks while a Foxglove client subscribes to it
        self.polled: list[Any] = [*self.transforms.values(), self.scene_channel, self.channels[SWARM]]
        self.polled += [self.channels[uav_topic(i, "state")] for i in self.ids]
        self.config_value = self.model.initial()
        self.on_demand: dict[str, tuple[str, Any, Any]] = {}  # topic -> (key, decoder, value of)
        for i in self.ids:
            self.on_demand[uav_topic(i, "share")] = (keys.share(swarm, i), decoder(Share), self._value_of("share", i))
            self.on_demand[uav_topic(i, "cmd")] = (keys.cmd(swarm, i), decoder(Command), self._value_of("cmd", i))
        self.requests: queue.Queue[tuple[str, bool]] = queue.Queue()  # (topic, subscribe?) from the server
        self.watchers: dict[str, int] = {}  # topic -> Foxglove clients subscribed
        self.subscribers: dict[str, zenoh.Subscriber] = {}
        self.last_tick = -1

    def _value_of(self, kind: str, uav_id: int):
        method = self.model.share if kind == "share" else self.model.command

        def handle(message: Any) -> None:
            with self.lock:
                value = method(uav_id, message)
            if value is not None:
                self.log_json(uav_topic(uav_id, kind), value)

        return handle

    def log_json(self, topic: str, value: dict[str, Any]) -> None:
        self.channels[topic].log(_encode(value), log_time=time.time_ns())

    # -- what always flows
    def start(self) -> list:
        """Subscribe to the configuration and the agents' statuses, ask for the version in
        force; the handles (keep them)."""
        handles = [
            subscribe(self.session, keys.config(self.swarm), decoder(Config), self.on_config, self.counts),
            subscribe(
                self.session, keys.status(self.swarm, "agent", "*"), decoder(Status), self.on_status, self.counts
            ),
        ]
        for config in get(self.session, keys.config(self.swarm), decoder(Config), timeout_s=CONFIG_QUERY_S):
            self.counts.received += 1
            self.on_config(config)
        self.log_json(CONFIG, self.config_value)
        return handles

    def on_config(self, config: Config) -> None:
        with self.lock:
            value = self.model.config(config)
            if value is not None:
                self.config_value = value
        if value is not None:
            self.log_json(CONFIG, value)

    def on_status(self, status: Status) -> None:
        with self.lock:
            got = self.model.status(status)
        if got is not None:
            self.log_json(uav_topic(got[0], "status"), got[1])

    def poll(self) -> None:
        """One ``plant/states`` query: the transforms, states, scene and swarm of its tick
        (no client subscribed to any of them: no query either, and the plant is not asked)."""
        if not any(channel.has_sinks() for channel in self.polled):
            return
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, counts=self.counts)
        if not states or len(states) != len(self.ids) or states[0].tick == self.last_tick:
            return
        self.last_tick = states[0].tick
        self.counts.received += len(states)
        t_ns = time.time_ns()
        with self.lock:
            values = {i: self.model.state(i, s) for i, s in zip(self.ids, states)}
            tick = self.model.complete_tick()
            swarm = self.model.swarm(tick) if tick is not None else None
        for (i, value), state in zip(values.items(), states):
            if value is not None:
                self.transforms[i].log(frame_transform(i, state, t_ns), log_time=t_ns)
                self.channels[uav_topic(i, "state")].log(_encode(value), log_time=t_ns)
        if tick is not None:
            self.scene_channel.log(self.scene.update(tick, t_ns), log_time=t_ns)
            self.channels[SWARM].log(_encode(swarm), log_time=t_ns)

    def again(self) -> None:
        """What changes seldom, for clients that joined since: the configuration in force and
        ``/scene/static``."""
        with self.lock:
            value = self.config_value
        self.log_json(CONFIG, value)
        t_ns = time.time_ns()
        self.static_channel.log(self.scene.static(t_ns), log_time=t_ns)

    # -- shares and commands on demand (the server's callbacks only queue; the main loop acts)
    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in self.on_demand:
            self.requests.put((channel.topic, True))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in self.on_demand:
            self.requests.put((channel.topic, False))

    def serve_requests(self) -> None:
        while True:
            try:
                topic, wanted = self.requests.get_nowait()
            except queue.Empty:
                return
            n = self.watchers[topic] = max(0, self.watchers.get(topic, 0) + (1 if wanted else -1))
            if n > 0 and topic not in self.subscribers:
                key, decode, handle = self.on_demand[topic]
                self.subscribers[topic] = subscribe(self.session, key, decode, handle, self.counts)
            elif n == 0 and topic in self.subscribers:
                self.subscribers.pop(topic).undeclare()


def start_server(bridge: Bridge, context: foxglove.Context, name: str, host: str, port: int):
    """foxglove-sdk's WebSocket server on ``host``: PORT, or the next free one."""
    for candidate in range(port, min(port + PORT_TRIES, 65536)):
        try:
            return foxglove.start_server(name=name, host=host, port=candidate, context=context, server_listener=bridge)
        except RuntimeError as exc:
            if "bind" not in str(exc).lower():
                raise
    raise RuntimeError(f"no free port in {port}..{port + PORT_TRIES - 1} on {host}")


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    host: str,
    port: int,
    rate_hz: float = RATE_HZ,
    plant_silence_s: Optional[float] = None,
) -> int:
    """``plant_silence_s``: started by hand, stop at the plant's end of run or after this
    long without it (exit 1); None: a child of ``corral up``, which stops it."""
    url_out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # the URL line goes here ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever libraries print, to stderr
    scenario = load(scenario_path)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    context = foxglove.Context()
    with open_session(conf) as session:
        bridge = Bridge(session, swarm, scenario, context)
        handles = bridge.start()
        watch = None
        if plant_silence_s is not None:
            watch = PlantWatch(
                session,
                swarm,
                period_s=scenario.control_period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: stop.set(),
                who="foxglove",
                counts=bridge.counts,
            )
        server = start_server(bridge, context, f"corral {scenario.name} ({swarm})", host, port)
        token = session.liveliness().declare_token(keys.alive(swarm, "foxglove", 0))
        print(f"foxglove: ws://{host}:{server.port}", file=url_out, flush=True)
        period_s = 1.0 / rate_hz
        next_s = next_again_s = time.monotonic()
        try:
            while not stop.is_set():
                bridge.serve_requests()
                bridge.poll()
                now = time.monotonic()
                if now >= next_again_s:
                    next_again_s = now + EVERY_S
                    bridge.again()
                next_s = max(next_s + period_s, time.monotonic())
                stop.wait(max(0.0, next_s - time.monotonic()))
        finally:
            server.stop()
            token.undeclare()
        del handles
    rejected = bridge.model.rejected.by_key
    if rejected or bridge.counts.malformed:
        print(f"corral foxglove: rejected {rejected}, malformed {bridge.counts.malformed}", file=sys.stderr)
    url_out.close()
    return watch.exit_code() if watch is not None else 0

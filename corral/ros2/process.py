"""``corral ros2 SCENARIO --swarm ID [ZENOH] [--domain N] [--rate-hz HZ]``: the live swarm
on ROS 2 topics, speaking rmw_zenoh's wire on the swarm's own Zenoh network: a Zenoh
client off the loop, so that a ROS 2 machine (Jazzy or later, ``RMW_IMPLEMENTATION=rmw_zenoh_cpp``)
connected to the swarm's router sees node ``/corral_<swarm>`` and its topics.

Reads as the Foxglove bridge does (:mod:`corral.foxglove.process`): the states by
asking the plant's ``plant/states`` ``rate_hz`` times a second of wall time (never a
subscriber on ``uav/<i>/state``: that would add a receiver to every state the plant
sends), but only while a subscriber somewhere matches one of its topics' keys (Zenoh's
matching status: ``ros2 topic list`` needs only the tokens, ``ros2 topic echo`` and RViz2
subscribe), and it builds and sends a topic's messages only while one matches it;
``config`` (and one ``config`` query at start). Everything decoded is validated
(:class:`corral.ros2.model.Ros2Model`, :mod:`corral.validate`); what is refused or
does not decode is counted and dropped, and printed on stderr at exit.

Writes, in rmw_zenoh's format (:mod:`corral.ros2.keys`, :mod:`corral.ros2.attachment`):
one Zenoh publisher per topic of :func:`corral.ros2.model.topics` on its data key
``<domain>/<topic>/<DDS type>/<RIHS01 hash>`` (a poll's messages: one ``/tf`` with every
UAV's transform, each UAV's pose and odometry, and for a complete tick ``/corral/swarm``
and, at most :data:`MARKERS_HZ` times a second, ``/corral/markers``), each message a CDR
payload with the 33-byte attachment (sequence number from 1, the wall clock in ns, the publisher's GID);
the liveliness tokens of the node (``NN``, node id 0) and of each publisher (``MP``,
entity ids 1, 2, ... in topic order, its QoS: reliable, volatile, keep last 100 on
``/tf`` as tf2's broadcaster, 10 elsewhere); the services ``/corral/edit``, ``/corral/pause``,
``/corral/resume`` and ``/corral/reset`` (:mod:`corral.ros2.services`, entity ids after the
publishers'), each request sent on to the supervisor's ``config/edit`` unless ``--no-edits``;
and corral's own ``alive/ros2/0``. Every
stamp is the wall clock when the states came (a live ROS 2 graph runs on wall time; the
simulation time is ``t_s`` in ``/corral/swarm``). The first line on stdout is ``ros2:
node /corral_<swarm>, domain N, K topics`` once every token is declared; everything later
goes to stderr. SIGINT / SIGTERM stop it; started by hand (not by ``corral up``) it also
stops at the plant's end of run or after ``--plant-silence-s`` without a plant
(:mod:`corral.net.plant_watch`). At exit it prints on stderr the CPU time it took while
serving and while starting (``bench/ros2_cost.py`` reads it from the run dir's ``ros2-0.log``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Optional

import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import Config
from corral.net.connect import open_session
from corral.net.plant_states import ask_states
from corral.net.plant_watch import PlantWatch
from corral.net.receive import Counts, get, subscribe
from corral.ros2.attachment import Attachment, encode, gid_of
from corral.ros2.keys import RATE_HZ, Qos, data_key, node_name, node_token, publisher_token
from corral.ros2.model import MARKERS, TF, Ros2Model, topics
from corral.ros2.services import Services
from corral.scenario import load

MARKERS_HZ = 10.0  # /corral/markers at most this often (of wall time): it is for the eye, and the dearest
STATES_QUERY_S = 0.2  # longest wait for the plant's answer in one round
CONFIG_QUERY_S = 2.0
NODE_ID = 0
TF_QOS = Qos(depth=100)  # tf2_ros's TransformBroadcaster
TOPIC_QOS = Qos(depth=10)


class _Publisher:
    """One topic's Zenoh publisher, its type, its liveliness token's key, GID and sequence,
    and whether a subscriber anywhere matches its key (Zenoh's matching listener keeps it)."""

    def __init__(self, publisher: zenoh.Publisher, msgtype: str, key: str, token: str) -> None:
        self.publisher, self.msgtype, self.key, self.token = publisher, msgtype, key, token
        self.gid = gid_of(token)
        self.sequence = 0
        self.watched = False
        self.listener = publisher.declare_matching_listener(self._on_matching)
        self.watched = publisher.matching_status.matching

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        self.watched = status.matching


class Ros2Bridge:
    """The ROS 2 topics of one swarm on ``session``, in ROS domain ``domain``."""

    def __init__(self, session: zenoh.Session, swarm: str, scenario, domain: int, *, edits: bool = True) -> None:
        self.session, self.swarm, self.domain = session, swarm, domain
        self.ids = list(scenario.ids)
        self.model = Ros2Model(scenario)
        self.lock = threading.Lock()  # the model: the main thread's states, Zenoh's config callback
        self.counts = Counts()
        self.zid = str(session.info.zid())
        self.node = node_name(swarm)
        self.node_token_key = node_token(domain, self.zid, NODE_ID, self.node)
        self.publishers: dict[str, _Publisher] = {}
        hashes: dict[str, str] = {}
        for entity_id, (topic, msgtype) in enumerate(topics(self.ids).items(), start=1):
            type_hash = hashes.setdefault(msgtype, self.model.store.hash_rihs01(msgtype))
            key = data_key(domain, topic, msgtype, type_hash)
            qos = TF_QOS if topic == TF else TOPIC_QOS
            token = publisher_token(domain, self.zid, NODE_ID, entity_id, self.node, topic, msgtype, type_hash, qos)
            self.publishers[topic] = _Publisher(session.declare_publisher(key), msgtype, key, token)
        self.services = Services(
            session,
            swarm,
            self.model.store,
            domain=domain,
            zid=self.zid,
            node_id=NODE_ID,
            node=self.node,
            first_entity_id=len(self.publishers) + 1,
            edits=edits,
            version=self.config_version,
        )
        self.tokens: list[Any] = []
        self.last_tick = -1
        self.next_markers_s = 0.0

    def start(self) -> list:
        """Subscribe to the configuration, ask for the version in force, declare the graph's
        liveliness tokens (node, then each publisher) and the services; the handles (keep them)."""
        handles = [subscribe(self.session, keys.config(self.swarm), decoder(Config), self.on_config, self.counts)]
        for config in get(
            self.session, keys.config(self.swarm), decoder(Config), timeout_s=CONFIG_QUERY_S, counts=self.counts
        ):
            self.counts.received += 1
            self.on_config(config)
        liveliness = self.session.liveliness()
        self.tokens = [liveliness.declare_token(self.node_token_key)]
        self.tokens += [liveliness.declare_token(p.token) for p in self.publishers.values()]
        self.services.start()
        return handles

    def on_config(self, config: Config) -> None:
        with self.lock:
            self.model.telemetry.config(config)

    def config_version(self) -> int:
        """The newest configuration version the bridge knows."""
        with self.lock:
            return self.model.telemetry.view.newest.version

    def publish(self, topic: str, message: Any) -> None:
        p = self.publishers[topic]
        p.sequence += 1
        payload = self.model.serialize(message, p.msgtype)
        p.publisher.put(payload, attachment=encode(Attachment(p.sequence, time.time_ns(), p.gid)))

    def watched(self, topic: str) -> bool:
        return self.publishers[topic].watched

    def poll(self) -> None:
        """One ``plant/states`` query: the messages of its tick, on every topic a subscriber
        matches (none: no query either, and the plant is not asked)."""
        if not any(p.watched for p in self.publishers.values()):
            return
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, counts=self.counts)
        if not states or len(states) != len(self.ids) or states[0].tick == self.last_tick:
            return
        self.last_tick = states[0].tick
        self.counts.received += len(states)
        t_ns, now_s = time.time_ns(), time.monotonic()
        with self.lock:
            out = [pair for i, s in zip(self.ids, states) for pair in self.model.state(i, s, t_ns, self.watched)]
            ticked = self.model.tick(t_ns, markers=self.watched(MARKERS) and now_s >= self.next_markers_s)
        if any(topic == MARKERS for topic, _ in ticked):
            self.next_markers_s = now_s + 1.0 / MARKERS_HZ
        transforms = [t for topic, m in out if topic == TF for t in m.transforms]
        if transforms and self.watched(TF):  # one /tf message a poll, with every UAV's transform
            self.publish(TF, self.model.T["TFMessage"](transforms=transforms))
        for topic, message in out + ticked:
            if topic != TF and self.watched(topic):  # (out holds only watched topics; ticked may not)
                self.publish(topic, message)

    def close(self) -> None:
        self.services.close()
        for token in self.tokens:
            token.undeclare()
        for p in self.publishers.values():
            p.listener.undeclare()
            p.publisher.undeclare()


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    domain: int,
    rate_hz: float = RATE_HZ,
    plant_silence_s: Optional[float] = None,
    edits: bool = True,
) -> int:
    """``plant_silence_s``: started by hand, stop at the plant's end of run or after this
    long without it (exit 1); None: a child of ``corral up``, which stops it. ``edits``:
    whether the services send edits on to the supervisor (else each is answered refused)."""
    line_out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # the first line goes here ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever libraries print, to stderr
    scenario = load(scenario_path)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_session(conf) as session:
        bridge = Ros2Bridge(session, swarm, scenario, domain, edits=edits)
        handles = bridge.start()
        watch = None
        if plant_silence_s is not None:
            watch = PlantWatch(
                session,
                swarm,
                period_s=scenario.control_period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: stop.set(),
                who="ros2",
                counts=bridge.counts,
            )
        alive = session.liveliness().declare_token(keys.alive(swarm, "ros2", 0))
        print(f"ros2: node /{bridge.node}, domain {domain}, {len(bridge.publishers)} topics", file=line_out, flush=True)
        period_s = 1.0 / rate_hz
        next_s = serving_s = time.monotonic()
        serving_cpu_s = time.process_time()
        try:
            while not stop.is_set():
                bridge.poll()
                next_s = max(next_s + period_s, time.monotonic())
                stop.wait(max(0.0, next_s - time.monotonic()))
        finally:
            alive.undeclare()
            bridge.close()
        del handles
    sc = bridge.services.counts
    print(f"corral ros2: services: {sc.requests} requests, {sc.malformed} malformed, {sc.busy} busy", file=sys.stderr)
    rejected = bridge.model.telemetry.rejected.by_key
    if rejected or bridge.counts.malformed:
        print(f"corral ros2: rejected {rejected}, malformed {bridge.counts.malformed}", file=sys.stderr)
    cpu_s, wall_s = time.process_time() - serving_cpu_s, time.monotonic() - serving_s
    print(
        f"corral ros2: serving {cpu_s:.3f} s of CPU in {wall_s:.3f} s ({100 * cpu_s / wall_s:.1f} % of a core), "
        f"starting {serving_cpu_s:.3f} s",
        file=sys.stderr,
    )
    line_out.close()
    return watch.exit_code() if watch is not None else 0

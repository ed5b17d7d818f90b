"""``corral ros2 SCENARIO --swarm ID [ZENOH] [--domain N] [--rate-hz HZ]`` (``--rmw zenoh``, the
default): the live swarm on ROS 2 topics, speaking rmw_zenoh's wire on the swarm's own Zenoh
network: a Zenoh client off the loop, so that a ROS 2 machine (Jazzy or later,
``RMW_IMPLEMENTATION=rmw_zenoh_cpp``) connected to the swarm's router sees node
``/corral_<swarm>`` and its topics.

What it reads, builds and when, and the process around it, are :mod:`corral.ros2.poll`'s
(shared with the DDS node, :mod:`corral.ros2.dds`); this is its sink. "Watched" is Zenoh's
matching status of a topic's key: ``ros2 topic list`` needs only the tokens, ``ros2 topic
echo`` and RViz2 subscribe.

Writes, in rmw_zenoh's format (:mod:`corral.ros2.keys`, :mod:`corral.ros2.attachment`):
one Zenoh publisher per topic of :func:`corral.ros2.model.topics` on its data key
``<domain>/<topic>/<DDS type>/<RIHS01 hash>``, each message a CDR payload with the 33-byte
attachment (sequence number from 1, the wall clock in ns, the publisher's GID); the liveliness
tokens of the node (``NN``, node id 0) and of each publisher (``MP``, entity ids 1, 2, ... in
topic order, its QoS: reliable, volatile, keep last 100 on ``/tf`` as tf2's broadcaster, 10
elsewhere); the services ``/corral/edit``, ``/corral/pause``, ``/corral/resume`` and
``/corral/reset`` (:mod:`corral.ros2.services`, entity ids after the publishers'), each
request sent on to the supervisor's ``config/edit`` unless ``--no-edits``; and corral's own
``alive/ros2/0``. The first line on stdout is ``ros2: node
/corral_<swarm>, domain N, K topics`` once every token is declared.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Optional

import zenoh

from corral.ros2.attachment import Attachment, encode, gid_of
from corral.ros2.keys import RATE_HZ, Qos, data_key, node_name, node_token, publisher_token
from corral.ros2.model import TF, topics
from corral.ros2.poll import Poller, serve
from corral.ros2.services import Services

NODE_ID = 0
TF_QOS = Qos(depth=100)  # tf2_ros's TransformBroadcaster
TOPIC_QOS = Qos(depth=10)


class _Publisher:
    """One topic's Zenoh publisher, its liveliness token's key, GID and sequence, and whether
    a subscriber anywhere matches its key (Zenoh's matching listener keeps it)."""

    def __init__(self, publisher: zenoh.Publisher, key: str, token: str) -> None:
        self.publisher, self.key, self.token = publisher, key, token
        self.gid = gid_of(token)
        self.sequence = 0
        self.watched = False
        self.listener = publisher.declare_matching_listener(self._on_matching)
        self.watched = publisher.matching_status.matching

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        self.watched = status.matching


class Ros2Bridge:
    """The ROS 2 topics of one swarm (``poller``'s) on ``session`` in rmw_zenoh's wire, in ROS
    domain ``domain``: a :class:`corral.ros2.poll.Sink`, its tokens declared once made."""

    def __init__(self, session: zenoh.Session, poller: Poller, domain: int, *, edits: bool = True) -> None:
        self.session, self.domain = session, domain
        self.topics = topics(poller.ids)
        self.zid = str(session.info.zid())
        self.node = node_name(poller.swarm)
        self.node_token_key = node_token(domain, self.zid, NODE_ID, self.node)
        self.publishers: dict[str, _Publisher] = {}
        hashes: dict[str, str] = {}
        for entity_id, (topic, msgtype) in enumerate(self.topics.items(), start=1):
            type_hash = hashes.setdefault(msgtype, poller.model.store.hash_rihs01(msgtype))
            key = data_key(domain, topic, msgtype, type_hash)
            qos = TF_QOS if topic == TF else TOPIC_QOS
            token = publisher_token(domain, self.zid, NODE_ID, entity_id, self.node, topic, msgtype, type_hash, qos)
            self.publishers[topic] = _Publisher(session.declare_publisher(key), key, token)
        liveliness = session.liveliness()  # the graph's tokens: the node, then each publisher
        self.tokens: list[Any] = [liveliness.declare_token(self.node_token_key)]
        self.tokens += [liveliness.declare_token(p.token) for p in self.publishers.values()]
        self.services = Services(
            session,
            poller.swarm,
            poller.model.store,
            domain=domain,
            zid=self.zid,
            node_id=NODE_ID,
            node=self.node,
            first_entity_id=len(self.publishers) + 1,
            edits=edits,
            version=poller.config_version,
        )
        self.services.start()
        self.line = f"node /{self.node}, domain {domain}, {len(self.publishers)} topics"

    def watched(self, topic: str) -> bool:
        return self.publishers[topic].watched

    def publish(self, topic: str, payload: bytes) -> None:
        p = self.publishers[topic]
        p.sequence += 1
        p.publisher.put(payload, attachment=encode(Attachment(p.sequence, time.time_ns(), p.gid)))

    def close(self) -> None:
        self.services.close()
        print(self.services.counts.line(), file=sys.stderr)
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
    """The process (:func:`corral.ros2.poll.serve`) with this bridge. ``edits``: whether the
    services send edits on to the supervisor (else each is answered refused)."""
    return serve(
        conf,
        scenario_path,
        swarm=swarm,
        rate_hz=rate_hz,
        plant_silence_s=plant_silence_s,
        open_bridge=lambda session, poller: Ros2Bridge(session, poller, domain, edits=edits),
    )

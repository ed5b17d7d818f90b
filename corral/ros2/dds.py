"""``corral ros2 SCENARIO --swarm ID [ZENOH] --rmw dds [--domain N] [--rate-hz HZ]``: the live
swarm as a native ROS 2 node, through ROS 2's own client library (rclpy, on the RMW the
machine is set for: Jazzy's default is ``rmw_fastrtps_cpp``, Fast DDS), so that any stock ROS 2
machine on the same network and ``ROS_DOMAIN_ID`` sees node ``/corral_<swarm>`` and its
topics with nothing to set. One process off the loop, as the rmw_zenoh bridge
(:mod:`corral.ros2.process`): a Zenoh client of the swarm, reading it as that bridge does
(:mod:`corral.ros2.poll`: ``config``, ``plant/states`` only while someone watches,
everything validated), and an rclpy node in ROS domain N with one publisher per topic of
:func:`corral.ros2.model.topics`, typed with the installed message packages' classes
(``tf2_msgs``, ``geometry_msgs``, ``nav_msgs``, ``visualization_msgs``, ``std_msgs``),
QoS reliable, volatile, keep last 100 on ``/tf`` (as tf2's broadcaster) and 10 elsewhere.

Each message is :class:`corral.ros2.model.Ros2Model`'s CDR, the bytes the rmw_zenoh bridge
sends, handed to ``Publisher.publish`` as serialized bytes (rclpy publishes them as they
are). "Watched" is the publisher's matched subscription count (``get_subscription_count()``
> 0). Without ``tf2_msgs`` (not on PyPI; ``corral ros2-interfaces`` builds it) ``/tf`` is
left out, and the first line says so. Its services, the rmw_zenoh bridge's four
(``/corral/edit``, ``/corral/pause``, ``/corral/resume``, ``/corral/reset``), are
:mod:`corral.ros2.dds_services`' (:func:`main` attaches them first).

DDS discovery is the RMW's own: by default Fast DDS finds its peers by multicast on every
interface, like any ROS 2 node; ``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``ROS_STATIC_PEERS`` and a
Fast DDS profile (``FASTRTPS_DEFAULT_PROFILES_FILE``: Jazzy's Fast DDS 2.14 reads that name)
confine it as they do any node. The
first line on stdout is ``ros2: node /corral_<swarm>, domain N, K topics, <rmw>``.

**The hook.** An rclpy executor spins the node in a thread of its own from the start, so
services and subscriptions can be added to it: :func:`main`'s ``attach`` functions are each
called with the :class:`Ros2DdsNode` (its :attr:`~Ros2DdsNode.node`, the rclpy ``Node``;
:attr:`~Ros2DdsNode.session`, the swarm's Zenoh session; :attr:`~Ros2DdsNode.swarm`;
:attr:`~Ros2DdsNode.poller`) before the first line is printed, and may return a function the
node calls at its close, before the node is destroyed.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable, Iterable
from typing import Any, Optional

import rclpy
import zenoh
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import get_rmw_implementation_identifier

from corral.ros2 import dds_services
from corral.ros2.keys import RATE_HZ, node_name
from corral.ros2.model import TF, TF_TYPE, topics
from corral.ros2.poll import Poller, serve

TF_DEPTH, TOPIC_DEPTH = 100, 10  # keep last: tf2_ros's TransformBroadcaster's on /tf, rclpy's usual 10 elsewhere
SHUTDOWN_S = 2.0  # longest wait for the executor (twice: its shutdown, its thread), within corral up's 5 s grace


def qos(depth: int) -> QoSProfile:
    """Reliable, volatile, keep last ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def message_class(msgtype: str) -> Optional[type]:
    """The installed message class of ``pkg/msg/Name`` (None: its package is not installed)."""
    package, _, name = msgtype.split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
    except ModuleNotFoundError as exc:
        if exc.name not in (package, f"{package}.msg"):
            raise
        return None
    return getattr(module, name)


class Ros2DdsNode:
    """Node ``/corral_<swarm>`` of ``poller``'s swarm in ROS domain ``domain``, on an rclpy
    context of its own, spun by an executor in a thread: a :class:`corral.ros2.poll.Sink`.
    :attr:`node` is the rclpy ``Node``, :attr:`session` the swarm's Zenoh session (the
    module docstring: the hook)."""

    def __init__(self, session: zenoh.Session, poller: Poller, domain: int) -> None:
        self.session, self.poller, self.swarm, self.domain = session, poller, poller.swarm, domain
        self.context = Context()
        # (no signal handlers of rclpy's: the process's own SIGINT / SIGTERM stop it)
        rclpy.init(args=[], context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(node_name(poller.swarm), context=self.context)
        classes = {topic: message_class(msgtype) for topic, msgtype in topics(poller.ids).items()}
        self.missing = [topic for topic, cls in classes.items() if cls is None]
        self.topics = {topic: msgtype for topic, msgtype in topics(poller.ids).items() if classes[topic] is not None}
        self.publishers = {
            topic: self.node.create_publisher(classes[topic], topic, qos(TF_DEPTH if topic == TF else TOPIC_DEPTH))
            for topic in self.topics
        }
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, name="rclpy-executor", daemon=True)
        self.thread.start()
        self.on_close: list[Callable[[], None]] = []
        self.rmw = get_rmw_implementation_identifier()
        self.line = (
            f"node {self.node.get_fully_qualified_name()}, domain {domain}, {len(self.topics)} topics, {self.rmw}"
        )
        if TF in self.missing:
            self.line += f" (no {TF}: {TF_TYPE.split('/')[0]} is not installed; corral ros2-interfaces builds it)"

    def watched(self, topic: str) -> bool:
        return self.publishers[topic].get_subscription_count() > 0

    def publish(self, topic: str, payload: bytes) -> None:
        self.publishers[topic].publish(payload)

    def close(self) -> None:
        for done in reversed(self.on_close):
            done()
        self.executor.shutdown(timeout_sec=SHUTDOWN_S)
        self.thread.join(SHUTDOWN_S)
        self.node.destroy_node()
        self.context.try_shutdown()


def open_node(
    session: zenoh.Session, poller: Poller, domain: int, attach: Iterable[Callable[[Ros2DdsNode], Any]] = ()
) -> Ros2DdsNode:
    """The node, with each of ``attach`` called on it (a callable it returns: run at close)."""
    dds = Ros2DdsNode(session, poller, domain)
    try:
        for add in attach:
            done = add(dds)
            if callable(done):
                dds.on_close.append(done)
    except BaseException:
        dds.close()
        raise
    return dds


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    domain: int,
    rate_hz: float = RATE_HZ,
    plant_silence_s: Optional[float] = None,
    attach: Iterable[Callable[[Ros2DdsNode], Any]] = (),
    edits: bool = True,
) -> int:
    """The process (:func:`corral.ros2.poll.serve`) with this node and its services
    (:mod:`corral.ros2.dds_services`; ``edits``: whether they send edits on to the supervisor,
    else each is answered refused); ``attach``: the hook (the module docstring)."""
    attach = [dds_services.attach(edits), *attach]
    return serve(
        conf,
        scenario_path,
        swarm=swarm,
        rate_hz=rate_hz,
        plant_silence_s=plant_silence_s,
        open_bridge=lambda session, poller: open_node(session, poller, domain, attach),
    )

"""A stock rclpy subscriber of corral's ROS 2 topics, run as its own process by the tests and
the bench (``python tests/ros2_listener.py --node NAME ...``, in the environment of
``ros2_env.loopback_env``): what a ROS 2 machine sees of ``corral ros2 --rmw dds``.

It subscribes (default QoS: reliable, volatile, keep last 10) to ``/corral/uav_<i>/pose`` of
every ``--uav``, ``/corral/uav_<first>/odom``, ``/corral/markers``, ``/corral/swarm`` and,
when ``tf2_msgs`` imports, ``/tf`` (``--graph-only``: to nothing). Once node ``--node`` is in
the graph and every subscription has matched a publisher, it prints ``matched`` on stdout
and takes the graph's view (node names, topic types, each publisher's QoS as discovery
reports it); it ends when the node has left the graph (the run is over) or after
``--timeout-s`` (exit 1), and prints one JSON line of what it received: per topic the count
and the last message's frames, position, /tf's child frames, the markers' namespaces, the
swarm JSON's keys.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

try:
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None


def _xyz(p) -> list[float]:
    return [p.x, p.y, p.z]


def summarise(topic: str, m) -> dict:
    """What the report keeps of a topic's last message."""
    if isinstance(m, PoseStamped):
        return {"frame_id": m.header.frame_id, "position": _xyz(m.pose.position), "stamp_s": m.header.stamp.sec}
    if isinstance(m, Odometry):
        return {
            "frame_id": m.header.frame_id,
            "child_frame_id": m.child_frame_id,
            "position": _xyz(m.pose.pose.position),
            "linear": _xyz(m.twist.twist.linear),
        }
    if isinstance(m, MarkerArray):
        return {"namespaces": sorted({k.ns for k in m.markers}), "n": len(m.markers)}
    if isinstance(m, String):
        return {"keys": sorted(json.loads(m.data))}
    return {  # /tf
        "parents": [t.header.frame_id for t in m.transforms],
        "children": [t.child_frame_id for t in m.transforms],
        "positions": {t.child_frame_id: _xyz(t.transform.translation) for t in m.transforms},
    }


def graph(node: Node, topics: list[str]) -> dict:
    """The graph's view: nodes, topic types, the publishers' QoS."""
    qos = {}
    for topic in topics:
        qos[topic] = [
            {
                "node": f"{i.node_namespace.rstrip('/')}/{i.node_name}",
                "type": i.topic_type,
                "reliability": i.qos_profile.reliability.name,
                "durability": i.qos_profile.durability.name,
                "history": i.qos_profile.history.name,
                "depth": i.qos_profile.depth,
            }
            for i in node.get_publishers_info_by_topic(topic)
        ]
    return {
        "nodes": [f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()],
        "types": {name: types for name, types in node.get_topic_names_and_types()},
        "qos": qos,
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--node", required=True, help="the corral node's name, without its slash")
    ap.add_argument("--uav", type=int, nargs="+", required=True)
    ap.add_argument("--graph-only", action="store_true")
    ap.add_argument("--timeout-s", type=float, default=120.0)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("corral_test_listener")
    kinds = {f"/corral/uav_{i}/pose": PoseStamped for i in args.uav}
    kinds |= {f"/corral/uav_{args.uav[0]}/odom": Odometry, "/corral/markers": MarkerArray, "/corral/swarm": String}
    if TFMessage is not None:
        kinds["/tf"] = TFMessage
    counts = {topic: 0 for topic in kinds}
    last: dict[str, dict] = {}

    def on(topic: str):
        def receive(m) -> None:
            counts[topic] += 1
            last[topic] = summarise(topic, m)

        return receive

    subs = [] if args.graph_only else [node.create_subscription(k, t, on(t), 10) for t, k in kinds.items()]
    deadline = time.monotonic() + args.timeout_s
    seen, view, code = False, None, 1
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        present = args.node in {name for name, _ in node.get_node_names_and_namespaces()}
        if not seen and present and all(s.get_publisher_count() > 0 for s in subs):
            if args.graph_only and not any(t.startswith("/corral/") for t, _ in node.get_topic_names_and_types()):
                continue
            seen, view = True, graph(node, list(kinds))
            print("matched", flush=True)
        elif seen and not present:
            code = 0
            break
    report = {"tf2_msgs": TFMessage is not None, "graph": view, "counts": counts, "last": last}
    print(json.dumps(report), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())

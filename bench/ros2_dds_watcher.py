"""The DDS watcher of ``bench/ros2_cost.py``: a stock rclpy node in its own process (in the
domain of ``ROS_DOMAIN_ID``, DDS confined as its environment says) that subscribes to every
topic of paper-sim's swarm (:func:`corral.ros2.model.topics`; ``/tf`` when ``tf2_msgs``
imports) on ``on`` and drops them on ``off``, a command a line on stdin. It says ``ready``
once its node is up; it answers ``on``
once every subscription has matched a publisher (at once with ``--no-publisher``: the control,
a domain nobody publishes on) and ``off N`` with the messages received since ``on``; an rclpy
executor spins it in a thread. Ends at the end of stdin.

    python bench/ros2_dds_watcher.py [--no-publisher]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from corral.ros2.dds import message_class  # noqa: E402
from corral.ros2.model import topics  # noqa: E402

IDS = (1, 2, 3, 4)  # paper-sim's UAVs
MATCH_TIMEOUT_S = 30.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-publisher", action="store_true", help="answer on at once: nobody publishes here")
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("corral_bench_watcher")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    kinds = {t: cls for t, m in topics(IDS).items() if (cls := message_class(m)) is not None}
    received, subs = [0], []
    print("ready", flush=True)

    def count(_message) -> None:
        received[0] += 1

    for line in sys.stdin:
        if line.strip() == "on":
            received[0] = 0
            subs = [node.create_subscription(cls, topic, count, 10) for topic, cls in kinds.items()]
            deadline = time.monotonic() + MATCH_TIMEOUT_S
            while not args.no_publisher and not all(s.get_publisher_count() > 0 for s in subs):
                if time.monotonic() > deadline:
                    print("unmatched", flush=True)
                    return 1
                time.sleep(0.01)  # (a bench: the graph's view of the publishers arrives)
            print("on", flush=True)
        elif line.strip() == "off":
            for s in subs:
                node.destroy_subscription(s)
            subs = []
            print(f"off {received[0]}", flush=True)
    executor.shutdown()
    spinning.join()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

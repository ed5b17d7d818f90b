"""``corral up --foxglove [PORT]`` and ``--ros2 [DOMAIN]``: the supervisor's side of the
two bridges.

Each starts its bridge (``corral foxglove``, :mod:`corral.foxglove.process`; ``corral
ros2``, :mod:`corral.ros2.process`) as one more child of the supervisor, a Zenoh client of
its router like the dashboard, and prints the bridge's first stdout line on the
supervisor's stderr beside the dashboard's URL: ``foxglove: ws://127.0.0.1:PORT`` once it
listens (bound to 127.0.0.1), ``ros2: node /corral_<swarm>, domain N, K topics`` once its
liveliness tokens are declared, with the router a ROS 2 machine must connect to (``--ros2-rmw
dds``: ``..., K topics, rmw_fastrtps_cpp`` once the rclpy node is up, :mod:`corral.ros2.dds`).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

from corral.up.children import Child

HOST = "127.0.0.1"  # the Foxglove bridge's WebSocket binds loopback


def _announce(child: Child, prefix: bytes, name: str, suffix: str = "") -> None:
    """Print each line of ``child``'s stdout that starts with ``prefix`` (on a thread)."""

    def announce() -> None:
        for line in child.stdout:
            if line.startswith(prefix):
                print(f"{line.decode().strip()}{suffix}", file=sys.stderr, flush=True)

    threading.Thread(target=announce, name=name, daemon=True).start()


def start_foxglove(start: Callable[..., Child], net: list[str], scenario_path: str, port: int) -> Child:
    """Start the Foxglove bridge with ``start`` (the supervisor's: role, id, then the
    arguments after ``corral``) as child ``foxglove 0``, on the Zenoh flags ``net``; returns
    the child."""
    child = start("foxglove", 0, "foxglove", scenario_path, *net, "--host", HOST, "--port", str(port))
    _announce(child, b"foxglove: ", "foxglove-url")
    return child


def start_ros2(
    start: Callable[..., Child], net: list[str], scenario_path: str, domain: int, router: str, rmw: str = "zenoh"
) -> Child:
    """Start the ROS 2 bridge with ``start`` as child ``ros2 0``, on the Zenoh flags ``net``,
    in ROS domain ``domain``, on ``rmw`` (zenoh, dds); returns the child. ``router``: the
    endpoint named in the announcement of the rmw_zenoh bridge (a DDS node's names its RMW)."""
    child = start("ros2", 0, "ros2", scenario_path, *net, "--domain", str(domain), "--rmw", rmw)
    _announce(child, b"ros2: ", "ros2-line", f", router {router}" if rmw == "zenoh" else "")
    return child

"""``corral up --ros2 [DOMAIN]``: the supervisor's side of the ROS 2 bridge.

Starts ``corral ros2`` (:mod:`corral.commands.ros2_live`) as one more child of the
supervisor, a Zenoh client of its router like the dashboard and the Foxglove bridge, and
prints the bridge's first stdout line (``ros2: node /corral_<swarm>, domain N, K topics``,
once its liveliness tokens are declared) on the supervisor's stderr with the router a ROS 2
machine must connect to. Kept apart from :mod:`corral.commands.supervisor` so that a run
without ``--ros2`` imports none of it.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

from corral.commands.children import Child


def start_ros2(start: Callable[..., Child], net: list[str], scenario_path: str, domain: int, router: str) -> Child:
    """Start the bridge with ``start`` (the supervisor's: role, id, then the arguments after
    ``corral``) as child ``ros2 0``, on the Zenoh flags ``net``, in ROS domain ``domain``;
    returns the child. ``router``: the endpoint named in the announcement."""
    child = start("ros2", 0, "ros2", scenario_path, *net, "--domain", str(domain))

    def announce() -> None:
        for line in child.stdout:
            if line.startswith(b"ros2: "):
                print(f"{line.decode().strip()}, router {router}", file=sys.stderr, flush=True)

    threading.Thread(target=announce, name="ros2-line", daemon=True).start()
    return child

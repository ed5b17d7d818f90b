"""``corral up --foxglove [PORT]``: the supervisor's side of the Foxglove bridge.

Starts ``corral foxglove`` (:mod:`corral.commands.foxglove_live`) as one more child of the
supervisor, a Zenoh client of its router like the dashboard, bound to 127.0.0.1, and
prints the bridge's first stdout line (``foxglove: ws://127.0.0.1:PORT``, once it
listens) on the supervisor's stderr, beside the dashboard's URL. Kept apart from
:mod:`corral.commands.supervisor` so that a run without ``--foxglove`` imports none of it.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable

from corral.commands.children import Child

HOST = "127.0.0.1"


def start_foxglove(start: Callable[..., Child], net: list[str], scenario_path: str, port: int) -> Child:
    """Start the bridge with ``start`` (the supervisor's: role, id, then the arguments after
    ``corral``) as child ``foxglove 0``, on the Zenoh flags ``net``; returns the child."""
    child = start("foxglove", 0, "foxglove", scenario_path, *net, "--host", HOST, "--port", str(port))

    def announce() -> None:
        for line in child.stdout:
            if line.startswith(b"foxglove: "):
                print(line.decode().strip(), file=sys.stderr, flush=True)

    threading.Thread(target=announce, name="foxglove-url", daemon=True).start()
    return child

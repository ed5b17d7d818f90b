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
from typing import Any

HOST = "127.0.0.1"


def start_foxglove(supervisor: Any, scenario_path: str, port: int) -> Any:
    """Start the bridge as ``supervisor``'s child ``foxglove 0``; returns the child."""
    net = ["--connect", supervisor.router, "--swarm", supervisor.swarm]
    child = supervisor._start("foxglove", 0, "foxglove", scenario_path, *net, "--host", HOST, "--port", str(port))

    def announce() -> None:
        for line in child.proc.stdout:
            if line.startswith(b"foxglove: "):
                print(line.decode().strip(), file=sys.stderr, flush=True)

    threading.Thread(target=announce, name="foxglove-url", daemon=True).start()
    return child

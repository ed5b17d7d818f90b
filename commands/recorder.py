"""``corral record``: every message of a swarm, as it arrives, into an MCAP file.

Reads ``corral/<swarm>/**`` (states, shares, commands, config, status, ...); writes
nothing on the wire but its liveliness token ``alive/recorder/0``. Log time (and publish
time) is the wall clock at arrival; the simulation time is in each message. The file is
flushed at least once a second (a finished chunk goes to disk), so a killed recorder
loses at most the last second; :func:`commands.recording.read` reads such a file.
"""

from __future__ import annotations

import queue
import signal
import threading
import time
from pathlib import Path

import zenoh

from commands.recording import McapRecorder
from corral import keys

FLUSH_S = 1.0


def main(conf: zenoh.Config, scenario_path: str, *, swarm: str, out: str) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    inbox: queue.Queue[tuple[str, bytes, int]] = queue.Queue()
    scenario_text = Path(scenario_path).read_text()
    with (
        McapRecorder(out, metadata={"scenario": scenario_text, "runner": "up", "swarm": swarm}) as rec,
        zenoh.open(conf) as session,
    ):
        session.declare_subscriber(
            keys.everything(swarm), lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes(), time.time_ns()))
        )
        token = session.liveliness().declare_token(keys.alive(swarm, "recorder", 0))
        next_flush = time.monotonic() + FLUSH_S
        while not stop.is_set():
            try:
                topic, data, t_ns = inbox.get(timeout=0.1)
                rec.write(topic, data, log_time_ns=t_ns)
            except queue.Empty:
                pass
            if time.monotonic() >= next_flush:
                rec.flush()
                next_flush = time.monotonic() + FLUSH_S
        while not inbox.empty():
            topic, data, t_ns = inbox.get_nowait()
            rec.write(topic, data, log_time_ns=t_ns)
        token.undeclare()
    return 0

"""``corral record``: every message of a swarm, as it arrives, into an MCAP file.

Reads ``corral/<swarm>/**`` (states, shares, commands, config, status, ...); writes
nothing on the wire but its liveliness token ``alive/recorder/0``. Log time (and publish
time) is the wall clock at arrival; the simulation time is in each message. The file is
flushed at least once a second (a finished chunk goes to disk), so a killed recorder
loses at most the last second; :func:`corral.recording.mcap_file.read` reads such a file.
Started by hand (not by ``corral up``) it stops at the plant's end of run or after
``--plant-silence-s`` without a plant (:mod:`corral.net.plant_watch`).
"""

from __future__ import annotations

import queue
import signal
import threading
import time
from pathlib import Path
from typing import Optional

import zenoh

from corral import keys
from corral.net.connect import open_session
from corral.net.plant_watch import PlantWatch
from corral.recording.mcap_file import McapRecorder
from corral.scenario import load

FLUSH_S = 1.0
# Leaving with the plant (started by hand): what the others sent before the end may still be on
# its way through the router (measured over network namespaces: a lockstep run's last 10
# ticks of shares arrived after the plant's end), so it records on until the wire has been
# quiet this long, and at most DRAIN_MAX_S
DRAIN_QUIET_S = 0.3
DRAIN_MAX_S = 2.0


def main(
    conf: zenoh.Config, scenario_path: str, *, swarm: str, out: str, plant_silence_s: Optional[float] = None
) -> int:
    """``plant_silence_s``: started by hand, stop at the plant's end of run (the end itself
    recorded, and what is still on its way, :data:`DRAIN_QUIET_S`) or after this long
    without it (exit 1); None: a child of ``corral up``."""
    stop = threading.Event()
    leaving = threading.Event()  # the plant is gone: record what is on its way, then stop
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    inbox: queue.Queue[tuple[str, bytes, int]] = queue.Queue()
    scenario_text = Path(scenario_path).read_text()
    with (
        McapRecorder(out, metadata={"scenario": scenario_text, "runner": "up", "swarm": swarm}) as rec,
        open_session(conf) as session,
    ):
        session.declare_subscriber(
            keys.everything(swarm), lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes(), time.time_ns()))
        )
        token = session.liveliness().declare_token(keys.alive(swarm, "recorder", 0))
        watch = None
        if plant_silence_s is not None:
            watch = PlantWatch(
                session,
                swarm,
                period_s=load(scenario_path).control_period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: leaving.set(),
                who="record",
            )
        next_flush = time.monotonic() + FLUSH_S
        last_s, left_s = time.monotonic(), None
        while not stop.is_set():
            try:
                topic, data, t_ns = inbox.get(timeout=0.1)
                rec.write(topic, data, log_time_ns=t_ns)
                last_s = time.monotonic()
            except queue.Empty:
                pass
            now = time.monotonic()
            if now >= next_flush:
                rec.flush()
                next_flush = now + FLUSH_S
            if leaving.is_set():
                left_s = now if left_s is None else left_s
                if now - last_s >= DRAIN_QUIET_S or now - left_s >= DRAIN_MAX_S:
                    break
        while not inbox.empty():
            topic, data, t_ns = inbox.get_nowait()
            rec.write(topic, data, log_time_ns=t_ns)
        token.undeclare()
    return watch.exit_code() if watch is not None else 0

"""``corral router`` as a real process: clients meet through it; SIGINT ends it cleanly."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import pytest
import zenoh

from corral import keys
from corral.net.session import client_config, free_port

from conftest import process_fixture

TIMEOUT_S = 10.0


@pytest.fixture
@process_fixture
def router():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "corral", "router", "--listen", endpoint, "--swarm", "t"],
        stdout=subprocess.PIPE,
        text=True,
    )
    ready = threading.Event()
    threading.Thread(target=lambda: (proc.stdout.readline(), ready.set()), daemon=True).start()
    assert ready.wait(TIMEOUT_S), "router did not say it was listening"
    yield proc, endpoint
    if proc.poll() is None:
        proc.kill()
        proc.wait(TIMEOUT_S)


@pytest.mark.process
def test_two_clients_meet_through_the_router(router):
    proc, endpoint = router
    with zenoh.open(client_config(endpoint)) as a, zenoh.open(client_config(endpoint)) as b:
        alive = threading.Event()
        b.liveliness().declare_subscriber(keys.alive("t", "router", 0), lambda s: alive.set(), history=True)
        assert alive.wait(TIMEOUT_S), "the router's liveliness token is not visible"
        got, event = [], threading.Event()
        b.declare_subscriber(keys.state("t", 1), lambda s: (got.append(bytes(s.payload)), event.set()))
        # the subscription reaches a's side through the router asynchronously: put until heard
        for _ in range(100):
            a.put(keys.state("t", 1), b"x")
            if event.wait(0.1):
                break
        assert got and got[0] == b"x"
    proc.send_signal(signal.SIGINT)
    assert proc.wait(TIMEOUT_S) == 0

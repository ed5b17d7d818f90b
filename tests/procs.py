"""Helpers for the tests that run real processes: is a PID alive, wait for a condition
with a timeout (never a bare sleep), stop a ``corral up`` started by hand, a free loopback
port, how to launch Debian's Chromium headless (the flags of
docs/design.md#browser-tests-in-headless-chromium)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from corral.net.session import free_port  # noqa: F401  (the tests take it from here)

TIMEOUT_S = 30.0
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def pid_alive(pid: int) -> bool:
    """True while ``pid`` runs; a zombie of ours counts as gone."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_for(predicate, timeout_s: float = TIMEOUT_S, what: str = "condition") -> None:
    """Poll ``predicate`` (a file, or a set filled by callbacks) until true; fail after
    ``timeout_s`` naming ``what``."""
    event = threading.Event()
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        event.wait(0.05)


def stop_up(proc: subprocess.Popen, run_dir: Path) -> int:
    """SIGINT to a ``corral up`` started by hand (as Ctrl-C), and its exit code; it is
    killed if it does not end within ``TIMEOUT_S``, and so is every process of its run
    (``run_dir/run.json``) still alive after it."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
        info = run_dir / "run.json"
        for p in json.loads(info.read_text())["processes"] if info.exists() else ():
            if pid_alive(p["pid"]):
                os.kill(p["pid"], signal.SIGKILL)

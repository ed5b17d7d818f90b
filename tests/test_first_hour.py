"""What a newcomer meets in the first hour: ``make demo`` ends quietly on Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import threading

import pytest

from conftest import ROOT
from procs import TIMEOUT_S, wait_for


@pytest.mark.process
def test_make_demo_ends_quietly_on_ctrl_c():
    """Ctrl-C in a terminal is SIGINT to the whole foreground process group: make, its shell,
    corral up; make must not call that an error."""
    proc = subprocess.Popen(
        ["make", "-s", "demo"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        wait_for(
            lambda: any(x.startswith("dashboard: http://") for x in lines) or proc.poll() is not None,
            timeout_s=120.0,
            what="the demo's dashboard",
        )
        assert proc.poll() is None, "".join(lines)
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    reader.join(TIMEOUT_S)
    out = "".join(lines)
    assert proc.returncode == -signal.SIGINT, out  # (make itself ends by the signal, as Ctrl-C asks: no message)
    assert "make: ***" not in out and "interrupted by SIGINT" in out.splitlines()[-1], out

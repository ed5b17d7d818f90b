"""A live run dir is locked (:mod:`corral.up.run_lock`): one ``corral up`` per ``--run-dir``.

On real processes, every wait an event with a timeout:

- a second ``corral up`` on a live run's dir is refused, one line naming the first's PID, exit
  2, before it writes anything; the first flies on and ``corral edit`` still reaches it;
- the lock of a SIGKILLed ``corral up`` is taken over by the next one (once its children,
  which hold it too, have ended), which then flies;
- a lock whose holder was SIGKILLed is taken at once; one that a live holder's child still
  holds after the holder died is refused after the wait, then taken once the child ends.

And the pure parts: a lock file that names nobody, or a holder long gone, holds nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from corral.commands import cli
from corral.exit_codes import EXIT_BAD_INPUT
from corral.up import run_lock

from conftest import PAPER, ROOT, Watcher
from procs import TIMEOUT_S, pid_alive, wait_for

REFUSE_S = 5.0  # the refusal is one of the checks before anything starts: well within this


def corral(*args: str, timeout_s: float = TIMEOUT_S) -> tuple[int, str, str, float]:
    """``python -m corral ARGS`` to its end: exit code, stdout, stderr, wall seconds."""
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    t0 = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "corral", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s
    )
    return done.returncode, done.stdout, done.stderr, time.monotonic() - t0


def test_the_lock_file_says_who_holds_it_and_a_file_naming_nobody_holds_nothing(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / run_lock.LOCK_FILE).write_text("not json")  # a crashed writer's, or anyone's
    lock = run_lock.take(d, wait_s=0.0)
    try:
        info = run_lock.holder(d / run_lock.LOCK_FILE)
        assert info is not None and info["pid"] == os.getpid() and info["command"] == "corral up"
        with pytest.raises(run_lock.InUse) as refused:  # another open file description: flock says no
            run_lock.take(d, wait_s=0.0)
        assert f"{str(d)!r} is in use by corral up (pid {os.getpid()}, since " in str(refused.value)
        assert "\n" not in str(refused.value)
    finally:
        lock.release()
    run_lock.take(d, wait_s=0.0).release()  # released: free again


HOLD = (
    "import sys, subprocess\nfrom corral.up import run_lock\n"
    "lock = run_lock.take(sys.argv[1], command='holder')\n"
    "if len(sys.argv) > 2:  # a child that holds it too, as corral up's children do, until our stdin ends\n"
    "    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()'], pass_fds=(lock.fd,))\n"
    "    print(child.pid)\n"
    "print('locked', flush=True)\n"
    "sys.stdin.read()\n"
)


def _holder(run_dir: Path, *, with_child: bool = False) -> tuple[subprocess.Popen, int | None]:
    argv = [sys.executable, "-c", HOLD, str(run_dir)] + (["child"] if with_child else [])
    proc = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline()) if with_child else None
    assert proc.stdout.readline() == "locked\n"
    return proc, child


@pytest.mark.process
def test_a_lock_whose_holder_was_sigkilled_is_taken_at_once(tmp_path):
    proc, _ = _holder(tmp_path)
    try:
        t0 = time.monotonic()
        with pytest.raises(run_lock.InUse) as refused:
            run_lock.take(tmp_path)  # a live holder: at once, not after the wait for a dead one's children
        assert time.monotonic() - t0 < 1.0
        assert f"is in use by holder (pid {proc.pid}, since " in str(refused.value)
    finally:
        proc.kill()
        proc.wait(TIMEOUT_S)
    t0 = time.monotonic()
    lock = run_lock.take(tmp_path)  # what it wrote is still there; the kernel's lock is gone
    assert time.monotonic() - t0 < 1.0
    assert run_lock.holder(tmp_path / run_lock.LOCK_FILE)["pid"] == os.getpid()
    lock.release()


@pytest.mark.process
def test_a_dead_holder_s_child_keeps_the_lock_until_it_ends(tmp_path):
    proc, child = _holder(tmp_path, with_child=True)
    proc.kill()
    proc.wait(TIMEOUT_S)
    try:
        assert pid_alive(child)
        t0 = time.monotonic()
        with pytest.raises(run_lock.InUse) as refused:
            run_lock.take(tmp_path, wait_s=0.5)
        assert 0.5 <= time.monotonic() - t0 < 2.0  # it waited for the child, then said so
        assert f"is still held by a process of the run of holder (pid {proc.pid}, " in str(refused.value)
        assert "which has ended" in str(refused.value)
    finally:
        proc.stdin.close()  # the child's stdin too: it ends
    wait_for(lambda: not pid_alive(child), what="the child's end")
    run_lock.take(tmp_path, wait_s=0.0).release()


REALTIME = ("--clock", "realtime", "--duration", "60")


@pytest.mark.process
def test_a_second_corral_up_on_a_live_run_dir_is_refused_and_the_first_flies_on(up_factory):
    first = up_factory(*REALTIME)
    d = first.run_dir
    before = {p.name: p.stat().st_size for p in d.iterdir()}
    code, out, err, took_s = corral("up", str(PAPER), "--headless", "--run-dir", str(d), "--duration", "1")
    assert code == EXIT_BAD_INPUT, err
    assert err.count("\n") == 1 and "Traceback" not in out + err, err
    pid = first.info["supervisor_pid"]
    assert err.startswith(f"corral up: error: argument --run-dir: {str(d)!r} is in use by corral up (pid {pid}, since ")
    assert took_s < REFUSE_S, took_s
    # nothing of the first run's was touched: the same run.json, every log at least as long
    assert json.loads((d / "run.json").read_text())["supervisor_pid"] == pid
    assert all((d / name).stat().st_size >= size for name, size in before.items())
    assert {p.name for p in d.iterdir()} == set(before)
    assert first.proc.poll() is None and all(pid_alive(p) for p in first.pids())
    code, out, err, _ = corral("edit", "--run-dir", str(d), "set-weight", "1", "2", "1.5")
    assert code == 0 and out.startswith("accepted: "), (code, out, err)
    watcher = Watcher(first.info["router"], first.info["swarm"])
    try:  # it flies on: the plant's ticks go on past 1 s
        wait_for(lambda: watcher.tick >= 100, what="the first run's plant at 1 s")
    finally:
        watcher.close()
    code, err = first.interrupt()
    assert code == 130, err
    summary = json.loads(first.summary.read_text())
    assert summary["failures"] == [] and summary["sim_time_s"] >= 1.0


@pytest.mark.process
def test_the_lock_of_a_sigkilled_corral_up_is_taken_over(up_factory):
    first = up_factory(*REALTIME)
    d = first.run_dir
    first.proc.kill()  # SIGKILL: no clean-up of its own; the kernel drops its hold, its children end by themselves
    first.proc.wait(TIMEOUT_S)
    code, _out, err, took_s = corral("up", str(PAPER), "--headless", "--run-dir", str(d), "--duration", "1")
    assert code == 0, err
    info = json.loads((d / "run.json").read_text())
    assert info["supervisor_pid"] != first.info["supervisor_pid"]
    assert run_lock.holder(d / run_lock.LOCK_FILE)["pid"] == info["supervisor_pid"]
    assert not any(pid_alive(p) for p in first.pids())  # the first run's children had all gone

"""Shared fixtures: paths, a scenario from inline TOML, ``corral up`` as a child process
(:class:`Up`, the ``up_factory`` fixture) and a Zenoh client that watches a swarm (:class:`Watcher`).

The tiers (docs/testing.md): every test is exactly one of ``unit`` (no child process, no
socket, no Zenoh session), ``process`` (real children, sockets, Zenoh) or ``browser``
(headless Chromium, everything under ``tests/browser``); ``slow`` marks the long sweeps of
any tier. A test's tier is found here, not written by hand where it can be derived: under
``tests/browser`` it is ``browser``; a test that uses a fixture marked
:func:`process_fixture` (``up_factory``, the routers', proxies' and namespaces' fixtures),
even through another fixture, or carries ``@pytest.mark.process``, is ``process``; every
other test is ``unit``, and while a unit test runs (its fixtures' set-up included) starting
a process, opening a socket or a Zenoh session fails it with :class:`TierError`, so a new
test cannot forget its tier.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import matplotlib
import mujoco  # noqa: F401  (its import probes glfw's version in a child process: once, before any unit test)
import pytest
import zenoh

from corral import keys
from corral.codec import decoder
from corral.messages import State
from corral.net.session import client_config
from corral.scenario import Scenario, decode, load
from corral.validate import check_state, limits_of

from procs import TIMEOUT_S, pid_alive, wait_for

# What a library builds on its first use, built here, before any test and outside the unit
# tier's guard: on a machine that never ran it (a fresh CI machine, a new laptop, an empty
# MPLCONFIGDIR) matplotlib's first figure builds its font cache, and that runs ``fc-list`` as a
# child process, which the guard would refuse (the test would fail once, then pass once the
# cache exists). Importing font_manager builds it (or reads it, when it is there).
matplotlib.use("Agg")
from matplotlib import font_manager  # noqa: E402, F401

ROOT = Path(__file__).resolve().parent.parent
TOPOLOGIES = ROOT / "topologies"
SCENARIO_FILES = sorted(TOPOLOGIES.glob("*.toml"))
PAPER = TOPOLOGIES / "paper-sim.toml"


def agent_tracking(scenario):
    """``scenario`` with ``[control] tracking = "agent"`` (the shipped default is "onboard"):
    for tests of what the agent's own loops send, thrust and torque (or attitude) over the wire."""
    import msgspec

    return msgspec.structs.replace(scenario, control=msgspec.structs.replace(scenario.control, tracking="agent"))


def agent_tracking_file(directory: Path, path: Path = PAPER) -> Path:
    """A copy of the scenario file ``path`` in ``directory`` with ``[control] tracking =
    "agent"`` (as :func:`agent_tracking`), for a process that reads a file."""
    text = path.read_text()
    marker = "[control]\n"
    text = (
        text.replace(marker, marker + 'tracking = "agent"\n', 1)
        if marker in text
        else text + '\n[control]\ntracking = "agent"\n'
    )
    out = Path(directory) / f"{path.stem}-agent.toml"
    out.write_text(text)
    return out


TIERS = ("unit", "process", "browser")
# pyproject.toml's timeout (120 s) is four times the slowest test that is not slow (a browser
# test, 35 s on 2 cores); a slow sweep gets this instead (the fuzz test: 245 s there).
SLOW_TIMEOUT_S = 900
PROCESS_FIXTURES: set[str] = set()  # a test that uses one of these (directly or not) is a process test


def process_fixture(fn):
    """Put under ``@pytest.fixture``: every test that uses this fixture, even through another
    fixture, is in the process tier."""
    PROCESS_FIXTURES.add(fn.__name__)
    return fn


class TierError(AssertionError):
    """A test of the unit tier did something only a process test may do."""


def tier_of(item: pytest.Item) -> str:
    if "browser" in item.path.relative_to(ROOT / "tests").parts[:-1]:
        return "browser"
    if item.get_closest_marker("process") or PROCESS_FIXTURES & set(getattr(item, "fixturenames", ())):
        return "process"
    return "unit"


def pytest_collection_modifyitems(config, items):
    for item in items:
        declared = [t for t in TIERS if item.get_closest_marker(t)]
        tier = tier_of(item)
        if tier == "browser" and "process" in declared:
            declared.remove("process")  # a browser test runs processes too: its tier is browser
        if declared and declared != [tier]:
            raise pytest.UsageError(f"{item.nodeid}: marked {declared} but its tier is {tier!r}")
        item.add_marker(getattr(pytest.mark, tier))
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))


def _refuse(what: str, nodeid: str):
    def refuse(*_args, **_kw):
        raise TierError(
            f"{nodeid} is in the unit tier but {what}: mark it @pytest.mark.process (tests/conftest.py, tiers)"
        )

    return refuse


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """While a unit test runs (set-up, call, tear-down), no child process, socket or Zenoh session."""
    if tier_of(item) != "unit":
        return (yield)
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(subprocess.Popen, "__init__", _refuse("started a process", item.nodeid))
        mp.setattr(os, "fork", _refuse("forked", item.nodeid))
        mp.setattr(socket.socket, "bind", _refuse("bound a socket", item.nodeid))
        mp.setattr(socket.socket, "connect", _refuse("connected a socket", item.nodeid))
        mp.setattr(zenoh, "open", _refuse("opened a Zenoh session", item.nodeid))
        return (yield)
    finally:
        mp.undo()


@pytest.fixture
def make_scenario():
    def make(text: str) -> Scenario:
        return decode(text, source="inline.toml")

    return make


class Up:
    """A ``corral up`` child process with its run directory."""

    def __init__(self, tmp: Path, *args: str, scenario: Path = PAPER) -> None:
        self.run_dir = tmp / "run"
        self.summary = tmp / "summary.json"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "corral",
                "up",
                str(scenario),
                "--headless",
                "--run-dir",
                str(self.run_dir),
                "--summary",
                str(self.summary),
                *args,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        wait_for(lambda: (self.run_dir / "run.json").exists(), what="run.json")
        self.info = json.loads((self.run_dir / "run.json").read_text())

    def pids(self) -> list[int]:
        return [p["pid"] for p in self.info["processes"]]

    def finish(self, timeout_s: float = 120.0) -> tuple[int, str]:
        """The exit code, and what a terminal shows: stderr, then stdout (its last line, the
        run's result, is the last of all)."""
        out, err = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, err + out

    def interrupt(self) -> tuple[int, str]:
        self.proc.send_signal(signal.SIGINT)
        return self.finish(TIMEOUT_S)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for pid in self.pids():
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
@process_fixture
def up_factory(tmp_path):
    started: list[Up] = []

    def start(*args: str, scenario: Path = PAPER, name: str = "a") -> Up:
        d = tmp_path / name
        d.mkdir()
        u = Up(d, *args, scenario=scenario)
        started.append(u)
        return u

    yield start
    for u in started:
        u.kill()


class Watcher:
    """A Zenoh client that is not part of corral: liveliness and states of one swarm."""

    def __init__(self, router: str, swarm: str, scenario: Path = PAPER) -> None:
        self.swarm = swarm
        self.limits = limits_of(load(scenario))
        self.session = zenoh.open(client_config(router))
        self.lock = threading.Lock()
        self.tokens: set[str] = set()
        self.tick = -1
        self.decode_state = decoder(State)
        self.session.liveliness().declare_subscriber(f"{keys.prefix(swarm)}/**", self._on_token, history=True)
        self.session.declare_subscriber(keys.state(swarm, 1), self._on_state)

    def _on_token(self, sample) -> None:
        name = keys.relative(self.swarm, str(sample.key_expr))
        with self.lock:
            (self.tokens.add if sample.kind == zenoh.SampleKind.PUT else self.tokens.discard)(name)

    def _on_state(self, sample) -> None:
        """The plant's tick: from states that are valid and at most 2 ahead (the plant steps
        by one; a fuzzer on the same key must not move it)."""
        state = self.decode_state(sample.payload.to_bytes())
        if type(state) is not State or check_state(state, self.limits) is not None:
            return
        with self.lock:
            if self.tick < state.tick <= self.tick + 2 or self.tick < 0:
                self.tick = state.tick

    def wires(self) -> set[tuple[int, int]]:
        with self.lock:
            return {w for t in self.tokens if (w := keys.parse_wire(t)) is not None}

    def has(self, token: str) -> bool:
        with self.lock:
            return token in self.tokens

    def close(self) -> None:
        self.session.close()

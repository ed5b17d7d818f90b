"""The flights of ``corral compare``: every law on every scenario, on MuJoCo, in lockstep (or,
with link faults, in real time).

A scenario is a file given on the command line or one of the random class of
:mod:`corral.random_scenario` (``--random N --seed S``: seeds S, S+1, ..., each flown for
its :func:`corral.random_scenario.duration_s`). Each law flies each scenario with only
``[control] law`` changed, and what the law says it needs of ``[control]`` (a law class's
``CONTROL``, such as ``{"mode": "attitude", "tracking": "agent"}``; the paper's and the
linear law need nothing), under the same edge faults. Every flight is one
:func:`corral.sim.runner.run`, the product's runner with the shipped vehicle, in a pool of
worker processes (``--jobs``); with link faults (a delay, jitter or loss on every agent's
link) each is a realtime ``corral up``, one at a time (a realtime run must not share the
cores). Its summary becomes one :class:`Row`.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, Optional

import msgspec

from corral.scenario import Scenario


class Flight(msgspec.Struct, frozen=True):
    """One flight to make: a scenario (as TOML text, so it crosses to a worker), its law."""

    name: str  # the scenario's, or "random-<seed>"
    law: str
    text: str
    base_dir: str  # the scenario's folder (its trace files, a law beside it)
    duration_s: Optional[float]  # None: the scenario's
    long_enough: bool = True  # the run is long enough to judge consensus (random ones may be capped)
    link: dict[str, float] = {}  # link-delay-ms, link-jitter-ms, link-loss on every agent's link: realtime


class Row(msgspec.Struct, frozen=True):
    """What one flight came to."""

    scenario: str
    law: str
    failed: bool  # the flight failed (corral.verdict): a flip, a violation, a ground contact, a law's failure
    verdict: str
    violations: int
    flips: int  # UAVs that flipped
    contacts: int  # UAVs that came to rest at the floor or the ceiling
    time_to_consensus_s: Optional[float]
    min_margin_m: Optional[float]  # beta's least distance to a wall over the flight (< 0: outside)
    peak_thrust_fraction: float  # the largest thrust any UAV was commanded, of its motors' total
    saturated_s: float  # per UAV, the time a bound cut its command (thrust, tilt), s
    law_faults: int  # ticks a law failed (its UAV flew the failsafe)
    failsafe_s: float  # the longest a UAV flew on the failsafe, s
    long_enough: bool
    error: Optional[str] = None  # the flight could not be made (its scenario or law does not load)


def with_law(scenario: Scenario, law: str, control: dict[str, Any]) -> Scenario:
    """``scenario`` flown by ``law``, with what the law needs of ``[control]``."""
    new = msgspec.structs.replace(scenario.control, law=law, **control)
    return msgspec.structs.replace(scenario, control=new)


def law_control(scenario: Scenario, law: str) -> dict[str, Any]:
    """What ``law`` says it needs of ``[control]`` (its factory's ``CONTROL``, else none)."""
    from corral.laws.load import factory

    needs = getattr(factory(law), "CONTROL", None)
    return dict(needs or {})


def fly(flight: Flight) -> Row:
    """Make one flight (in a worker process): lockstep in this process, or with link faults
    a realtime ``corral up`` (headless) as a child."""
    from pathlib import Path

    from corral.laws.load import problem
    from corral.scenario import ScenarioError, decode, resolved_law
    from corral.sim.runner import run

    try:
        scenario = decode(flight.text, source=flight.name, base_dir=Path(flight.base_dir))
        law = resolved_law(flight.law, Path(flight.base_dir))
        scenario = with_law(scenario, law, law_control(scenario, law))
        why = problem(scenario)
        if why is not None:
            raise ScenarioError(flight.name, "$.control.law", why)
        if flight.link:
            summary = _realtime(scenario, flight)
        else:
            summary = run(scenario, plant="mujoco", duration_s=flight.duration_s)
    except Exception as exc:  # (a scenario or a law that cannot fly: the row says so)
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return Row(
            flight.name, flight.law, True, f"not flown: {why}", 0, 0, 0, None, None, 0.0, 0.0, 0, 0.0, False, error=why
        )
    return row_of(summary, flight, scenario.control_period_s)


def _realtime(scenario: Scenario, flight: Flight):
    """A realtime ``corral up`` of ``scenario`` with ``flight.link`` on every agent's link;
    its summary (a run that did not end with one: RuntimeError with its last line)."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from corral.scenario import to_toml
    from corral.summary import RunSummary

    with tempfile.TemporaryDirectory(prefix="corral-compare-") as tmp:
        folder = Path(tmp)
        path, summary = folder / "scenario.toml", folder / "summary.json"
        path.write_text(to_toml(scenario))
        argv = [sys.executable, "-m", "corral", "up", str(path), "--headless", "--clock", "realtime"]
        argv += ["--run-dir", str(folder / "run"), "--summary", str(summary)]
        if flight.duration_s is not None:
            argv += ["--duration", f"{flight.duration_s:g}"]
        for name, value in flight.link.items():
            argv += [x for uid in scenario.ids for x in (f"--{name}", f"agent/{uid}={value:g}")]
        budget_s = 120.0 + 3.0 * (flight.duration_s or scenario.duration_s)  # (start, stop, and realtime itself)
        done = subprocess.run(argv, capture_output=True, text=True, timeout=budget_s)
        if not summary.exists():
            lines = done.stderr.strip().splitlines() or done.stdout.strip().splitlines()
            raise RuntimeError((lines or [f"corral up exited {done.returncode}"])[-1])
        return msgspec.json.decode(summary.read_bytes(), type=RunSummary)


def row_of(summary, flight: Flight, period_s: float) -> Row:
    """A flight's row from its run's summary."""
    from corral.watchdog import FLOWN, WAITING

    uavs = list(summary.uav.values())
    law_faults = [u.law_faults if isinstance(u.law_faults, int) else 0 for u in uavs]
    held = [
        sum(n for step, n in (u.watchdog_ticks if isinstance(u.watchdog_ticks, dict) else {}).items()
            if step not in FLOWN and step != WAITING)
        for u in uavs
    ]  # fmt: skip
    return Row(
        scenario=flight.name,
        law=flight.law,
        failed=bool(summary.flight_failed),
        verdict=str(summary.verdict),
        violations=int(summary.violations) if isinstance(summary.violations, int) else 0,
        flips=sum(u.flipped for u in uavs),
        contacts=sum(u.ground_contact is not None for u in uavs),
        time_to_consensus_s=summary.time_to_consensus_s if isinstance(summary.time_to_consensus_s, float) else None,
        min_margin_m=summary.min_margin_m if isinstance(summary.min_margin_m, float) else None,
        peak_thrust_fraction=max(u.max_thrust_fraction for u in uavs),
        saturated_s=sum(u.saturated_ticks for u in uavs) * period_s / len(uavs),
        law_faults=sum(law_faults),
        failsafe_s=max(max(f, h) for f, h in zip(law_faults, held)) * period_s,
        long_enough=flight.long_enough,
    )


def fly_all(flights: list[Flight], jobs: int, on_row=None) -> list[Row]:
    """Every flight, ``jobs`` at a time in worker processes (1: in this process), in the
    order given; ``on_row(done, total)`` after each."""
    if jobs <= 1:
        rows = []
        for k, flight in enumerate(flights):
            rows.append(fly(flight))
            if on_row:
                on_row(k + 1, len(flights))
        return rows
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
    try:
        futures = [pool.submit(fly, f) for f in flights]
        rows = []
        for k, (flight, future) in enumerate(zip(flights, futures)):
            try:
                rows.append(future.result())
            except Exception as exc:  # (a worker that died: a crash in the law or the physics)
                why = f"the flight's worker died: {type(exc).__name__}: {exc}".splitlines()[0]
                rows.append(Row(flight.name, flight.law, True, f"not flown: {why}", 0, 0, 0, None, None, 0.0, 0.0, 0,
                                0.0, False, error=why))  # fmt: skip
            if on_row:
                on_row(k + 1, len(flights))
        return rows
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # (Ctrl-C: the flights not started are dropped)

"""The structure refactor changed no flight: ``corral sim`` of every shipped scenario, on
both plants, ends at the final positions stored before it (``data/final_positions.json``,
made by the code of commit 12d905d; floats stored as their shortest repr), to within
:data:`TOLERANCE_M` on every coordinate.

Why a tolerance, and why this one. The file was written on one CPU; on another (an AMD
EPYC) MuJoCo and libm take other code paths (FMA, vector width), and paper-experiment's
final positions differ there by 5.6e-17 m, the last bit of a coordinate of 0.13 m. So
equality bit for bit holds only on the machine that wrote the file, and CI runs anywhere.
The positions are of order metres (float64's step at 4 m is 8.9e-16 m); every shipped
flight ends converged, so the closed loop damps a rounding difference rather than growing
it. 1e-12 m leaves more than four orders of magnitude above the drift measured across
CPUs, and is far below any change of behaviour: changing one number by 1e-9 moves the
final positions by at least 1.1e-10 m, a hundred times the tolerance (one UAV's k1, in
paper-sim; UAV 1's initial reference moves them by 2.2e-10 m or more in every scenario).
:func:`test_the_tolerance_sees_a_change_of_1e_9` holds the tolerance to that, so a tolerance
grown too loose fails. Comparisons within one run on one machine stay exact
(``tests/test_sim.py``'s determinism, lockstep ``corral up`` against ``corral sim`` in
``tests/test_runtime.py`` and ``tests/test_multihost.py``).

That code flew the paper's law literally, so these runs do too: ``governor = "off"``,
``torque_map = "euler"``, the vehicle's Euler-angle attitude controller, and
swarm-12-weighted at the k1 = 0.5 its file had then (it ships at k1 = 1 with the governor).

A scenario that flies W-MSR (``[resilience] f >= 1``) or has a lying agent is not the
paper's law, which that code flew, so it has no stored positions; its tests are
``tests/test_resilience.py`` and ``tests/test_msr.py`` (F = 0 bit for bit there)."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

from corral.scenario import GainsOverride, Scenario, load
from corral.sim.runner import run

from conftest import SCENARIO_FILES

PAPERS_LAW_FILES = [p for p in SCENARIO_FILES if load(p).resilience.f == 0 and not load(p).adversary]
STORED = json.loads((Path(__file__).parent / "data" / "final_positions.json").read_text())
TOLERANCE_M = 1e-12  # per coordinate; the module docstring says why
CASES = [
    pytest.param(path, plant, id=f"{path.stem}-{plant}") for path in PAPERS_LAW_FILES for plant in ("mujoco", "ideal")
]


def as_flown_before(path: Path) -> Scenario:
    """The scenario as the code of 12d905d flew it (the module docstring)."""
    replace = msgspec.structs.replace
    sc = load(path)
    sc = replace(sc, control=replace(sc.control, governor="off", torque_map="euler"))
    sc = replace(sc, vehicle=replace(sc.vehicle, attitude_controller="euler"))
    if sc.name == "swarm-12-weighted":
        sc = replace(sc, gains=replace(sc.gains, k1=0.5))
    return sc


def deviation_m(sc: Scenario, plant: str, stored: dict[str, list[float]]) -> float:
    """The largest difference of any final coordinate from the stored one, m."""
    summary = run(sc, plant=plant)
    assert summary.rejected == {}  # validation refuses nothing the paper's law sends
    final = {uid: list(u.final_position_m) for uid, u in summary.uav.items()}
    assert sorted(final) == sorted(stored)
    return max(abs(a - b) for uid in stored for a, b in zip(final[uid], stored[uid], strict=True))


def test_every_shipped_scenario_is_stored():
    assert sorted(STORED) == sorted(f"{p.name}:{plant}" for p in PAPERS_LAW_FILES for plant in ("mujoco", "ideal"))


@pytest.mark.parametrize(("path", "plant"), CASES)
def test_final_positions_are_those_before_the_refactor(path, plant):
    deviation = deviation_m(as_flown_before(path), plant, STORED[f"{path.name}:{plant}"])
    assert deviation <= TOLERANCE_M, f"{deviation:.3e} m from the stored final positions"


def with_k1_of_last_uav_raised(sc: Scenario) -> Scenario:
    """One UAV's k1 (the last one's) larger by 1e-9."""
    uav = sc.uav[-1]
    k1 = (uav.gains.k1 if uav.gains is not None and uav.gains.k1 is not None else sc.gains.k1) + 1e-9
    gains = msgspec.structs.replace(uav.gains, k1=k1) if uav.gains is not None else GainsOverride(k1=k1)
    return msgspec.structs.replace(sc, uav=[*sc.uav[:-1], msgspec.structs.replace(uav, gains=gains)])


def with_first_reference_moved(sc: Scenario) -> Scenario:
    """UAV 1's initial reference p-bar_d(0) moved by 1e-9 along x: its stated ``reference``,
    or, where the file states none, its initial position (the reference's default)."""
    uav = sc.uav[0]
    if uav.reference is not None:
        changed = msgspec.structs.replace(uav, reference=(uav.reference[0] + 1e-9, *uav.reference[1:]))
    else:
        changed = msgspec.structs.replace(uav, position=(uav.position[0] + 1e-9, *uav.position[1:]))
    return msgspec.structs.replace(sc, uav=[changed, *sc.uav[1:]])


def every_uav_hears_someone(path: Path) -> bool:
    """Then the consensus point weighs every UAV by its k1 (no leader whose k1 acts on nothing)."""
    sc = load(path)
    return {e.to for e in sc.edge} == set(sc.ids)


SENSITIVITY = [
    *(
        pytest.param(path, plant, with_first_reference_moved, id=f"reference-{path.stem}-{plant}")
        for path, plant in ((c.values[0], c.values[1]) for c in CASES)
    ),
    *(
        pytest.param(path, plant, with_k1_of_last_uav_raised, id=f"k1-{path.stem}-{plant}")
        for path, plant in ((c.values[0], c.values[1]) for c in CASES)
        if every_uav_hears_someone(path)
    ),
]


@pytest.mark.parametrize(("path", "plant", "change"), SENSITIVITY)
@pytest.mark.slow
def test_the_tolerance_sees_a_change_of_1e_9(path, plant, change):
    """The same flight with one number changed by 1e-9 (one UAV's initial reference, or one
    UAV's k1 where every UAV's k1 weighs in the consensus point) fails the comparison above:
    a tolerance grown too loose to see a change of behaviour fails here."""
    deviation = deviation_m(change(as_flown_before(path)), plant, STORED[f"{path.name}:{plant}"])
    assert deviation > TOLERANCE_M, f"{change.__name__}: the flight moved by only {deviation:.3e} m"

"""The structure refactor changed no flight: ``corral sim`` of every shipped scenario, on
both plants, ends at exactly the final positions stored before it (``data/final_positions.json``,
made by the code of commit 12d905d; floats stored as their shortest repr, so equality is
bit for bit).

That code flew the paper's law literally, so these runs do too: ``governor = "off"``,
``torque_map = "euler"``, the vehicle's Euler-angle attitude controller, and
swarm-12-weighted at the k1 = 0.5 its file had then (it ships at k1 = 1 with the governor)."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

from commands.runner import run
from corral.scenario import load

from conftest import SCENARIO_FILES

STORED = json.loads((Path(__file__).parent / "data" / "final_positions.json").read_text())


def test_every_shipped_scenario_is_stored():
    assert sorted(STORED) == sorted(f"{p.name}:{plant}" for p in SCENARIO_FILES for plant in ("mujoco", "ideal"))


@pytest.mark.parametrize("plant", ["mujoco", "ideal"])
@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_final_positions_are_bit_for_bit_those_before_the_refactor(path, plant):
    sc = load(path)
    sc = msgspec.structs.replace(sc, control=msgspec.structs.replace(sc.control, governor="off", torque_map="euler"))
    sc = msgspec.structs.replace(sc, vehicle=msgspec.structs.replace(sc.vehicle, attitude_controller="euler"))
    if sc.name == "swarm-12-weighted":
        sc = msgspec.structs.replace(sc, gains=msgspec.structs.replace(sc.gains, k1=0.5))
    summary = run(sc, plant=plant)
    assert summary.rejected == {}  # validation refuses nothing the paper's law sends
    final = {uid: list(u.final_position_m) for uid, u in summary.uav.items()}
    assert final == STORED[f"{path.name}:{plant}"]

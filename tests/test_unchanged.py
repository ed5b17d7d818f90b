"""The structure refactor changed no flight: ``corral sim`` of every shipped scenario, on
both plants, ends at exactly the final positions stored before it (``data/final_positions.json``,
made by the code of commit 12d905d; floats stored as their shortest repr, so equality is
bit for bit)."""

from __future__ import annotations

import json
from pathlib import Path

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
    summary = run(load(path), plant=plant)
    final = {uid: list(u.final_position_m) for uid, u in summary.uav.items()}
    assert final == STORED[f"{path.name}:{plant}"]

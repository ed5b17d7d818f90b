"""Live edits keep every beta inside the box (corral.config, corral.transition_pace): an offset
transition starts at an absolute time and blends from the offset in force, so no later edit
restarts it and no edit makes the offset jump; a move faster than the vehicle can follow is
paced and the answer says so; a circle too fast for it is refused. The recorded storm that
broke the box (tests/data/edit-storm-23.json, 184 violating ticks on main at 9e47fa0) and
seeded storms of the same kinds fly with 0 violating ticks, in one process and as processes
in real time."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from edit_storm import fly_in_lockstep, generate, replay

from corral.config import Refused, apply_edit, initial_config, lengthened
from corral.messages import MAX_TRANSITION_DEPTH, Config, OffsetTransition, Reset, SetOffset, SetWeight
from corral.offsets import CircleOffset, ConstantOffset, offset_at
from corral.scenario import load
from corral.swarm import SwarmView
from corral.transition_pace import budget_of, peaks
from corral.validate import BAD_CONFIG, check_config

from conftest import PAPER, ROOT

SC = load(PAPER)
CASE = json.loads((ROOT / "tests" / "data" / "edit-storm-23.json").read_text())
HERE = {u.id: (u.position[0], u.position[1], 3.0) for u in SC.uav}  # (flying, near the consensus height)


def _budget():
    from corral.theory.envelope import envelope
    from corral.vehicle import vehicle_params

    return budget_of(envelope(vehicle_params(SC.vehicle), SC.control))


def _delta(view: SwarmView, version: int, uid: int, t_s: float):
    return offset_at(view.offset(uid, version), t_s)


def test_a_later_edit_of_anything_else_does_not_restart_a_transition_under_way():
    """The storm's cause: every new version restarted each UAV's transition from its old
    offset at the new version's adoption, and UAV 4's beta jumped 2.2 m at an unrelated edit."""
    v0 = initial_config(SC)
    v1 = apply_edit(
        v0, SetOffset({4: ConstantOffset(value=(0.96, -0.51, -0.26))}, 1.2), scenario=SC, positions_m=HERE, t_s=12.7
    )
    v2 = apply_edit(v1, SetWeight(1, 2, 2.3), scenario=SC, positions_m=HERE, t_s=13.8)
    view = SwarmView(SC.ids, v0)
    for v, at in ((v1, 12.75), (v2, 13.85)):  # adopted at ticks after the edits, as a plant would
        view.add_config(v)
        view.adopt(v.version, at)
    for t in (13.85, 13.9, 14.0, 20.0):
        assert _delta(view, 2, 4, t) == _delta(view, 1, 4, t)  # version 2 moves UAV 4 exactly as version 1
    assert _delta(view, 2, 4, 20.0).value == pytest.approx((0.96, -0.51, -0.26))


def test_an_offset_edit_during_a_transition_blends_from_where_the_offset_is_without_a_jump():
    v0 = initial_config(SC)
    v1 = apply_edit(
        v0, SetOffset({1: ConstantOffset(value=(1.0, 0.0, 0.0))}, 3.0), scenario=SC, positions_m=HERE, t_s=5.0
    )
    t_s = 6.3  # half way
    v2 = apply_edit(
        v1, SetOffset({1: ConstantOffset(value=(-1.0, 0.5, 0.2))}, 3.0), scenario=SC, positions_m=HERE, t_s=t_s
    )
    view = SwarmView(SC.ids, v0)
    for v, at in ((v1, 5.01), (v2, t_s + 0.01)):
        view.add_config(v)
        view.adopt(v.version, at)
    for t in (t_s + 0.01, t_s + 0.05, t_s + 0.1):  # around the new transition's start: value, rate, accel continuous
        before, after = _delta(view, 1, 1, t), _delta(view, 2, 1, t)
        for a, b in zip(before, after):
            assert a == pytest.approx(b, abs=1e-9)
    assert _delta(view, 2, 1, 30.0).value == pytest.approx((-1.0, 0.5, 0.2))


def test_a_move_too_fast_for_the_vehicle_is_paced_and_the_answer_says_so():
    budget = _budget()
    edit = SetOffset({2: ConstantOffset(value=(-0.41, -1.06, 0.67))}, 0.7)  # from the storm: 1.5 m in 0.7 s
    v0 = initial_config(SC)
    v1 = apply_edit(v0, edit, scenario=SC, positions_m=HERE, t_s=30.0)
    move = v1.offsets[2]
    assert isinstance(move, OffsetTransition) and move.duration_s > 1.5
    view = SwarmView(SC.ids, v1)
    accel, speed = peaks(view.offset(2, 1), move.start_s, move.duration_s)
    assert accel <= budget.accel_m_s2 * (1 + 1e-9) and speed <= budget.speed_m_s * (1 + 1e-9)
    assert accel > 0.8 * budget.accel_m_s2 or speed > 0.8 * budget.speed_m_s  # the shortest, not any longer one
    assert lengthened(edit, v0, v1) == {2: move.duration_s}
    slow = SetOffset({2: ConstantOffset(value=(-0.41, -1.06, 0.67))}, 6.0)  # slow enough already: as asked
    assert apply_edit(v0, slow, scenario=SC, positions_m=HERE, t_s=30.0).offsets[2].duration_s == 6.0


def test_a_circle_too_fast_for_the_vehicle_is_refused_with_the_figures():
    fast = SetOffset({3: CircleOffset(radius=1.2, rate=3.0)}, 2.0)  # 10.8 m/s^2 for good
    with pytest.raises(Refused, match=r"UAV 3: the circle of radius 1.2 m at 3 rad/s asks 10.80 m/s\^2"):
        apply_edit(initial_config(SC), fast, scenario=SC, positions_m=HERE, t_s=10.0)
    ok = SetOffset({3: CircleOffset(radius=1.2, rate=0.5)}, 2.0)
    assert apply_edit(initial_config(SC), ok, scenario=SC, positions_m=HERE, t_s=10.0).version == 1


def test_moves_piled_on_one_uav_are_refused_before_they_nest_past_what_the_wire_takes():
    config = initial_config(SC)
    for k in range(MAX_TRANSITION_DEPTH - 1):  # each within the one before: all under way at once
        config = apply_edit(
            config,
            SetOffset({1: ConstantOffset(value=(0.1 * k, 0.0, 0.0))}, 10.0),
            scenario=SC,
            positions_m=HERE,
            t_s=1.0 + 0.1 * k,
        )
        assert check_config(config, SC.ids, config.version - 1) is None
    with pytest.raises(Refused, match="under way already"):
        apply_edit(config, SetOffset({1: None}, 10.0), scenario=SC, positions_m=HERE, t_s=2.0)
    later = apply_edit(config, SetOffset({1: None}, 10.0), scenario=SC, positions_m=HERE, t_s=30.0)  # all over by then
    assert not isinstance(later.offsets[1].old, OffsetTransition)
    deep: object = None
    for _ in range(MAX_TRANSITION_DEPTH + 1):
        deep = OffsetTransition(deep, None, 1.0, 0.0)
    bad = Config(config.version + 1, config.edges, {**config.offsets, 1: deep})
    assert check_config(bad, SC.ids, config.version) == BAD_CONFIG
    nan = Config(config.version + 1, config.edges, {**config.offsets, 1: OffsetTransition(None, None, 1.0, math.nan)})
    assert check_config(nan, SC.ids, config.version) == BAD_CONFIG


@pytest.mark.slow
@pytest.mark.parametrize("storm", ["case", 1, 2])
def test_a_storm_of_edits_in_one_process_keeps_every_beta_inside(storm):
    """Kinder than the realtime runs below (no latency), and exact: the storm as the
    supervisor would apply it, on the shipped vehicle."""
    edits = CASE["edits"] if storm == "case" else generate(storm, SC.ids)
    summary, answers = fly_in_lockstep(SC, edits, duration_s=60.0)
    assert summary.violations == 0 and summary.flight_failed is False, (summary.verdict, answers.answers)
    assert len(answers.answers) == len([e for e in edits if e["args"] != ["pause"]])
    assert len([a for a in answers.answers if a[2].startswith("accepted")]) >= 10


@pytest.mark.slow
@pytest.mark.parametrize("storm", ["case", 101, 102, 103, 104, 105])
def test_a_storm_of_live_edits_in_real_time_keeps_every_beta_inside(up_factory, storm):
    """As the issue's storm was sent: 60 edits in 60 s on a realtime ``corral up`` of
    paper-sim, each answered; the recorded case replayed at its times, and five seeded storms."""
    edits = CASE["edits"] if storm == "case" else generate(storm, SC.ids)
    t0 = time.monotonic()
    up = up_factory("--clock", "realtime", "--duration", "60")
    answers = replay(up.info["router"], up.info["swarm"], edits, t0=t0)
    code, err = up.finish(timeout_s=120.0)
    summary = json.loads(Path(up.summary).read_text())
    assert answers.unanswered() == [], answers.unanswered()
    assert len(answers.answers) == len(edits) + sum(e["args"] == ["pause"] for e in edits)  # (and the resumes)
    refused = [a[2] for a in answers.refused()]
    assert all(len(reason) > len("refused: ") for reason in refused), refused  # each with its reason
    assert summary["violations"] == 0 and code == 0, (err.strip().splitlines()[-1], answers.answers)


def test_resets_in_a_row_of_uavs_already_at_the_scenario_s_offsets_move_nothing_and_nest_nothing():
    config = initial_config(SC)
    for k in range(2 * MAX_TRANSITION_DEPTH):
        config = apply_edit(config, Reset(), scenario=SC, positions_m=HERE, t_s=1.0 + 0.01 * k)
    assert config.offsets == initial_config(SC).offsets and config.version == 2 * MAX_TRANSITION_DEPTH

"""A run's verdict (corral.verdict) and the events it reads (corral.metrics): a flip with its
UAV and time, a ground contact only after being away from the bound and only where the
predicted point is not, the failed-flight exit status of ``corral sim`` on a vehicle that
cannot hover, and the last line naming what happened."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

from corral.codec import decoder
from corral.exit_codes import EXIT_FLIGHT_FAILED
from corral.messages import State, Status
from corral.metrics import CONTACT_M, CONTACT_S, SwarmMetrics
from corral.recording import mcap_file
from corral.scenario import load
from corral.summary import RunSummary, UavResult
from corral.verdict import LevelVerdict, failed, judged, level_verdict, line, problems, sweep_failed, sweep_line

from conftest import PAPER, ROOT

BOX = (None, None, (0.0, 4.0))  # only z bounded: floor 0, ceiling 4
DT = 0.01


def _state(t_s: float, quat=(1.0, 0.0, 0.0, 0.0)) -> State:
    return State(0, t_s, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), quat, (0.0, 0.0, 0.0))


def _fly(metrics: SwarmMetrics, heights: list[float]) -> None:
    for k, z in enumerate(heights):
        metrics.observe(k * DT, [(0.0, 0.0, z)], [0.0])


def test_a_flip_is_timed_at_the_first_tick_past_90_degrees():
    m = SwarmMetrics(BOX, 1)
    m.observe_attitude([_state(0.5, (0.8, 0.6, 0.0, 0.0))])  # 74 deg
    assert m.events(0)["flipped_at_s"] is None
    m.observe_attitude([_state(0.6, (0.0, 1.0, 0.0, 0.0))])  # upside down
    m.observe_attitude([_state(0.7, (0.0, 1.0, 0.0, 0.0))])
    assert m.flipped(0) and m.events(0)["flipped_at_s"] == 0.6


def test_a_ground_contact_needs_the_uav_to_have_been_away_and_to_stay_a_while():
    rest = int(CONTACT_S / DT) + 2
    started_there = SwarmMetrics(BOX, 1)
    _fly(started_there, [0.01] * (3 * rest))  # on the floor from the start: not a contact
    assert started_there.events(0)["ground_contact"] is None
    brief = SwarmMetrics(BOX, 1)
    _fly(brief, [1.0] * 10 + [0.01] * (rest - 5) + [1.0] * 10)  # down for less than CONTACT_S
    assert brief.events(0)["ground_contact"] is None
    fell = SwarmMetrics(BOX, 1)
    _fly(fell, [1.0] * 10 + [CONTACT_M / 2] * rest)
    assert fell.events(0) == {"flipped_at_s": None, "ground_contact": "floor", "ground_contact_at_s": 10 * DT}
    ceiling = SwarmMetrics(BOX, 1)
    _fly(ceiling, [1.0] * 10 + [4.0 - CONTACT_M / 2] * rest)
    assert ceiling.events(0)["ground_contact"] == "ceiling"


def test_no_contact_at_a_bound_where_the_predicted_point_is():
    rest = int(CONTACT_S / DT) + 2
    m = SwarmMetrics(BOX, 1, predicted_beta_m=(0.0, 0.0, 0.02))
    _fly(m, [1.0] * 10 + [0.02] * rest)
    assert m.events(0)["ground_contact"] is None


def _summary(**uav_fields) -> RunSummary:
    uav = {"3": UavResult((0.0, 0.0, 0.01), (0.0, 0.0, 0.01), 0.0, **uav_fields)}
    return RunSummary(
        "s", "sim", "mujoco", "lockstep", 1, None, sim_time_s=15.0, final_spread_m=0.62592,
        time_to_consensus_s=None, violations=0, uav=uav,
    )  # fmt: skip


def test_the_verdict_names_the_flip_the_contact_and_the_missing_consensus():
    s = _summary(flipped=True, flipped_at_s=1.32, ground_contact="floor", ground_contact_at_s=2.1)
    assert failed(s)
    assert line(s, 0.01) == (
        "FAILED: UAV 3 flipped at 1.32 s, UAV 3 at the box's floor from 2.10 s, 0 violations, "
        "no consensus within 15.0 s (spread 62.592 cm)"
    )
    ticks = {"waiting": 1, "fly": 2900, "hold-setpoint": 99}
    ok = RunSummary(
        "s", "up", "mujoco", "realtime", 1, [0.0, 0.0, 1.0], sim_time_s=30.0, final_spread_m=1e-5,
        time_to_consensus_s=6.5, violations=0, consensus_shift_m=0.002,
        uav={"1": UavResult((0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 0.0, watchdog_ticks=ticks)},
    )  # fmt: skip
    judged_ok = judged(ok, 0.01)
    assert judged_ok.flight_failed is False
    assert judged_ok.verdict == (
        "ok: 0 violations, failsafe 0.99 s (the longest of any UAV), consensus at 6.50 s (spread 0.001 cm), "
        "0.002 m from the predicted point"
    )
    assert failed(RunSummary("s", "sim", "mujoco", "lockstep", 1, None, violations=1, uav={}))


def test_the_verdict_says_what_the_predicted_point_allows_for_or_that_none_is_predicted():
    """Under link faults (corral up's predicted_for): the shift from the point predicted for
    the links' constant delays, named; under jitter or loss no point, and the line says so."""
    base = dict(sim_time_s=30.0, final_spread_m=1e-5, time_to_consensus_s=9.7, violations=0, uav={})
    delayed = RunSummary(
        "s", "up", "mujoco", "realtime", 4, [0.0, 0.0, 2.7], consensus_shift_m=0.0002,
        predicted_for="for 100 ms each way on the links of agents 1, 2", **base,
    )  # fmt: skip
    assert line(delayed, 0.01).endswith(
        "0.000 m from the predicted point (for 100 ms each way on the links of agents 1, 2)"
    )
    lossy = RunSummary(
        "s", "up", "mujoco", "realtime", 4, None, consensus_shift_m=None,
        predicted_for="jitter, loss or a stall on a link: the delays are not constant", **base,
    )  # fmt: skip
    assert line(lossy, 0.01).endswith(
        "consensus at 9.70 s (spread 0.001 cm), no point predicted (jitter, loss or a stall on a link: "
        "the delays are not constant)"
    )
    assert "predicted" not in line(msgspec.structs.replace(lossy, time_to_consensus_s=None), 0.01)


def test_the_problems_are_what_fails_a_flight_and_nothing_else():
    assert problems(_summary()) == []  # no consensus within the run is not a problem
    flipped = _summary(flipped=True, flipped_at_s=3.1)
    assert problems(flipped) == ["UAV 3 flipped at 3.10 s"] and failed(flipped)
    boxed = RunSummary("s", "sim", "mujoco", "lockstep", 1, None, violations=12, uav={})
    assert problems(boxed) == ["12 violations"]
    assert level_verdict("edge-loss=0.5", flipped) == LevelVerdict("edge-loss=0.5", ("UAV 3 flipped at 3.10 s",), False)


def test_a_sweep_fails_on_the_levels_whose_flight_failed_and_names_them():
    levels = [
        LevelVerdict("edge-loss=0", (), True),
        LevelVerdict("edge-loss=0.5", ("UAV 2 flipped at 3.10 s", "4 violations"), False),
        LevelVerdict("edge-loss=0.8", ("UAVs 1, 2 at the box's floor from 4.00 s",), False),
    ]
    assert sweep_failed(levels)
    assert sweep_line(levels, 20.0) == (
        "FAILED: at edge-loss=0.5: UAV 2 flipped at 3.10 s, 4 violations; "
        "at edge-loss=0.8: UAVs 1, 2 at the box's floor from 4.00 s; "
        "consensus at edge-loss=0, none within 20.0 s at edge-loss=0.5, 0.8"
    )


def test_a_sweep_without_consensus_at_its_highest_levels_is_ok_when_every_level_flew_safely():
    levels = [LevelVerdict(f"link-delay-ms={ms}", (), ms < 500) for ms in (0, 200, 500, 1000)]
    assert not sweep_failed(levels)
    assert sweep_line(levels, 30.0) == (
        "ok: every level flew safely (no flip, no violation, no ground contact); "
        "consensus at link-delay-ms=0, 200, none within 30.0 s at link-delay-ms=500, 1000"
    )
    assert sweep_line(levels[:2], 30.0).endswith("; consensus at every level")
    assert sweep_line(levels[2:], 30.0).endswith("; no consensus within 30.0 s at any level")
    assert sweep_line(levels[:1], 30.0).endswith("; consensus at link-delay-ms=0")


def test_a_sweep_of_several_parameters_names_each_level_whole_and_a_level_that_did_not_finish_fails():
    levels = [
        LevelVerdict("edge-delay-ms=0 edge-loss=0", (), True),
        LevelVerdict("edge-delay-ms=200 edge-loss=0.5", (), False),
    ]
    assert sweep_line(levels, 20.0).endswith(
        "consensus at edge-delay-ms=0 edge-loss=0, none within 20.0 s at edge-delay-ms=200 edge-loss=0.5"
    )
    broken = [LevelVerdict("link-delay-ms=0", (), True), LevelVerdict("link-delay-ms=50", (), False, "exit 1")]
    assert sweep_failed(broken)
    assert sweep_line(broken, 6.0) == (
        "FAILED: at link-delay-ms=50: the run did not finish (exit 1); consensus at link-delay-ms=0"
    )


def _weak(tmp_path) -> Path:
    """paper-sim with motors too weak to hold the vehicle up: every UAV sinks to the floor."""
    text = PAPER.read_text().replace('preset = "crazyflie2"', 'preset = "crazyflie2"\nmax_thrust_per_motor_n = 0.05', 1)
    assert "max_thrust_per_motor_n = 0.05" in text
    scenario = tmp_path / "weak.toml"
    scenario.write_text(text)
    return scenario


@pytest.mark.process
def test_corral_sim_of_a_vehicle_that_cannot_hover_exits_3_and_says_where_it_came_down(tmp_path):
    scenario = _weak(tmp_path)
    summary = tmp_path / "summary.json"
    done = subprocess.run(
        [sys.executable, "-m", "corral", "sim", str(scenario), "--duration", "6", "--quiet", "--summary", str(summary)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == EXIT_FLIGHT_FAILED, done.stderr
    last = done.stdout.strip().splitlines()[-1]  # (stdout: the run's result)
    assert "FAILED: " in last and "at the box's floor from" in last and "no consensus within 6.0 s" in last, last
    s = json.loads(summary.read_text())
    assert s["flight_failed"] is True and s["verdict"] in last
    assert {u["ground_contact"] for u in s["uav"].values()} == {"floor"}


@pytest.mark.process
def test_the_plant_s_status_carries_the_ground_contacts_as_they_happen_and_corral_up_exits_3(up_factory, tmp_path):
    """What the dashboard shows as events (its status panel) comes from the plant's status
    while the run flies, not only from the summary at the end: a status goes out on the tick
    a contact is seen. Read from the run's recording, which outlives the run, so the test does
    not race it (a lockstep run of this vehicle can end within a second of wall time); the
    recording holds the run from tick 0 (the plant waits for the recorder)."""
    recorded = tmp_path / "weak.mcap"
    up = up_factory("--clock", "lockstep", "--duration", "8", "--record", str(recorded), scenario=_weak(tmp_path))
    code, err = up.finish()
    assert code == EXIT_FLIGHT_FAILED, err
    last = err.strip().splitlines()[-1]
    assert "FAILED: " in last and "at the box's floor from" in last, last
    decode = decoder(Status)
    statuses, first_tick = [], {}
    for r in mcap_file.read(recorded):
        if r.kind == "state":
            first_tick.setdefault(r.uav_id, r.message.tick)
        elif r.topic.endswith("/status/plant/0"):
            statuses.append(decode(r.message))
    assert first_tick == {1: 0, 2: 0, 3: 0, 4: 0}  # recorded from the run's first tick
    assert all(type(st) is Status for st in statuses) and statuses
    period_s = load(PAPER).control_period_s
    for uid in (1, 2, 3, 4):
        naming = [st for st in statuses if uid in st.ground_contact]
        contact = naming[0].ground_contact[uid]
        assert contact.bound == "floor" and all(st.ground_contact[uid] == contact for st in naming)
        # published on the tick the contact was seen (touching CONTACT_S since since_s), not up to a second later
        assert naming[0].t_s <= contact.since_s + CONTACT_S + 2 * period_s + 1e-9, (uid, naming[0].t_s, contact)
    assert len(statuses[-1].ground_contact) == 4 and statuses[-1].t_s == pytest.approx(8.0)  # the run's last

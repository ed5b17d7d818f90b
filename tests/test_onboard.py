"""Tracking onboard (``[control] tracking = "onboard"``, experimental): the agent sends the
reference of (3) (:class:`corral.messages.ReferenceCommand`), the vehicle's own loops (6)-(10)
track the newest one from its own state (:meth:`corral.agents.controller.Controller.track`,
given to the plant's clock by the caller). Lockstep flies the same floats as tracking on the
agent; a reference is checked like every message on the wire; the watchdog flies it through
silences shorter than ``reference_horizon_s`` whatever its age; the vehicle keeps its
reference off the walls; the prediction of the own state never crosses one."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import msgspec
import pytest

from corral.agents.controller import from_scenario
from corral.commands.runner import reference_bound, run, trackers_of
from corral.config import initial_config
from corral.messages import ReferenceCommand, State, TorqueCommand
from corral.plant.clock import PlantClock
from corral.scenario import Failsafe, load
from corral.swarm import SwarmView
from corral.transform import pbar_of
from corral.validate import IMPLAUSIBLE, NON_FINITE, WRONG_MODE, check_command, limits_of

from conftest import PAPER, TOPOLOGIES, Up  # noqa: F401  (Up: up_factory's)

MS = 1_000_000


def onboard(path=PAPER, text_change=None):
    """The scenario at ``path`` with ``tracking = "onboard"`` (a variant: the shipped default is "agent")."""
    text = path.read_text()
    marker = "[control]\n"
    if marker in text:
        text = text.replace(marker, marker + 'tracking = "onboard"\n', 1)
    else:
        text += '\n[control]\ntracking = "onboard"\n'
    from corral.scenario import decode

    return decode(text, source=f"{path.name} (onboard)")


@pytest.mark.parametrize("name", ["paper-sim.toml", "paper-experiment.toml", "resilient-7-adversary.toml"])
def test_lockstep_tracking_onboard_flies_the_same_floats_as_tracking_on_the_agent(name):
    path = TOPOLOGIES / name
    agent, vehicle = run(load(path), duration_s=3.0), run(onboard(path), duration_s=3.0)
    assert vehicle.rejected == {} and vehicle.violations == agent.violations
    for uid, a in agent.uav.items():
        v = vehicle.uav[uid]
        assert v.final_position_m == a.final_position_m  # bit for bit
        assert (v.governor_active_s, v.saturated_ticks, v.max_thrust_fraction) == (
            a.governor_active_s,
            a.saturated_ticks,
            a.max_thrust_fraction,
        )
    assert any(u.governor_active_s > 0 for u in vehicle.uav.values())  # (the vehicle's loops counted them)


def _state(tick: int, pos=(0.2, -1.4, 2.0), vel=(0.0, 0.0, 0.0)) -> State:
    return State(tick, tick * 0.01, pos, vel, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _reference(tick: int, **kw) -> ReferenceCommand:
    fields = dict(pbar_d=(0.1, -0.2, 1.0), rate=(0.3, 0.0, -0.1), accel=(0.0, 0.0, 0.0))
    fields.update(kw)
    return ReferenceCommand(tick, tick * 0.01, yaw_d_rad=0.0, yaw_rate_rad_s=0.0, yaw_accel_rad_s2=0.0, **fields)


def test_an_older_reference_is_tracked_where_it_has_gone_by_now():
    sc = onboard()
    late, now = from_scenario(sc, 0), from_scenario(sc, 0)
    ref = _reference(10)
    ahead = 0.25
    moved = msgspec.structs.replace(
        ref, tick=35, t_s=ref.t_s + ahead, pbar_d=tuple(p + ahead * r for p, r in zip(ref.pbar_d, ref.rate))
    )
    state = _state(35)
    assert late.track(state, ref) == now.track(state, moved)


def test_the_vehicle_keeps_its_reference_off_the_walls():
    sc = onboard()
    bound = reference_bound(sc)
    assert bound[2] == pytest.approx(pbar_of(0.95 * 4.0, (0.0, 4.0)))  # 5 % of the width off the ceiling
    kept = from_scenario(sc, 0)
    kept.reference_bound = bound
    free = from_scenario(sc, 0)
    far = _reference(0, pbar_d=(0.0, 0.0, 9.0), rate=(0.0, 0.0, 2.0), accel=(0.0, 0.0, 5.0))
    at_edge = _reference(0, pbar_d=(0.0, 0.0, bound[2]), rate=(0.0, 0.0, 0.0), accel=(0.0, 0.0, 0.0))
    reference = from_scenario(sc, 0)
    reference.reference_bound = bound
    state = _state(0, pos=(0.0, 0.0, 3.0))
    assert kept.track(state, far) == reference.track(state, at_edge) != free.track(state, far)


def test_the_own_state_is_predicted_at_constant_pbar_dot_and_never_through_a_wall():
    c = from_scenario(onboard(), 0)
    below_ceiling = _state(0, pos=(0.0, 0.0, 3.9), vel=(0.0, 0.0, 2.0))  # 2 m/s up, 0.1 m under it
    ahead = c.predicted(below_ceiling, 0.1)  # (at constant velocity: 4.1 m, through the ceiling)
    assert ahead.t_s == pytest.approx(0.1) and 3.9 < ahead.pos_world_m[2] - c._delta_at(0.1)[0][2] < 4.0
    obs, then = c.observe(below_ceiling), c.observe(ahead)
    assert then.pbar[2] == pytest.approx(obs.pbar[2] + 0.1 * obs.pbar_dot[2])
    assert then.pbar_dot[2] == pytest.approx(obs.pbar_dot[2])
    far = c.predicted(below_ceiling, 1.0)  # p-bar past the clamp by the wall: held there, still inside
    assert 3.9 < far.pos_world_m[2] - c._delta_at(1.0)[0][2] < 4.0


def test_a_reference_is_checked_like_every_message_and_only_an_onboard_plant_takes_one():
    on, agent = limits_of(onboard()), limits_of(load(PAPER))
    good = _reference(100)
    assert check_command(good, on) is None and check_command(good, agent) == WRONG_MODE
    assert check_command(TorqueCommand(100, 0.3, (0.0, 0.0, 0.0)), on) == WRONG_MODE
    ahead = msgspec.structs.replace(good, t_s=good.t_s + 0.6)  # predicted over a round trip: taken
    assert check_command(ahead, on) is None
    for bad, why in (
        (msgspec.structs.replace(good, pbar_d=(math.nan, 0.0, 0.0)), NON_FINITE),
        (msgspec.structs.replace(good, rate=(0.0, math.inf, 0.0)), NON_FINITE),
        (msgspec.structs.replace(good, t_s=good.t_s + 1.5), IMPLAUSIBLE),  # past the prediction's horizon
        (msgspec.structs.replace(good, t_s=good.t_s - 0.5), IMPLAUSIBLE),
        (msgspec.structs.replace(good, pbar_d=(0.0, 0.0, 2000.0)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, rate=(1e9, 0.0, 0.0)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, accel=(0.0, 0.0, -1e7)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, tick=-1, t_s=-0.01), IMPLAUSIBLE),
    ):
        assert check_command(bad, on) == why, bad


def _clock(failsafe: Failsafe | None = None) -> PlantClock:
    sc = onboard()
    return PlantClock(
        sc.ids,
        SwarmView(sc.ids, initial_config(sc)),
        limits=limits_of(sc),
        lockstep=False,
        stale_ticks=1000,
        bounds=sc.box.bounds,
        failsafe=failsafe or Failsafe(),
        trackers=trackers_of(sc),
    )


def test_the_watchdog_flies_a_reference_through_a_silence_whatever_its_age_and_holds_after_the_horizon():
    c = _clock(Failsafe(land_s=2.0))
    c.published(150, 0)
    c.on_command(1, _reference(50), 0)  # answers a state 1 s old (500 ms each way): flown
    states = [_state(150)] + [_state(150, pos=(1.0, 1.0, 2.0))] * 3
    flown = c.held(states, 1 * MS)
    assert c.step[1] == "fly" and flown[0] == _reference(50)
    assert type(c.fly(states, flown, 0.27)[0]) is TorqueCommand  # tracked by the vehicle's loops
    assert c.held(states, 900 * MS)[0] == _reference(50) and c.step[1] == "fly"  # 0.9 s silent: still the reference
    assert c.held(states, 1001 * MS)[0] is None and c.step[1] == "hold-position"  # past reference_horizon_s
    assert c.held(states, 2001 * MS)[0] is None and c.step[1] == "land"


def test_the_plant_s_loops_fly_the_same_command_the_agent_would():
    sc = onboard()
    c = _clock()
    c.published(0, 0)
    agent = from_scenario(sc, 0)
    state = _state(0)
    ref = agent.reference(state, {})
    fused = from_scenario(sc, 0).command(state, {})
    c.on_command(1, ref, 0)
    assert c.fly([state] * 4, [ref, None, None, None], 0.27)[0] == fused


@pytest.mark.process
def test_lockstep_up_tracking_onboard_reproduces_sim(tmp_path):
    """The plant process tracks with the loops ``corral plant`` gives it, the agents send
    references: the same floats as ``corral sim`` of the same file."""
    text = PAPER.read_text().replace("[control]\n", '[control]\ntracking = "onboard"\n', 1)
    path = tmp_path / "paper-sim-onboard.toml"
    path.write_text(text)
    summary = tmp_path / "summary.json"
    argv = [sys.executable, "-m", "corral", "up", str(path), "--headless", "--clock", "lockstep", "--duration", "5"]
    argv += ["--run-dir", str(tmp_path / "run"), "--summary", str(summary)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    got = json.loads(summary.read_text())
    local = run(load(path), duration_s=5.0)
    assert got["rejected"] == {}
    for uid, uav in local.uav.items():
        assert got["uav"][uid]["final_position_m"] == list(uav.final_position_m)
        assert got["uav"][uid]["governor_active_s"] == pytest.approx(uav.governor_active_s)
        assert got["uav"][uid]["saturated_ticks"] == uav.saturated_ticks

"""Tracking onboard (``[control] tracking = "onboard"``): the agent sends the in-neighbours'
sums of (3) (:class:`corral.messages.ReferenceCommand`); the vehicle takes the own terms from
its own newest state, integrates its reference and tracks it
(:meth:`corral.agents.controller.Controller.track`, given to the plant's clock by the caller).
Lockstep flies the same floats as tracking on the agent; a reference is checked like every
message on the wire; the watchdog flies it through silences shorter than
``reference_horizon_s`` whatever its age; the vehicle keeps its reference off the walls."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import msgspec
import pytest

from corral.agents.controller import from_scenario
from corral.config import initial_config
from corral.messages import ReferenceCommand, Share, State, TorqueCommand
from corral.plant.clock import PlantClock
from corral.scenario import Failsafe, load
from corral.sim.runner import reference_bound, run, trackers_of
from corral.swarm import SwarmView
from corral.transform import pbar_of
from corral.validate import IMPLAUSIBLE, NON_FINITE, WRONG_MODE, check_command, limits_of

from conftest import PAPER, TOPOLOGIES, Up  # noqa: F401  (Up: up_factory's)

MS = 1_000_000


def with_tracking(path, tracking: str):
    """The scenario at ``path`` with ``[control] tracking`` set (the shipped default is "onboard")."""
    text = path.read_text()
    marker = "[control]\n"
    if marker in text:
        text = text.replace(marker, marker + f'tracking = "{tracking}"\n', 1)
    else:
        text += f'\n[control]\ntracking = "{tracking}"\n'
    from corral.scenario import decode

    return decode(text, source=f"{path.name} ({tracking})")


def onboard(path=PAPER):
    return with_tracking(path, "onboard")


@pytest.mark.parametrize("name", ["paper-sim.toml", "paper-experiment.toml", "resilient-7-adversary.toml"])
def test_lockstep_tracking_onboard_flies_the_same_floats_as_tracking_on_the_agent(name):
    path = TOPOLOGIES / name
    agent, vehicle = run(with_tracking(path, "agent"), duration_s=3.0), run(load(path), duration_s=3.0)
    assert load(path).control.tracking == "onboard"  # (the default)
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
    fields = dict(
        pbar=(0.1, -0.2, 1.0), pbar_dot=(0.0, 0.0, 0.0), yaw_rad=0.0, yaw_rate_rad_s=0.0,
        weight=(1.0, 1.0, 1.0), yaw_weight=1.0, diff=(0.3, 0.0, -0.1), diff_rate=(0.0, 0.0, 0.0),
        spread=(0.0, 0.0, 0.0), yaw_diff_rad=0.0, yaw_diff_rate_rad_s=0.0,
    )  # fmt: skip
    fields.update(kw)
    return ReferenceCommand(tick, tick * 0.01, **fields)


def _share(tick: int, pbar, pbar_dot=(0.0, 0.0, 0.0)) -> Share:
    return Share(tick, tick * 0.01, pbar, pbar_dot, 0.1, 0.0)


def test_the_vehicle_takes_the_own_terms_from_its_own_newest_state():
    """Sums taken against a state a round trip old fly as the sums of the same shares taken
    against the vehicle's current state: the own term of (3a) is never late (to rounding:
    sum a (x_j - x_old) + w (x_old - x_now) against sum a (x_j - x_now))."""
    sc = onboard()
    shares = {4: _share(20, (0.5, -0.3, 0.2), (0.1, 0.0, -0.05))}  # UAV 1 hears UAV 4 (the ring)
    old, now = _state(10, pos=(0.2, -1.4, 2.0)), _state(35, pos=(0.0, -1.2, 2.3), vel=(0.1, 0.2, -0.1))
    late_sums, fresh_sums = from_scenario(sc, 0).reference(old, shares), from_scenario(sc, 0).reference(now, shares)
    assert late_sums.weight == fresh_sums.weight == (1.0, 1.0, 1.0) and late_sums.diff != fresh_sums.diff
    late, fresh = from_scenario(sc, 0), from_scenario(sc, 0)
    flown, expected = late.track(now, late_sums), fresh.track(now, fresh_sums)
    assert flown.thrust_n == pytest.approx(expected.thrust_n, rel=1e-12)
    assert flown.torque_body_n_m == pytest.approx(expected.torque_body_n_m, rel=1e-9, abs=1e-15)
    assert late.pbar_d_rate == pytest.approx(fresh.pbar_d_rate, rel=1e-12)
    # and the rate the vehicle integrates is k1 sum a (p-bar_j - p-bar_i now), not the agent's
    obs = late.observe(now)
    k1 = sc.gains_of(sc.uav[0]).k1
    assert late.pbar_d_rate == pytest.approx([k1 * (j - i) for j, i in zip(shares[4].pbar, obs.pbar)], rel=1e-12)


def test_the_vehicle_keeps_its_reference_off_the_walls():
    sc = onboard()
    bound = reference_bound(sc)
    assert bound[2] == pytest.approx(pbar_of(0.95 * 4.0, (0.0, 4.0)))  # 5 % of the width off the ceiling
    state = _state(0, pos=(0.0, 0.0, 3.0))
    up = _reference(0, diff=(0.0, 0.0, 2.0))  # the consensus pulls on towards the ceiling
    still = _reference(0, diff=(0.0, 0.0, 0.0))
    kept, free, at_edge = from_scenario(sc, 0), from_scenario(sc, 0), from_scenario(sc, 0)
    kept.reference_bound = at_edge.reference_bound = bound
    kept.pbar_d = free.pbar_d = [0.0, 0.0, 9.0]  # a reference past the margin, by the ceiling
    at_edge.pbar_d = [0.0, 0.0, bound[2]]
    assert kept.track(state, up) == at_edge.track(state, still) != free.track(state, up)


def test_a_reference_is_checked_like_every_message_and_only_an_onboard_plant_takes_one():
    on, agent = limits_of(onboard()), limits_of(with_tracking(PAPER, "agent"))
    good = _reference(100)
    assert check_command(good, on) is None and check_command(good, agent) == WRONG_MODE
    assert check_command(TorqueCommand(100, 0.3, (0.0, 0.0, 0.0)), on) == WRONG_MODE
    for bad, why in (
        (msgspec.structs.replace(good, pbar=(math.nan, 0.0, 0.0)), NON_FINITE),
        (msgspec.structs.replace(good, diff=(0.0, math.inf, 0.0)), NON_FINITE),
        (msgspec.structs.replace(good, weight=(1.0, 1.0, math.nan)), NON_FINITE),
        (msgspec.structs.replace(good, t_s=good.t_s + 0.6), IMPLAUSIBLE),  # not its tick's time
        (msgspec.structs.replace(good, t_s=good.t_s - 0.5), IMPLAUSIBLE),
        (msgspec.structs.replace(good, pbar=(0.0, 0.0, 2000.0)), IMPLAUSIBLE),  # no state has it
        (msgspec.structs.replace(good, weight=(-1.0, 1.0, 1.0)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, weight=(1e7, 1.0, 1.0)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, diff=(40.0, 0.0, 0.0)), IMPLAUSIBLE),  # more than its weight allows
        (msgspec.structs.replace(good, spread=(-0.1, 0.0, 0.0)), IMPLAUSIBLE),
        (msgspec.structs.replace(good, diff_rate=(0.0, 0.0, -1e12)), IMPLAUSIBLE),  # faster than p-bar-dot at the clamp
        (msgspec.structs.replace(good, yaw_diff_rad=4.0), IMPLAUSIBLE),  # one neighbour: within pi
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


def test_a_held_vehicle_s_reference_stands_still_and_takes_no_step_across_the_hold():
    """While the failsafe holds a vehicle its reference is not flown; when sums come again,
    the first step integrates nothing across the hold (one Euler step at the last rate over
    a 1 s hold would move p-bar_d by that rate's second)."""
    c = _clock()
    vehicle = c.trackers[1]
    for tick in (0, 1):
        c.fly([_state(tick)] * 4, [_reference(tick), None, None, None], 0.27)
    before, rate = list(vehicle.pbar_d), list(vehicle.pbar_d_rate)
    assert any(r != 0.0 for r in rate)
    c.fly([_state(2)] * 4, [None] * 4, 0.27)  # held from here ...
    c.fly([_state(102)] * 4, [_reference(102), None, None, None], 0.27)  # ... to tick 102
    assert vehicle.pbar_d == before  # (without the hold: before + 1.01 s x rate)
    rate = list(vehicle.pbar_d_rate)
    c.fly([_state(103)] * 4, [_reference(103), None, None, None], 0.27)
    assert vehicle.pbar_d == [p + 0.01 * r for p, r in zip(before, rate)]  # one tick's step again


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

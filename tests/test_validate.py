"""corral.validate as pure code: what a real run sends passes, anything not finite,
implausible, out of its window or out of order is refused with its reason, and the
limits follow the box and the vehicle."""

from __future__ import annotations

import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from corral import validate as v
from corral.agents.controller import from_scenario
from corral.config import initial_config
from corral.messages import AttitudeCommand, Config, EdgeWeight, Share, State, Status, TorqueCommand
from corral.offsets import CircleOffset
from corral.plant.ideal import IdealPlant
from corral.scenario import load
from corral.transform import pbar_of

from conftest import PAPER, TOPOLOGIES, agent_tracking

SCENARIO = agent_tracking(load(PAPER))  # (commands of the agent's own loops; a reference's: tests/test_onboard.py)
LIMITS = v.limits_of(SCENARIO)
PERIOD = SCENARIO.control_period_s


def flown(n_ticks: int = 300, scenario=SCENARIO):
    """(states, shares, commands) of a closed-loop run on the ideal plant."""
    plant = IdealPlant(scenario)
    controllers = [from_scenario(scenario, k, rigid_body=False) for k in range(len(scenario.uav))]
    out = ([], [], [])
    for _ in range(n_ticks):
        states = plant.states()
        shares = {i: c.share(s) for i, c, s in zip(scenario.ids, controllers, states)}
        for k, (c, s) in enumerate(zip(controllers, states)):
            command = c.command(s, shares)
            plant.apply(k, command)
            out[2].append(command)
        out[0].extend(states)
        out[1].extend(shares.values())
        plant.step()
    return out


def test_everything_a_real_run_sends_is_valid():
    states, shares, commands = flown()
    assert all(v.check_state(s, LIMITS) is None for s in states)
    assert all(v.check_share(s, LIMITS) is None for s in shares)
    assert all(v.check_command(c, LIMITS) is None for c in commands)
    attitude = agent_tracking(load(TOPOLOGIES / "paper-experiment.toml"))
    _, a_shares, a_commands = flown(200, attitude)
    limits = v.limits_of(attitude)
    assert all(v.check_command(c, limits) is None for c in a_commands)
    assert all(v.check_share(s, limits) is None for s in a_shares)


SHARE = Share(10, 10 * PERIOD, (0.1, -0.2, 0.3), (0.01, 0.0, -0.02), 0.5, 0.0)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("pbar", (math.nan, 0.0, 0.0), v.NON_FINITE),
        ("pbar_dot", (0.0, math.inf, 0.0), v.NON_FINITE),
        ("yaw_rad", -math.inf, v.NON_FINITE),
        ("pbar", (1e9, 0.0, 0.0), v.IMPLAUSIBLE),
        ("pbar_dot", (0.0, 0.0, 1e6), v.IMPLAUSIBLE),
        ("yaw_rate_rad_s", 1e4, v.IMPLAUSIBLE),
        ("tick", -1, v.IMPLAUSIBLE),
        ("t_s", 1e6, v.IMPLAUSIBLE),  # not the time of its tick
    ],
)
def test_a_bad_share_is_refused_with_its_reason(field, value, reason):
    assert v.check_share(SHARE, LIMITS) is None
    assert v.check_share(msgspec.structs.replace(SHARE, **{field: value}), LIMITS) == reason


def test_the_p_bar_limit_is_the_transform_at_the_kinematics_clamp():
    lower, upper = SCENARIO.box.x
    near_wall = pbar_of(upper - 1.01e-6 * (upper - lower), (lower, upper))  # just inside the clamp
    assert abs(near_wall) <= LIMITS.pbar_max[0]
    assert LIMITS.pbar_max[0] < abs(pbar_of(upper - 0.99e-6 * (upper - lower), (lower, upper)))


@given(st.floats(-60.0, 60.0), st.floats(0.0, 0.999))  # (at exactly 1 the two forms of c round apart)
@settings(max_examples=200, deadline=None)
def test_any_speed_up_to_the_limit_passes_at_any_p_bar(pbar_x, fraction):
    """p-bar-dot = c(p-bar) beta-dot: the bound scales with c, exactly as the transform does."""
    pbar_x = max(-LIMITS.pbar_max[0], min(LIMITS.pbar_max[0], pbar_x))
    width = SCENARIO.box.x[1] - SCENARIO.box.x[0]
    c = 4.0 * math.cosh(0.5 * pbar_x) ** 2 / width
    share = msgspec.structs.replace(
        SHARE, pbar=(pbar_x, 0.0, 0.0), pbar_dot=(fraction * c * LIMITS.speed_max_m_s, 0, 0)
    )
    assert v.check_share(share, LIMITS) is None
    too_fast = msgspec.structs.replace(share, pbar_dot=(1.01 * c * LIMITS.speed_max_m_s, 0.0, 0.0))
    assert v.check_share(too_fast, LIMITS) == v.IMPLAUSIBLE


@pytest.mark.parametrize(
    ("command", "reason"),
    [
        (TorqueCommand(5, math.nan, (0.0, 0.0, 0.0)), v.NON_FINITE),
        (TorqueCommand(5, 0.3, (math.nan, 0.0, 0.0)), v.NON_FINITE),
        (TorqueCommand(5, 0.0, (0.0, 0.0, 0.0)), v.IMPLAUSIBLE),  # below what the law ever asks
        (TorqueCommand(5, 10.0, (0.0, 0.0, 0.0)), v.IMPLAUSIBLE),  # above the motors
        (TorqueCommand(5, 0.3, (0.0, 0.0, 1e3)), v.IMPLAUSIBLE),
        (TorqueCommand(-5, 0.3, (0.0, 0.0, 0.0)), v.IMPLAUSIBLE),
        (AttitudeCommand(5, 0.3, 0.0, 0.0, 0.0), v.WRONG_MODE),  # paper-sim flies torque
        # the attitude set-point a torque carries (the watchdog's onboard step flies it): all or none, in range
        (TorqueCommand(5, 0.3, (0.0, 0.0, 0.0), 0.1, -0.1, 2.0), None),
        (TorqueCommand(5, 0.3, (0.0, 0.0, 0.0), 0.1, None, 2.0), v.NON_FINITE),
        (TorqueCommand(5, 0.3, (0.0, 0.0, 0.0), 2.0, 0.0, 0.0), v.IMPLAUSIBLE),  # past asin's range
        (TorqueCommand(5, 0.3, (0.0, 0.0, 0.0), 0.0, math.inf, 0.0), v.NON_FINITE),
    ],
)
def test_a_bad_command_is_refused_with_its_reason(command, reason):
    assert v.check_command(command, LIMITS) == reason


def test_a_bad_state_is_refused_with_its_reason():
    state = IdealPlant(SCENARIO).states()[0]
    assert v.check_state(state, LIMITS) is None
    for change, reason in [
        ({"pos_world_m": (math.nan, 0.0, 0.0)}, v.NON_FINITE),
        ({"quat_wxyz": (2.0, 0.0, 0.0, 0.0)}, v.IMPLAUSIBLE),
        ({"tick": 7}, v.IMPLAUSIBLE),  # t_s is tick 0's
        ({"config_version": -1}, v.IMPLAUSIBLE),
        ({"command_delay_s": -0.01}, v.IMPLAUSIBLE),  # the plant's measured command delay
        ({"command_delay_s": 1e3}, v.IMPLAUSIBLE),
        ({"command_delay_s": math.nan}, v.NON_FINITE),
    ]:
        assert v.check_state(msgspec.structs.replace(state, **change), LIMITS) == reason, change


def test_ticks_in_order_within_the_window_and_a_jump_taken_only_when_the_next_tick_confirms_it():
    gate = v.TickGate()
    assert gate.admit(5, 0, 7) is None and gate.newest == 5
    assert gate.admit(4, 0, 7) == v.OUT_OF_ORDER
    assert gate.admit(8, 0, 7) == v.FUTURE
    assert gate.admit(9, 0, 7) == v.FUTURE  # no resync: never beyond the window
    assert gate.admit(6, 6, 7) is None
    assert gate.admit(6, 7, 9) == v.STALE
    states = v.TickGate(resync=True)
    assert states.admit(10, 0, 12) is None
    assert states.admit(10**9, 0, 12) == v.FUTURE  # one far-future state: refused
    assert states.admit(11, 0, 13) is None  # the real next one still goes
    assert states.admit(500, 0, 13) == v.FUTURE
    assert states.admit(501, 0, 13) is None  # ... and a real jump is taken at its second tick


def test_a_configuration_must_be_newer_and_well_formed():
    base = initial_config(SCENARIO)
    ids = tuple(SCENARIO.ids)
    one = msgspec.structs.replace(base, version=1)
    assert v.check_config(one, ids, 0) is None
    assert v.check_config(base, ids, 0) == v.OLD_VERSION
    e = base.edges[0]
    for bad in [
        Config(1, (EdgeWeight(e.from_id, e.to_id, math.nan), *base.edges[1:]), base.offsets),
        Config(1, (EdgeWeight(e.from_id, e.to_id, -1.0), *base.edges[1:]), base.offsets),
        Config(1, (*base.edges, EdgeWeight(1, 99, 1.0)), base.offsets),
        Config(1, (*base.edges, EdgeWeight(2, 2, 1.0)), base.offsets),
        Config(1, (), base.offsets),  # no spanning tree, not forced
        Config(1, base.edges, {}),
        Config(1, base.edges, {**base.offsets, 1: CircleOffset(radius=math.inf)}),
    ]:
        assert v.check_config(bad, ids, 0) == v.BAD_CONFIG, bad
    assert v.check_config(Config(1, (), base.offsets, forced=True), ids, 0) is None  # forced: a user's choice


def test_a_status_must_be_finite_with_counts_not_negative():
    assert v.check_status(Status("agent", 1, 3, 4, 0, 1.0)) is None
    assert v.check_status(Status("agent", 1, 3, 4, 0, math.nan)) == v.NON_FINITE
    assert v.check_status(Status("agent", 1, -3, 4, 0, 1.0)) == v.IMPLAUSIBLE
    assert v.check_status(Status("admin", 1, 3, 4, 0, 1.0)) == v.IMPLAUSIBLE
    assert v.check_status(Status("plant", 0, 3, 4, 0, 1.0, watchdog={1: "onboard", 2: "land"})) is None
    assert v.check_status(Status("plant", 0, 3, 4, 0, 1.0, watchdog={1: "take over"})) == v.IMPLAUSIBLE


def test_rejections_count_per_key_and_reason_and_add_up():
    r = v.Rejections()
    r.add("uav/2/cmd", v.FUTURE)
    r.add("uav/2/cmd", v.FUTURE)
    r.add("config", v.OLD_VERSION)
    assert r.by_key == {"uav/2/cmd": {v.FUTURE: 2}, "config": {v.OLD_VERSION: 1}} and r.total == 3
    assert v.combined(r.by_key, {"uav/2/cmd": {v.NON_FINITE: 1}}) == {
        "uav/2/cmd": {v.FUTURE: 2, v.NON_FINITE: 1},
        "config": {v.OLD_VERSION: 1},
    }


def test_a_state_is_the_time_of_its_tick():
    state = State(3, 3 * PERIOD, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert v.check_state(state, LIMITS) is None
    assert v.check_state(msgspec.structs.replace(state, t_s=3.6 * PERIOD), LIMITS) == v.IMPLAUSIBLE

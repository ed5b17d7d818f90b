"""The agent's prediction over the control round trip (agents.predictor), pure."""

from __future__ import annotations

import math

import msgspec
import pytest

from corral.agents.predictor import MAX_HORIZON_S, Predictor, acceleration_of
from corral.messages import AttitudeCommand, State, TorqueCommand
from corral.vehicle import GRAVITY_M_S2

MASS_KG, PERIOD_S = 0.027, 0.01
HOVER_N = MASS_KG * GRAVITY_M_S2


def state(delay_s: float, *, vel=(1.0, 0.0, 0.0)) -> State:
    return State(7, 0.07, (0.0, 0.0, 1.0), vel, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0, delay_s)


def test_level_hover_thrust_asks_for_no_acceleration_and_a_tilt_leans_the_thrust():
    assert acceleration_of(AttitudeCommand(0, HOVER_N, 0.0, 0.0, 0.3), MASS_KG) == pytest.approx((0.0, 0.0, 0.0))
    ax, ay, az = acceleration_of(AttitudeCommand(0, HOVER_N / math.cos(0.2), 0.0, 0.2, 0.0), MASS_KG)
    assert ax == pytest.approx(GRAVITY_M_S2 * math.tan(0.2)) and ay == pytest.approx(0.0) and az == pytest.approx(0.0)
    _, ay, _ = acceleration_of(AttitudeCommand(0, HOVER_N, 0.2, 0.0, 0.0), MASS_KG)
    assert ay < 0.0  # positive roll tilts the thrust towards -y (Z-Y-X, as (8) resolves alpha)
    assert acceleration_of(TorqueCommand(0, HOVER_N, (0.0, 0.0, 0.0)), MASS_KG) is None  # no set-point
    with_setpoint = TorqueCommand(0, HOVER_N, (0.0, 0.0, 0.0), 0.0, 0.2, 0.0)
    assert acceleration_of(with_setpoint, MASS_KG) == acceleration_of(
        AttitudeCommand(0, HOVER_N, 0.0, 0.2, 0.0), MASS_KG
    )


def test_without_delay_the_state_is_the_measured_one():
    p = Predictor(mass_kg=MASS_KG, period_s=PERIOD_S)
    s = state(0.0)
    assert p.ahead(s) is s


def test_the_last_round_trip_of_commands_is_integrated_in_order_and_the_rest_at_constant_velocity():
    p = Predictor(mass_kg=MASS_KG, period_s=PERIOD_S)
    up = AttitudeCommand(0, 2.0 * HOVER_N, 0.0, 0.0, 0.0)  # +g upwards
    level = AttitudeCommand(0, HOVER_N, 0.0, 0.0, 0.0)
    for _ in range(50):
        p.command_sent(level)  # older than the delay: already in the measured state
    for _ in range(5):
        p.command_sent(up)
    ahead = p.ahead(state(0.05))  # 5 periods: the 5 climbing commands
    assert ahead.t_s == pytest.approx(0.12) and ahead.tick == 7
    assert ahead.pos_world_m == pytest.approx((0.05, 0.0, 1.0 + 0.5 * GRAVITY_M_S2 * 0.05**2))
    assert ahead.vel_world_m_s == pytest.approx((1.0, 0.0, GRAVITY_M_S2 * 0.05))
    assert ahead.quat_wxyz == (1.0, 0.0, 0.0, 0.0) and ahead.command_delay_s == 0.05
    short = Predictor(mass_kg=MASS_KG, period_s=PERIOD_S)
    short.command_sent(up)  # one command known, 3 periods of delay
    z = short.ahead(state(0.03)).pos_world_m[2]
    assert z == pytest.approx(1.0 + 0.5 * GRAVITY_M_S2 * 0.01**2 + GRAVITY_M_S2 * 0.01 * 0.02)


def test_the_horizon_is_bounded():
    p = Predictor(mass_kg=MASS_KG, period_s=PERIOD_S)
    far = p.ahead(state(30.0))
    assert far.t_s == pytest.approx(0.07 + MAX_HORIZON_S) and far.pos_world_m[0] == pytest.approx(MAX_HORIZON_S)


def test_a_realtime_agent_commands_for_the_predicted_state_and_a_lockstep_one_for_the_measured():
    from corral.agents.controller import from_scenario
    from corral.agents.lockstep import AgentProtocol
    from corral.config import initial_config
    from corral.plant.ideal import IdealPlant
    from corral.scenario import load
    from corral.swarm import SwarmView
    from corral.validate import limits_of

    from conftest import PAPER, agent_tracking

    sc = agent_tracking(load(PAPER))  # (the predictor serves the agent's own loops)
    measured = IdealPlant(sc).states()[0]

    def first_command(lockstep: bool, delay_s: float):
        sent = []
        a = AgentProtocol(
            from_scenario(sc, 0),
            SwarmView(sc.ids, initial_config(sc)),
            limits=limits_of(sc),
            lockstep=lockstep,
            send_share=lambda _: None,
            send_command=sent.append,
        )
        a.on_state(msgspec.structs.replace(measured, command_delay_s=delay_s))
        if lockstep:
            a.overdue(1.0, 0.0)  # (no neighbour's share: answer with none)
        return sent[0]

    assert first_command(False, 0.0) == first_command(True, 0.0)  # no delay: nothing predicted
    assert first_command(False, 0.2) != first_command(False, 0.0)

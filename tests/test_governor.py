"""The box holds on the vehicle corral ships: the envelope, the governor (pure), 60 random
scenarios of the new-user class on MuJoCo with the default vehicle and rates, the paper's
law one switch away, and ``corral check`` warning before flight."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from corral.agents.governor import Governor
from corral.metrics import CONSENSUS_SPREAD_M
from corral.random_scenario import duration_s, long_enough, scenario_text
from corral.scenario import decode, load
from corral.sim.check import check
from corral.sim.runner import run
from corral.theory.envelope import envelope
from corral.transform import span_of
from corral.vehicle import CRAZYFLIE2, GRAVITY_M_S2

from conftest import TOPOLOGIES

PAPER = load(TOPOLOGIES / "paper-sim.toml")
N_SWEEP = 60
FAILING_SEED = 0  # the paper's law flies it through a wall (measured, 10 s: 912 violating ticks, 24 m out, 2 flips)


def governed(seed: int, governor: str = "on"):
    text = scenario_text(seed)
    if governor == "off":
        text = text.replace("[box]", '[control]\ngovernor = "off"\n[box]', 1)
    return decode(text, source=f"vehicle-class-{seed}")


def test_the_crazyflie_envelope():
    env = envelope(CRAZYFLIE2, PAPER.control)
    assert env.thrust_to_weight == pytest.approx(0.6 / (0.027 * GRAVITY_M_S2))
    assert env.up_m_s2 == pytest.approx(0.6 / 0.027 - GRAVITY_M_S2)
    assert env.down_m_s2 == pytest.approx(0.8 * GRAVITY_M_S2)  # alpha_z >= 0.2 g
    assert env.tilt_limit_deg == 45.0 and env.horizontal_m_s2 == pytest.approx(GRAVITY_M_S2)
    assert env.cruise_speed_m_s == pytest.approx(math.sqrt(2.0 * 0.5 * 0.8 * GRAVITY_M_S2 * 1.0))
    # the vertical range the governor allows keeps horizontal authority while descending
    low, high = env.alpha_z_range_m_s2
    assert low == pytest.approx(GRAVITY_M_S2 - 0.5 * env.down_m_s2) and high == pytest.approx(
        GRAVITY_M_S2 + 0.5 * env.up_m_s2
    )


def test_the_tracking_shaping_leaves_a_feasible_error_alone_and_bounds_the_speed_towards_a_wall():
    env = envelope(CRAZYFLIE2, PAPER.control)
    gov = Governor(env, (span_of((-2.0, 2.0)), None, span_of((0.0, 4.0))), lambda_p=3.0)
    assert gov.error(0, 0.1, 0.0, 1.0, 0.0) == 0.1  # asks 0.3 m/s: untouched, the same float
    shaped = gov.error(0, -5.0, 0.0, 1.0, 0.0)  # asks 15 m/s towards x = 2 m
    assert (0.0 - 3.0 * shaped) / 1.0 == pytest.approx(env.cruise_speed_m_s)
    near = gov.error(0, -5.0, 0.0, 1.0, 1.9)  # 0.1 m from the wall: what brakes within 0.1 m
    assert -3.0 * near == pytest.approx(math.sqrt(2.0 * env.brake_m_s2(0, True) * 0.1))
    assert gov.error(1, -50.0, 0.0, 1.0, 0.0) * -3.0 == pytest.approx(env.cruise_speed_m_s)  # unbounded axis: cruise
    up = gov.error(2, -5.0, 0.0, 1.0, 3.9)  # upwards, 0.1 m below the ceiling: brakes on gravity less thrust
    assert -3.0 * up == pytest.approx(math.sqrt(2.0 * env.brake_down_m_s2 * 0.1))


def test_the_heading_is_psi_d_unless_the_measured_yaw_is_far_from_it():
    gov = Governor(envelope(CRAZYFLIE2, PAPER.control), (None, None, None), lambda_p=3.0)
    assert gov.heading(0.05, 0.0) == 0.0  # inside the band: psi_d itself
    assert gov.heading(1.0, 0.0) == pytest.approx(0.9) and gov.heading(-1.0, 0.2) == pytest.approx(-0.9)
    assert gov.heading(3.1, -3.1) == -3.1  # 0.083 rad apart across +-pi: inside the band
    turned = gov.heading(2.9, -3.1)  # 0.283 rad apart the short way: 0.1 rad from 2.9, towards -3.1
    assert math.cos(turned - 3.0) == pytest.approx(1.0) and math.sin(turned - 3.0) == pytest.approx(0.0, abs=1e-12)


def test_the_reference_shaping_keeps_the_direction_and_bounds_the_speed():
    env = envelope(CRAZYFLIE2, PAPER.control)
    gov = Governor(env, (None, None, None), lambda_p=3.0)
    assert gov.reference((0.5, 0.2, 0.1), (0.1, 0.0, 0.0), (1.0, 1.0, 1.0)) == (1.0, 1.0)
    speed, accel = gov.reference((30.0, 40.0, 0.0), (0.0, 0.0, 0.0), (1.0, 2.0, 1.0))
    assert speed * math.hypot(30.0, 20.0) == pytest.approx(env.cruise_speed_m_s) and accel == speed


@pytest.mark.parametrize("seed", range(N_SWEEP))
@pytest.mark.slow
def test_random_scenarios_of_the_new_user_class_stay_in_the_box_on_the_shipped_vehicle(seed):
    """The class of corral/random_scenario.py on MuJoCo, default vehicle and rates: no
    violation, no flip, and consensus whenever the run is long enough to judge it."""
    sc = governed(seed)
    s = run(sc, plant="mujoco", duration_s=duration_s(sc))
    assert s.rejected == {}  # validation refused nothing the law sent
    assert s.violations == 0, (s.min_margin_m, s.max_tilt_deg)
    assert not s.flipped, s.max_tilt_deg
    if long_enough(sc):
        assert s.final_spread_m < CONSENSUS_SPREAD_M, s.final_spread_m


def test_the_paper_s_law_flies_a_failing_scenario_through_the_wall_and_the_governor_keeps_it_in():
    off = run(governed(FAILING_SEED, "off"), plant="mujoco", duration_s=10.0)
    on = run(governed(FAILING_SEED, "on"), plant="mujoco", duration_s=10.0)
    assert off.violations > 0 and off.governor_active_s == 0.0
    assert off.rejected == {}  # a vehicle flipping through the wall still sends valid commands
    assert on.violations == 0 and on.governor_active_s > 0.0 and not on.flipped


# three UAVs near each other mid-box on a directed ring: nothing asks for much
GENTLE = (
    'name = "gentle"\n[box]\nx = [-3.0, 3.0]\ny = [-3.0, 3.0]\nz = [0.0, 4.0]\n'
    + "".join(
        f"[[uav]]\nid = {i}\nposition = {list(p)}\n"
        for i, p in ((1, (0.1, 0.0, 2.0)), (2, (0.0, 0.1, 2.05)), (3, (-0.1, 0.0, 1.95)))
    )
    + "".join(f"[[edge]]\nfrom = {j}\nto = {i}\n" for j, i in ((1, 2), (2, 3), (3, 1)))
)


@pytest.mark.parametrize("plant", ["mujoco", "ideal"])
def test_where_the_governor_stays_idle_the_flight_is_bit_identical_to_governor_off(plant):
    on = run(decode(GENTLE), plant=plant, duration_s=5.0)
    off = run(decode(GENTLE.replace("[box]", '[control]\ngovernor = "off"\n[box]')), plant=plant, duration_s=5.0)
    assert on.governor_active_s == 0.0
    assert [u.final_position_m for u in on.uav.values()] == [u.final_position_m for u in off.uav.values()]


@pytest.mark.parametrize("plant", ["mujoco", "ideal"])
def test_paper_sim_keeps_its_consensus_point_while_the_governor_shapes_the_climb(plant):
    """The governor acts on paper-sim during the climb from the floor (it asks ~2.9 m/s,
    over the 2.8 m/s cruise); the consensus point stays within 1 cm of the predicted one."""
    s = run(PAPER, plant=plant)
    assert 0.0 < s.governor_active_s < 5.0  # during the climb, not the whole 20 s
    assert s.consensus_shift_m < 0.01 and s.violations == 0 and s.final_spread_m < 0.01
    assert not s.flipped and s.max_tilt_deg < 60.0


@pytest.mark.process
def test_check_warns_on_a_scenario_that_needs_the_governor_and_is_quiet_on_paper_sim(tmp_path):
    report = check(governed(FAILING_SEED), shift=False)  # (the shift: tests/test_check.py)
    assert report["verdict"].startswith("needs the governor") and report["governor_expected_to_act"]
    assert any("can brake from at most" in w for w in report["warnings"])
    off = check(governed(FAILING_SEED, "off"), shift=False)
    assert off["verdict"].startswith("infeasible") and any("leave the box" in w for w in off["warnings"])
    paper = check(PAPER)
    assert paper["warnings"] == [] and paper["verdict"].startswith("feasible")
    path = tmp_path / "needs.toml"
    path.write_text(scenario_text(FAILING_SEED))
    out = subprocess.run(
        [sys.executable, "-m", "corral", "check", str(path), "--no-shift"], capture_output=True, text=True, check=True
    )
    assert "needs the governor" in out.stdout and "warning: UAV" in out.stdout
    js = json.loads(
        subprocess.run(
            [sys.executable, "-m", "corral", "check", str(path), "--json", "--no-shift"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    assert js["envelope"]["cruise_speed_m_s"] > 0 and any(d["needs_governor"] for d in js["demands"])

"""``corral check`` says where the governor lands the consensus point, and does not call a
scenario feasible whose consensus asks three times the cruise speed or more.

The shift is measured by a lockstep flight on the ideal plant (corral/sim/governor_shift.py),
deterministic up to floating point: across CPUs the final positions drift by about 1e-16 m
(docs/testing.md), so the tolerances here are those of the figures they compare with.
"""

from __future__ import annotations

import json
import math

import pytest

from corral.commands import cli
from corral.scenario import decode, load
from corral.sim.check import check
from corral.sim.governor_shift import estimate
from corral.sim.runner import run
from corral.theory.envelope import envelope
from corral.theory.feasibility import MOVES_AT_CRUISE, Demand, initial_demands, verdict_of
from corral.vehicle import vehicle_params

from conftest import PAPER, TOPOLOGIES

SWARM_12 = TOPOLOGIES / "swarm-12-weighted.toml"
# Measured for issue 23 (corral sim, ideal and MuJoCo alike): where swarm-12-weighted lands,
# given to 3 decimals (the two plants differ in the 4th: 1 mm), and its consensus_shift_m, to 2.
SWARM_12_LANDED_M = (0.012, -0.090, 0.818)
SWARM_12_SHIFT_M = 0.37


@pytest.fixture(scope="module")
def swarm_12_report():
    return check(load(SWARM_12))


def test_check_states_the_governors_shift_on_swarm_12_weighted(swarm_12_report):
    """0.37 m, within the rounding of the figure it is held to (0.005 m): the run itself is
    reproducible to ~1e-16 m, so the tolerance is the figure's, not the machine's."""
    shift = swarm_12_report["governor_shift"]
    assert shift["estimated"] and shift["method"] == "invariant" and shift["consensus"]
    assert shift["shift_m"] == pytest.approx(SWARM_12_SHIFT_M, abs=0.005)
    assert shift["landed_beta_m"] == pytest.approx(SWARM_12_LANDED_M, abs=0.001)
    assert shift["predicted_beta_m"] == pytest.approx(swarm_12_report["predicted_consensus_beta_m"], abs=1e-15)
    assert 2.0 < shift["shaped_until_s"] < shift["flown_s"] < load(SWARM_12).duration_s  # stopped early
    verdict = swarm_12_report["verdict"]
    assert verdict.startswith("the point will move") and "0.368 m from the predicted point" in verdict
    assert "UAVs 4, 8" in verdict  # the two whose consensus asks >= 3x the 2.8 m/s cruise


def test_the_landed_point_is_where_corral_sim_ends_on_the_ideal_plant(swarm_12_report):
    """The early stop loses nothing: the sim flown 10 s (spread 1.2 cm) ends within 1 mm of
    the check's point (measured 3e-7 m); the invariant is exact once no reference is scaled."""
    summary = run(load(SWARM_12), plant="ideal", duration_s=10.0)
    shift = swarm_12_report["governor_shift"]
    assert math.dist(summary.final_consensus_beta_m, shift["landed_beta_m"]) < 1e-3
    assert summary.consensus_shift_m == pytest.approx(shift["shift_m"], abs=1e-3)
    assert "0.368 m from the predicted point" in summary.verdict  # the sim's result line says it too


def test_check_on_paper_sim_keeps_feasible_and_says_the_point_stays():
    report = check(load(PAPER))
    shift = report["governor_shift"]
    assert shift["estimated"] and shift["shift_m"] < 0.01  # 1.1 mm measured (docs/theory.md: within 1 cm)
    assert report["verdict"].startswith("feasible: every demand") and "lands 0.001 m from" in report["verdict"]


def test_the_text_report_has_the_landed_line_and_no_shift_skips_the_run(capsys):
    assert cli.main(["check", str(SWARM_12)]) == 0
    out = capsys.readouterr().out
    landed = next(line for line in out.splitlines() if "landed consensus beta" in line)
    assert "[0.0123, -0.0904, 0.8175] m, 0.368 m from the predicted point" in landed
    assert "verdict: the point will move" in out and "verdict: feasible" not in out
    assert cli.main(["check", str(SWARM_12), "--no-shift", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["governor_shift"] == {"estimated": False, "reason": "--no-shift"}
    assert report["verdict"].startswith("the point will move")  # the 3x rule, without the run
    assert "without --no-shift" in report["verdict"]


def _demands(speeds_m_s: list[float], needs: bool = False) -> list[Demand]:
    return [Demand(k + 1, 0.0, v, (), needs and k == 0, False) for k, v in enumerate(speeds_m_s)]  # type: ignore[arg-type]


def test_the_verdict_calls_a_moving_point_what_it_is():
    scenario = load(PAPER)
    env = envelope(vehicle_params(scenario.vehicle), scenario.control)
    slow, fast = [1.0, 2.0], [1.0, MOVES_AT_CRUISE * env.cruise_speed_m_s]
    assert verdict_of(scenario, env, _demands(slow)).startswith("feasible: every demand")
    assert verdict_of(scenario, env, _demands(slow), 0.049).startswith("feasible: every demand")
    assert verdict_of(scenario, env, _demands(slow), 0.05).startswith("the point will move: an ideal-plant run")
    assert verdict_of(scenario, env, _demands(fast)).startswith("the point will move: the consensus of UAV 2 ")
    # at 3x the measured shift decides: a point that stays is feasible, but the verdict says why to look
    small = verdict_of(scenario, env, _demands(fast), 0.002)
    assert small.startswith("feasible with the governor: the consensus of UAV 2 asks") and "0.002 m" in small
    assert verdict_of(scenario, env, _demands(fast, needs=True), 0.3).startswith("needs the governor (UAVs [1])")
    off = decode(PAPER.read_text().replace("[control]", '[control]\ngovernor = "off"', 1))
    assert verdict_of(off, env, _demands(fast)).startswith("feasible")  # nothing scales (3a): nothing moves it
    assert verdict_of(off, env, _demands(fast, needs=True)).startswith("infeasible")


def test_without_the_governor_or_a_spanning_tree_nothing_is_flown():
    off = decode(PAPER.read_text().replace("[control]", '[control]\ngovernor = "off"', 1))
    assert check(off)["governor_shift"]["estimated"] is False
    text = PAPER.read_text()
    rootless = text[: text.index("[[edge]]")] + "[[edge]]\nfrom = 1\nto = 2\n"  # 3 and 4 hear no one
    report = check(decode(rootless))
    assert not report["spanning_tree"] and report["governor_shift"]["reason"].startswith("no spanning tree")
    assert estimate(decode(rootless)) is None


def test_the_demands_of_swarm_12_weighted_ask_over_three_times_the_cruise():
    """The measured premise of the 3x rule on the shipped file (docs/theory.md, The governor)."""
    env, demands = initial_demands(load(SWARM_12))
    over = [d.uav_id for d in demands if d.consensus_speed_m_s >= MOVES_AT_CRUISE * env.cruise_speed_m_s]
    assert over == [4, 8]


def test_a_run_that_leaves_the_box_or_flips_is_a_warning(monkeypatch):
    from corral.sim import governor_shift

    real = governor_shift.estimate

    def broken(scenario):
        return real(scenario)._replace(violations=3, flipped=[2])

    monkeypatch.setattr(governor_shift, "estimate", broken)
    warnings = check(load(PAPER))["warnings"]
    assert "the ideal-plant run put a beta outside the box on 3 ticks" in warnings
    assert "UAVs [2] flipped in the ideal-plant run" in warnings


def test_check_says_where_an_onboard_swarm_lands_under_a_constant_link_delay():
    """Tracking onboard (the default): no loop carries the link's delay, the neighbours' terms
    are four delays late, and the point moves (100 ms: 0.95 m); at 500 ms the flight has not
    converged at 60 s, so no point is predicted (the ring's slowest mode, 2 s late, decays
    with an e-fold of 23 s). The flight is MuJoCo's, about 3 s here."""
    from corral.sim.check import link_delay_landing

    sc = load(PAPER)
    near = link_delay_landing(sc, 100.0)
    assert near["estimated"] and near["delay_ticks"] == 10 and near["spread_m"] < 1e-3
    assert 0.9 < near["shift_m"] < 1.0 and near["landed_beta_m"][2] < 3.0  # pulled down from 3.62 m
    far = link_delay_landing(sc, 500.0)
    assert not far["estimated"] and far["landed_beta_m"] is None and far["spread_m"] > 0.05

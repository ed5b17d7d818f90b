"""``[clock] share_delay_ticks``: lockstep with each share heard a tick (or D ticks) after it is
sent. The command of tick k uses the in-neighbours' shares of tick k - D, the consensus point
moves where the delayed invariant says (:func:`corral.theory.prediction.held_point`, exact for
one tick), ``corral up`` flies it as ``corral sim`` does, bit for bit (one machine, one run),
and a value the protocol cannot keep is refused, naming the field."""

from __future__ import annotations

import json
import math

import pytest

from corral.agents.controller import from_scenario
from corral.agents.lockstep import AgentProtocol
from corral.commands import cli
from corral.config import initial_config
from corral.new_scenario import scenario_text
from corral.plant.ideal import IdealPlant
from corral.scenario import ScenarioError, decode, load
from corral.sim.runner import run
from corral.swarm import SwarmView
from corral.theory.prediction import held_point, predicted_consensus_beta
from corral.validate import limits_of

from conftest import PAPER, agent_tracking


def _with_delay(text: str, ticks: int) -> str:
    """A scenario's text with ``share_delay_ticks`` in its ``[clock]`` table."""
    head, sep, tail = text.partition("\n[clock]")
    line, nl, rest = tail.partition("\n")
    assert sep and nl
    return f"{head}{sep}{line}\nshare_delay_ticks = {ticks}\n{rest}"


def _distance(a, b) -> float:
    return math.dist(a, b)  # m


@pytest.mark.unit
def test_the_default_is_the_papers_law_without_delay():
    assert load(PAPER).clock.share_delay_ticks == 0


@pytest.mark.unit
@pytest.mark.parametrize("ticks", [-1, 11])
def test_a_delay_the_protocol_cannot_keep_is_refused_naming_the_field(ticks):
    with pytest.raises(ScenarioError, match=r"\$\.clock\.share_delay_ticks: must be 0 to 10"):
        decode(_with_delay(PAPER.read_text(), ticks), source="delayed.toml")


@pytest.mark.unit
@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_one_tick_moves_the_consensus_to_the_delayed_invariants_point(plant):
    """The point with one tick differs from the undelayed one by about 2 cm (h k1 times the
    spread of the start); the run lands on its own point within what it lands on the
    undelayed one (paper-sim: 0.001 m on the ideal plant, test_sim.py), and not on the other."""
    delayed = decode(_with_delay(PAPER.read_text(), 1), source="delayed.toml")
    point, undelayed = predicted_consensus_beta(delayed), predicted_consensus_beta(load(PAPER))
    assert point == held_point(delayed, 1)
    assert _distance(point, undelayed) > 0.01
    result = run(delayed, plant=plant, duration_s=20.0)
    assert result.violations == 0 and result.time_to_consensus_s is not None
    landed = result.final_consensus_beta_m
    tolerance = 0.002 if plant == "ideal" else 0.01  # (test_sim.py's tolerances for the undelayed point)
    assert result.predicted_consensus_beta_m == point
    assert _distance(landed, point) < tolerance, (landed, point)
    assert _distance(landed, undelayed) > tolerance


@pytest.mark.unit
def test_corral_check_says_the_feasibility_is_judged_without_the_delay():
    from corral.sim.check import check

    delayed = check(decode(_with_delay(PAPER.read_text(), 1), source="delayed.toml"), shift=False)
    assert any("share_delay_ticks = 1: lockstep uses every share 10 ms late" in w for w in delayed["warnings"])
    assert not any("share_delay_ticks" in w for w in check(load(PAPER), shift=False)["warnings"])


@pytest.mark.unit
def test_corral_new_writes_the_delay(capsys):
    assert cli.main(["new", "5", "--share-delay-ticks", "1"]) == 0
    assert decode(capsys.readouterr().out, source="new.toml").clock.share_delay_ticks == 1
    assert "share_delay_ticks" not in scenario_text(5)


@pytest.mark.process
def test_lockstep_up_with_a_tick_of_delay_is_sim_bit_for_bit(up_factory, tmp_path):
    scenario = tmp_path / "delayed-12.toml"
    scenario.write_text(scenario_text(12, name="delayed-12", duration_s=4.0, share_delay_ticks=1))
    up = up_factory("--clock", "lockstep", "--duration", "4", scenario=scenario)
    code, err = up.finish()
    assert code == 0, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(scenario), plant="mujoco", duration_s=4.0)
    undelayed = run(decode(scenario_text(12, name="delayed-12", duration_s=4.0), source="x"), duration_s=4.0)
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m)  # bit for bit
    assert any(local.uav[u].final_position_m != undelayed.uav[u].final_position_m for u in local.uav)
    for key in ("final_spread_m", "min_margin_m", "violations", "flight_failed"):
        assert distributed[key] == getattr(local, key), key


class _Agent:
    """UAV ``uid``'s protocol of paper-sim with one tick of share delay, and what it sent."""

    def __init__(self, uid: int) -> None:
        self.shares, self.commands = [], []
        self.p = AgentProtocol(
            from_scenario(_RING, _RING.ids.index(uid)),
            SwarmView(_RING.ids, initial_config(_RING)),
            limits=limits_of(_RING),
            lockstep=True,
            send_share=self.shares.append,
            send_command=self.commands.append,
            share_delay_ticks=1,
        )


_RING = agent_tracking(decode(_with_delay(PAPER.read_text(), 1), source="delayed.toml"))


def _states(tick: int) -> list:
    plant = IdealPlant(_RING)
    plant.tick, plant.t_s = tick, tick * _RING.control_period_s
    return plant.states()


def _share_of(uid: int, tick: int):
    a = _Agent(uid)
    a.p.on_state(_states(tick)[_RING.ids.index(uid)])
    return a.shares[0]


def test_the_command_of_tick_k_uses_the_share_of_k_minus_1_and_goes_out_at_once():
    a = _Agent(2)  # hears 1 only
    a.p.on_state(_states(0)[1])
    assert [c.tick for c in a.commands] == [0]  # tick 0: no share to wait for (none is heard yet)
    a.p.on_share(1, _share_of(1, 0))
    a.p.on_share(1, _share_of(1, 1))  # (the share of tick 1, in before the own state of tick 1: not used by it)
    a.p.on_state(_states(1)[1])
    assert [c.tick for c in a.commands] == [0, 1]
    reference = from_scenario(_RING, 1)
    reference.share(_states(0)[1])
    reference.command(_states(0)[1], {})
    reference.share(_states(1)[1])
    assert a.commands[1] == reference.command(_states(1)[1], {1: _share_of(1, 0)})


def test_a_command_waits_for_the_share_of_the_tick_before():
    a = _Agent(2)
    a.p.on_state(_states(0)[1])
    a.p.on_state(_states(1)[1])
    assert [c.tick for c in a.commands] == [0]  # the share of tick 0 is not in
    a.p.on_share(1, _share_of(1, 0))
    assert [c.tick for c in a.commands] == [0, 1]


def test_an_agent_that_joins_late_uses_no_share_from_before_it_heard_its_neighbour():
    """Whether the share of the tick before its first came is a race: lockstep stays
    reproducible because none is used, however it went."""
    heard, missed = _Agent(2), _Agent(2)
    heard.p.on_share(1, _share_of(1, 4))
    for a in (heard, missed):
        a.p.on_state(_states(5)[1])
    assert heard.commands == missed.commands and [c.tick for c in heard.commands] == [5]


@pytest.mark.unit
def test_one_tick_flies_as_a_ten_ms_delay_fault_on_every_edge():
    """The same rule two ways: a share heard a tick late (``share_delay_ticks = 1``) and an edge
    fault of 10 ms (one 10 ms tick, rounded) on every edge give the same floats."""
    delayed = decode(_with_delay(PAPER.read_text(), 1), source="delayed.toml")
    faulted = decode(PAPER.read_text() + '\n[[fault]]\nkind = "delay"\ndelay_ms = 10.0\n', source="faulted.toml")
    a, b = run(delayed, plant="ideal", duration_s=3.0), run(faulted, plant="ideal", duration_s=3.0)
    assert all(a.uav[u].final_position_m == b.uav[u].final_position_m for u in a.uav)
    undelayed = run(load(PAPER), plant="ideal", duration_s=3.0)
    assert any(a.uav[u].final_position_m != undelayed.uav[u].final_position_m for u in a.uav)

"""Live lies: ``corral fault RUN-DIR lie agent/<i> --kind ...`` and ``honest agent/<i>``
(corral/commands/fault.py), the supervisor's check of the liars it would leave
(corral/config.py), the agent's switch at the version's tick (corral/agents/lockstep.py), and
a ``corral up`` whose summary counts the liar out of the normals."""

from __future__ import annotations

import json
import subprocess
import sys

import msgspec
import pytest

from corral.agents.controller import from_scenario
from corral.agents.lockstep import AgentProtocol
from corral.config import Refused, apply_edit, initial_config
from corral.messages import AddEdge, Honest, Lie, Reset
from corral.plant.ideal import IdealPlant
from corral.scenario import Adversary, load
from corral.swarm import SwarmView
from corral.transform import beta_of
from corral.validate import BAD_CONFIG, check_config, limits_of

from conftest import PAPER, TOPOLOGIES, Watcher
from procs import TIMEOUT_S, pid_alive, wait_for

RESILIENT_PATH = TOPOLOGIES / "resilient-7.toml"  # f = 1 on a 3-robust circulant; UAV 7 heard by 1 to 4
RESILIENT = load(RESILIENT_PATH)
FAR = Adversary(id=7, kind="constant", value_m=(3.0, -3.0, 3.6))  # far beyond the normals (test_resilience)


def _edit(config, edit, scenario=RESILIENT, t_s: float = 0.0):
    return apply_edit(config, edit, scenario=scenario, positions_m={}, t_s=t_s)


# -- the supervisor's check ------------------------------------------------------------------
def test_one_liar_where_f_1_tolerates_it_is_accepted_and_starts_at_the_edits_time():
    v0 = initial_config(RESILIENT)
    assert v0.adversaries == ()
    v1 = _edit(v0, Lie(FAR), t_s=3.25)
    assert v1.version == 1 and v1.adversaries == (msgspec.structs.replace(FAR, start_s=3.25),)
    assert v1.edges == v0.edges and v1.offsets == v0.offsets
    assert check_config(v1, tuple(RESILIENT.ids), 0) is None  # what every agent checks before keeping it
    # a new lie of the same UAV replaces its old one; an edge edit keeps the liars
    ramp = Adversary(id=7, kind="ramp", rate_m_s=(0.25, 0.0, 0.0), start_s=5.0)
    v2 = _edit(v1, Lie(ramp), t_s=4.0)
    assert v2.adversaries == (ramp,)  # (a start later than now stays)
    assert _edit(v2, AddEdge(1, 7)).adversaries == (ramp,)


def test_a_second_liar_is_refused_naming_who_hears_two_and_force_applies_it():
    """On resilient-7 every two UAVs share an out-neighbour (two 4-sets of 7 meet), so two
    liars break both models' count: refused with both reasons; forced, accepted."""
    v1 = _edit(initial_config(RESILIENT), Lie(FAR))
    frozen = Adversary(id=6, kind="frozen")
    with pytest.raises(Refused) as refused:
        _edit(v1, Lie(frozen))
    reason = str(refused.value)
    assert reason.startswith("UAVs 6, 7 lying would not be tolerated: UAV ")
    assert "would hear 2 liars, more than f = 1" in reason and "2 liars are more than f = 1 in all" in reason
    assert reason.endswith("(force to apply anyway)")
    assert {a.id for a in _edit(v1, Lie(frozen, force=True)).adversaries} == {6, 7}


def test_with_f_0_any_lie_is_refused_because_the_papers_law_trims_nothing():
    paper = load(PAPER)
    v0 = initial_config(paper)
    lie = Lie(Adversary(id=3, kind="frozen"))
    with pytest.raises(Refused, match=r"^UAV 3 lying would steer the swarm: with \[resilience\] f = 0 the paper's law"):
        _edit(v0, lie, scenario=paper)
    assert _edit(v0, msgspec.structs.replace(lie, force=True), scenario=paper).adversaries[0].id == 3


def test_below_2f_plus_1_robust_one_liar_is_refused(make_scenario):
    """f = 1 on a directed ring of 4 (1-robust, and not (2, 2)-robust): neither model holds."""
    uavs = "".join(f"[[uav]]\nid = {k}\nposition = [{k - 2.5}, 0.0, 1.0]\n" for k in range(1, 5))
    edges = "".join(f"[[edge]]\nfrom = {k}\nto = {k % 4 + 1}\n" for k in range(1, 5))
    ring = make_scenario(f'name = "ring"\n[box]\nx = [-3.0, 3.0]\n[resilience]\nf = 1\n{uavs}{edges}')
    with pytest.raises(Refused) as refused:
        _edit(initial_config(ring), Lie(Adversary(id=2, kind="frozen")), scenario=ring)
    assert str(refused.value) == (
        "UAV 2 lying would not be tolerated: the graph is not 3-robust (2f+1); "
        "the graph is not (2, 2)-robust (force to apply anyway)"
    )


@pytest.mark.parametrize(
    "adversary, reason",
    [
        (Adversary(id=9, kind="frozen"), "adversary id: unknown UAV id 9"),
        (Adversary(id=7, kind="ramp"), "adversary rate_m_s: a 'ramp' adversary needs rate_m_s"),
        (Adversary(id=7, kind="noise", sigma_m=-1.0), "adversary sigma_m: must be > 0, got -1.0"),
        (Adversary(id=7, kind="constant", value_m=(0.0, float("nan"), 1.0)), "adversary value_m: must be finite"),
    ],
)
def test_a_malformed_lie_is_refused_naming_its_field(adversary, reason):
    with pytest.raises(Refused, match="^" + reason.replace("(", r"\(").replace(")", r"\)")):
        _edit(initial_config(RESILIENT), Lie(adversary, force=True))


def test_honest_ends_a_lie_and_reset_goes_back_to_the_scenarios_liars():
    twin = load(TOPOLOGIES / "resilient-7-adversary.toml")  # UAV 7 lies from the scenario
    v0 = initial_config(twin)
    assert [a.id for a in v0.adversaries] == [7]
    v1 = _edit(v0, Honest(7), scenario=twin)
    assert v1.adversaries == () and v1.version == 1
    with pytest.raises(Refused, match="^UAV 7's agent is not lying$"):
        _edit(v1, Honest(7), scenario=twin)
    with pytest.raises(Refused, match="^unknown UAV id 8$"):
        _edit(v1, Honest(8), scenario=twin)
    assert _edit(v1, Reset(), scenario=twin).adversaries == v0.adversaries


def test_an_agent_drops_a_configuration_whose_liars_are_malformed():
    v1 = _edit(initial_config(RESILIENT), Lie(FAR))
    for bad in ((FAR, FAR), (msgspec.structs.replace(FAR, id=9),), (msgspec.structs.replace(FAR, kind="ramp"),)):
        assert check_config(msgspec.structs.replace(v1, adversaries=bad), tuple(RESILIENT.ids), 0) == BAD_CONFIG


# -- the agent's switch --------------------------------------------------------------------
def _agent_7(sent: list):
    return AgentProtocol(
        from_scenario(RESILIENT, RESILIENT.ids.index(7)),
        SwarmView(RESILIENT.ids, initial_config(RESILIENT)),
        limits=limits_of(RESILIENT),
        lockstep=True,
        send_share=sent.append,
        send_command=lambda command: None,
        bounds=RESILIENT.box.bounds,
    )


def _take(agent: AgentProtocol, plant: IdealPlant, version: int) -> None:
    """Give UAV 7's agent its state of the plant's tick, stamped with ``version``, adopting
    a new version as the agent process does, then step the plant."""
    state = msgspec.structs.replace(plant.states()[RESILIENT.ids.index(7)], config_version=version)
    if not agent.on_state(state):
        wired = agent.unpark()
        assert wired is not None
        agent.adopt(*wired)
        assert agent.unpark() is None
    plant.tick += 1
    plant.t_s = plant.tick * RESILIENT.control_period_s


def test_the_agent_lies_from_the_tick_its_version_is_adopted_and_stops_at_honest():
    """Constant: honest up to tick 4, the claimed beta from tick 5 (version 1); an edge edit
    (version 2) keeps the lie going; honest (version 3) from tick 12. Its count is kept."""
    sent: list = []
    agent, plant = _agent_7(sent), IdealPlant(RESILIENT)
    v1 = _edit(initial_config(RESILIENT), Lie(FAR), t_s=0.03)  # (the supervisor's time, a little behind)
    v2 = _edit(v1, AddEdge(1, 7))
    v3 = _edit(v2, Honest(7))
    for config in (v1, v2, v3):
        agent.on_config(config)
    assert max(agent.view.configs) == 3  # kept, every one (well formed)
    for tick in range(16):
        _take(agent, plant, 0 if tick < 5 else 1 if tick < 8 else 2 if tick < 12 else 3)
    bounds = RESILIENT.box.bounds
    claimed = [tuple(round(beta_of(s.pbar[k], bounds[k]), 9) for k in range(3)) for s in sent]
    assert [s.tick for s in sent] == list(range(16))
    assert all(c == FAR.value_m for c in claimed[5:12]) and not any(
        c == FAR.value_m for c in claimed[:5] + claimed[12:]
    )
    assert agent.lies == 7 and agent.ever_lied and agent.liar is None
    assert agent.controller.neighbours.get(1) == 1.0  # (version 2 was adopted too)


def test_a_frozen_lie_freezes_at_its_adoption_and_stays_frozen_across_versions():
    sent: list = []
    agent, plant = _agent_7(sent), IdealPlant(RESILIENT)
    v1 = _edit(initial_config(RESILIENT), Lie(Adversary(id=7, kind="frozen")))
    v2 = _edit(v1, AddEdge(1, 7))
    agent.on_config(v1), agent.on_config(v2)
    k = RESILIENT.ids.index(7)
    for tick in range(10):
        _take(agent, plant, 0 if tick < 3 else 1 if tick < 6 else 2)
        plant.x[k] = (plant.x[k][0] + 0.01, *plant.x[k][1:])  # (the plant stands still: UAV 7 moves 1 cm a tick)
    assert len({s.pbar for s in sent[3:]}) == 1 and sent[3].pbar != sent[2].pbar
    assert [s.tick for s in sent[3:]] == list(range(3, 10))  # the tick moves on


# -- corral up ---------------------------------------------------------------------------
def test_corral_fault_lie_in_a_running_swarm_is_trimmed_and_the_summary_counts_it_out(up_factory):
    """resilient-7 in lockstep, paused while the lie is asked (so it comes at a known
    point): UAV 7 claims a point far beyond the others; a second liar is refused (exit 1,
    the reason); ``honest`` ends the lie. The normals (UAVs 1 to 6) agree inside their
    initial range, and the summary names UAV 7's lie."""
    up = up_factory("--clock", "lockstep", "--duration", "12", scenario=RESILIENT_PATH)
    watch = Watcher(up.info["router"], up.info["swarm"], scenario=RESILIENT_PATH)

    def corral(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "corral", *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)

    def fault(*args: str) -> subprocess.CompletedProcess:
        return corral("fault", str(up.run_dir), *args)

    def paused(then) -> None:
        assert corral("edit", "--run-dir", str(up.run_dir), "pause").returncode == 0
        try:
            then()
        finally:
            assert corral("edit", "--run-dir", str(up.run_dir), "resume").returncode == 0

    try:
        wait_for(lambda: watch.tick > 50, what="ticks of flight")

        def lie() -> None:
            out = fault("lie", "agent/7", "--kind", "constant", "--value-m", "3", "-3", "3.6")
            assert out.returncode == 0 and out.stdout == "accepted: version 1\n", out.stdout + out.stderr
            second = fault("lie", "agent/6", "--kind", "frozen")
            assert second.returncode == 1, second.stdout + second.stderr
            assert second.stdout.startswith("refused: UAVs 6, 7 lying would not be tolerated: ")

        paused(lie)
        lied_from = watch.tick
        wait_for(lambda: watch.tick > lied_from + 300, what="3 s of the lie")

        def honest() -> None:
            out = fault("honest", "agent/7")
            assert out.returncode == 0 and out.stdout == "accepted: version 2\n", out.stdout + out.stderr

        paused(honest)
    finally:
        watch.close()
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    n = s["resilience"]
    assert n["normal_ids"] == [1, 2, 3, 4, 5, 6] and n["adversaries"][0].startswith("UAV 7: constant from ")
    assert n["final_spread_m"] < 0.05 and n["inside_initial_range"] == [True, True, True]
    assert 300 <= s["uav"]["7"]["lies"] < 1200 and "lies" not in s["uav"]["1"]
    assert s["uav"]["1"]["trimmed_from"]["7"] > 0 and s["violations"] == 0
    assert "the normals (UAV 7 lying)" in s["verdict"] and s["verdict"].startswith("ok: ")
    assert not any(pid_alive(p) for p in up.pids())


# -- warned before flight --------------------------------------------------------------------
@pytest.mark.process
def test_sim_and_up_warn_of_liars_the_scenario_does_not_tolerate(tmp_path):
    """As corral check says: f = 0 with an [[adversary]] (nothing trims it), f = 2 on the
    3-robust circulant (naming the two sets); the shipped twin, tolerated, says nothing."""
    from corral.commands.options import resilience_warnings

    twin = load(TOPOLOGIES / "resilient-7-adversary.toml")
    assert resilience_warnings(twin) == [] and resilience_warnings(load(PAPER)) == []
    paper_law = msgspec.structs.replace(twin, resilience=msgspec.structs.replace(twin.resilience, f=0))
    assert resilience_warnings(paper_law) == [
        "[resilience] f = 0: the paper's law trims nothing, so the liars (UAV 7) steer the swarm"
    ]
    f2 = msgspec.structs.replace(twin, resilience=msgspec.structs.replace(twin.resilience, f=2))
    (warning,) = resilience_warnings(f2)
    assert warning.startswith("[resilience] f = 2 is not tolerated") and "W-MSR needs 5-robust" in warning
    path = tmp_path / "f0.toml"
    path.write_text((TOPOLOGIES / "resilient-7-adversary.toml").read_text().replace("\nf = 1\n", "\nf = 0\n"))
    out = subprocess.run(
        [sys.executable, "-m", "corral", "sim", str(path), "--duration", "0.1", "--quiet"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert out.returncode == 0 and out.stderr.splitlines()[0] == (
        "corral sim: warning: [resilience] f = 0: the paper's law trims nothing, so the liars (UAV 7) steer the swarm"
    )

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
from corral.commands.edit import send
from corral.config import Refused, apply_edit, initial_config
from corral.messages import AddEdge, Honest, Lie, Pause, Reset
from corral.offsets import offset_at
from corral.plant.ideal import IdealPlant
from corral.recording import mcap_file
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


def test_two_liars_no_normal_hears_both_are_tolerated_until_an_edge_makes_one_hear_both(make_scenario):
    """C_9(1, 2, 3, 4): UAV i hears i - 1, ..., i - 4 (mod 9), 3-robust (checked). Liars 0
    and 4: no normal hears both (0 is heard by 1-4, 4 by 5-8), so the f-local model holds
    with f = 1 though there are 2 in all: accepted. The edge 0 -> 5 would have UAV 5 hear
    both: refused, naming it; forced, applied. And 9 liars of 9 are refused even forced."""
    from corral import graph as g
    from corral.theory import robustness as rb

    uavs = "".join(f"[[uav]]\nid = {k}\nposition = [{k * 0.5 - 2.0}, 0.0, 1.0]\n" for k in range(9))
    edges = "".join(f"[[edge]]\nfrom = {(i - d) % 9}\nto = {i}\n" for i in range(9) for d in (1, 2, 3, 4))
    c9 = make_scenario(f'name = "c9"\n[box]\nx = [-3.0, 3.0]\n[resilience]\nf = 1\n{uavs}{edges}')
    assert rb.robustness(g.Graph.of(c9.ids, [(e.from_, e.to, 1.0) for e in c9.edge])).r == 3
    config = _edit(initial_config(c9), Lie(Adversary(id=0, kind="frozen")), scenario=c9)
    config = _edit(config, Lie(Adversary(id=4, kind="frozen")), scenario=c9)
    assert {a.id for a in config.adversaries} == {0, 4}
    with pytest.raises(Refused) as refused:
        _edit(config, AddEdge(0, 5), scenario=c9)
    assert str(refused.value) == (
        "UAVs 0, 4 lying would not be tolerated after this edit: UAV 5 would hear 2 liars, more than f = 1; "
        "2 liars are more than f = 1 in all (force to apply anyway)"
    )
    assert _edit(config, AddEdge(0, 5, force=True), scenario=c9).version == config.version + 1
    for uid in range(1, 9):
        if uid != 4 and uid != 8:
            config = _edit(config, Lie(Adversary(id=uid, kind="frozen"), force=True), scenario=c9)
    with pytest.raises(Refused, match=r"^every UAV would lie: no normal UAV would be left"):
        _edit(config, Lie(Adversary(id=8, kind="frozen"), force=True), scenario=c9)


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


def test_a_live_ramp_counts_from_the_edits_time_and_starts_at_its_versions_tick():
    """The supervisor's time (0.03 s) is the ramp's start_s; the version is adopted at tick 5
    (0.05 s): honest before, and the first lie is the true beta + rate * 0.02 s."""
    sent: list = []
    agent, plant = _agent_7(sent), IdealPlant(RESILIENT)
    ramp = Adversary(id=7, kind="ramp", rate_m_s=(0.5, 0.0, -0.25))
    v1 = _edit(initial_config(RESILIENT), Lie(ramp), t_s=0.03)
    assert v1.adversaries[0].start_s == 0.03
    agent.on_config(v1)
    for tick in range(8):
        _take(agent, plant, 0 if tick < 5 else 1)
    bounds, k = RESILIENT.box.bounds, RESILIENT.ids.index(7)
    delta = offset_at(RESILIENT.uav[k].offset, 0.0).value  # (a fixed heptagon: rate 0)
    true = [plant.x[k][a] - delta[a] for a in range(3)]  # (the plant stands still)
    claimed = [[beta_of(sh.pbar[a], bounds[a]) for a in range(3)] for sh in sent]
    assert claimed[4] == pytest.approx(true, abs=1e-9)
    for tick in (5, 6, 7):
        since_s = tick * RESILIENT.control_period_s - 0.03
        assert claimed[tick] == pytest.approx([true[0] + 0.5 * since_s, true[1], true[2] - 0.25 * since_s], abs=1e-9)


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
def test_corral_fault_lie_in_a_running_swarm_is_trimmed_and_the_summary_counts_it_out(up_factory, tmp_path):
    """resilient-7 in lockstep, paused while the lie is asked (so it comes at a known
    point): UAV 7 claims a point far beyond the others; a second liar is refused (exit 1,
    the reason); ``honest`` ends the lie. The normals (UAVs 1 to 6) agree inside their
    initial range, and the summary names UAV 7's lie."""
    recorded = tmp_path / "lie.mcap"
    # 40 s simulated: the pauses come from the test's own session within a tick or so of the
    # tick it waits for, and the run must still be flying then on any machine (here 40 s of
    # lockstep resilient-7 flies in about 15 s of wall time; the lie needs 3 s of it)
    up = up_factory("--clock", "lockstep", "--duration", "40", "--record", str(recorded), scenario=RESILIENT_PATH)
    watch = Watcher(up.info["router"], up.info["swarm"], scenario=RESILIENT_PATH)

    def corral(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "corral", *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)

    def fault(*args: str) -> subprocess.CompletedProcess:
        return corral("fault", str(up.run_dir), *args)

    def paused(then) -> None:  # (Pause from a session of the test's: corral edit's start-up is a second)
        assert send(up.info["router"], up.info["swarm"], Pause(True)).accepted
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
    assert s["uav"]["7"]["lies"] >= 300 and "lies" not in s["uav"]["1"]
    # the recording: UAV 7 honest at first, then the claim, then honest again to the end
    bounds = RESILIENT.box.bounds
    claims = {}
    for r in mcap_file.read(recorded):
        if r.kind == "share" and r.uav_id == 7:
            claims[r.message.tick] = tuple(round(beta_of(r.message.pbar[k], bounds[k]), 6) for k in range(3))
    ticks = sorted(claims)
    lied = [t for t in ticks if claims[t] == FAR.value_m]
    assert lied and ticks[0] < lied[0] and lied[-1] < ticks[-1]  # (some honest before, some after)
    assert lied == list(range(lied[0], lied[-1] + 1))  # one stretch, as long as the agent counted
    assert all(claims[t] != FAR.value_m for t in ticks if t > lied[-1])
    assert len(lied) == s["uav"]["7"]["lies"]  # (a share of each tick recorded, lockstep: none lost)
    assert s["uav"]["1"]["trimmed_from"]["7"] > 0 and s["violations"] == 0
    assert "the normals (UAV 7 lying)" in s["verdict"] and s["verdict"].startswith("ok: ")
    assert not any(pid_alive(p) for p in up.pids())


# -- warned before flight --------------------------------------------------------------------
@pytest.mark.process
def test_the_warnings_before_flight_name_liars_the_scenario_does_not_tolerate(tmp_path):
    """What corral sim and corral up print first (options.resilience_warnings), as corral
    check says: f = 0 with an [[adversary]] (nothing trims it), two liars where f = 1 (as a
    live lie would be refused), f = 2 on the 3-robust circulant (naming the two sets); the
    shipped twin, tolerated, says nothing. corral sim prints it, as a process."""
    from corral.flags.options import resilience_warnings

    twin = load(TOPOLOGIES / "resilient-7-adversary.toml")
    assert resilience_warnings(twin) == [] and resilience_warnings(load(PAPER)) == []
    paper_law = msgspec.structs.replace(twin, resilience=msgspec.structs.replace(twin.resilience, f=0))
    assert resilience_warnings(paper_law) == [
        "the liars (UAV 7) steer the swarm: with [resilience] f = 0 the paper's law trims nothing"
    ]
    two = msgspec.structs.replace(twin, adversary=[*twin.adversary, Adversary(id=6, kind="frozen")])
    assert resilience_warnings(two) == [  # (what the supervisor would say of the same two live)
        "the liars (UAV 6, 7) are not tolerated: UAV 3 would hear 2 liars, more than f = 1; "
        "2 liars are more than f = 1 in all"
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
        "corral sim: warning: the liars (UAV 7) steer the swarm: with [resilience] f = 0 the paper's law trims nothing"
    )

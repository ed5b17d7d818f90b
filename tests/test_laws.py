"""Fly your own law (corral/law_interface.py, docs/laws.md): a scenario names its law; the
paper's is the default and flies as before; the linear law (the paper's loops on beta, no
barrier transform) and the tutorial's law, loaded by ``MODULE:CLASS`` from the scenario's
folder, fly in ``corral sim`` and lockstep ``corral up`` bit for bit alike, under a link
delay in realtime, and under W-MSR; a law that cannot load is bad input naming the file and
the field; a law that fails in flight is counted and named, its UAV held, the others fly on;
``corral compare`` flies laws side by side."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import msgspec
import pytest

from corral.agents.controller import Controller
from corral.commands import cli
from corral.compare.flights import Row
from corral.compare.report import failed_laws, table, verdict
from corral.exit_codes import EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED
from corral.laws.load import make_law
from corral.scenario import decode, load
from corral.sim.runner import run
from corral.theory.prediction import predicted_consensus_beta

from conftest import PAPER, ROOT, TOPOLOGIES

EXAMPLES = ROOT / "examples"
TUTORIAL = EXAMPLES / "laws" / "pd-consensus.toml"
TUTORIAL_LAW = EXAMPLES / "laws" / "pd_consensus.py"
RESILIENT_ADVERSARY = TOPOLOGIES / "resilient-7-adversary.toml"


def _with_law(path: Path, law: str, **control) -> object:
    s = load(path)
    return msgspec.structs.replace(s, control=msgspec.structs.replace(s.control, law=law, **control))


def test_no_law_is_the_papers():
    scenario = load(PAPER)
    assert scenario.control.law == "paper"
    assert type(make_law(scenario, 0)) is Controller


def test_a_law_beside_the_scenario_is_imported_by_its_path(tmp_path):
    shutil.copy(TUTORIAL_LAW, tmp_path / "mine.py")
    text = TUTORIAL.read_text().replace('law = "pd_consensus:PdConsensus"', 'law = "mine:PdConsensus"')
    scenario = decode(text, source="s.toml", base_dir=tmp_path)
    assert scenario.control.law == f"{(tmp_path / 'mine.py').resolve()}:PdConsensus"
    law = make_law(scenario, 1)
    assert law.uav_id == scenario.ids[1] and type(law).__name__ == "PdConsensus"


BROKEN = {  # [control] law -> what the error line says (the law file is tests' own, in tmp)
    "nolaw": "no law 'nolaw' (known: paper, linear",
    "no_such_module:Law": "does not import: ModuleNotFoundError",
    "broken:Missing": "has no 'Missing'",
    "broken:Raises": "fails to make UAV 1's law: RuntimeError: no gains",
    "broken:NotALaw": "makes no law: it has no uav_id, control_period_s, control, vehicle, neighbours, offset, share",
    "pd_consensus:PdConsensus": 'has no onboard half (reference, track, hold), and [control] tracking is "onboard"',
    "a b": "must be paper or linear, MODULE:CLASS",
    "gone.py:Law": "no file gone.py",
}


@pytest.mark.parametrize("law", list(BROKEN))
def test_a_law_that_cannot_fly_is_bad_input_naming_the_file_and_the_field(law, tmp_path, capsys):
    shutil.copy(TUTORIAL_LAW, tmp_path / "pd_consensus.py")
    (tmp_path / "broken.py").write_text(
        "class Raises:\n    def __init__(self, scenario, index, *, rigid_body=True):\n"
        "        raise RuntimeError('no gains')\n\n\nclass NotALaw:\n"
        "    def __init__(self, scenario, index, *, rigid_body=True):\n        pass\n"
    )
    path = tmp_path / "s.toml"
    path.write_text(PAPER.read_text().replace('mode = "torque"', f'mode = "torque"\nlaw = "{law}"'))
    code = cli.main(["sim", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and err.count("\n") == 1, err
    assert f"corral sim: error: argument SCENARIO: {path}: $.control.law: " in err and BROKEN[law] in err, err


def test_the_linear_law_lands_on_its_predicted_point():
    """The linear law's consensus is omega^T beta_d(0), beta_d(0) the paper's reference
    point in beta (both laws start from one reference); on the ideal plant with the
    governor off (which would scale the references, moving the point) it lands there."""
    scenario = _with_law(PAPER, "linear", governor="off")
    point = predicted_consensus_beta(scenario)
    assert point != predicted_consensus_beta(load(PAPER))  # (the average in beta, not in p-bar)
    s = run(scenario, plant="ideal")
    assert s.violations == 0 and s.time_to_consensus_s is not None
    assert math.dist(s.final_consensus_beta_m, point) < 1e-3  # (measured 0.000 m)


@pytest.mark.parametrize("scenario", ["linear", "tutorial"])
def test_w_msr_keeps_the_normals_inside_their_initial_range(scenario):
    """resilient-7-adversary (f = 1, UAV 7 lying) flown by the linear law and by the
    tutorial's (its consensus is corral.laws.base.Law.consensus: W-MSR's, the framework's)."""
    if scenario == "linear":
        flown = _with_law(RESILIENT_ADVERSARY, "linear")
    else:
        flown = load(EXAMPLES / "laws" / "pd-resilient-7-adversary.toml")
    s = run(flown, plant="mujoco")
    n = s.resilience
    assert n.normal_ids == [1, 2, 3, 4, 5, 6] and n.final_spread_m < 0.05
    assert n.inside_initial_range == [True, True, True], n.initial_range_margin_m
    assert s.violations == 0 and not s.flight_failed
    assert s.uav["1"].trimmed_from["7"] > 0  # the liar is heard, and left out


def test_every_example_flies_with_exit_0(capsys):
    examples = sorted(EXAMPLES.rglob("*.toml"))
    assert len(examples) >= 2
    for path in examples:
        assert cli.main(["sim", str(path), "--quiet"]) == 0, (path, capsys.readouterr().err)


FAILING = """\
import math

import msgspec
from pd_consensus import PdConsensus


class Raises(PdConsensus):
    def command(self, state, shares):
        if self.uav_id == 2 and state.t_s >= 2.0:
            raise ZeroDivisionError("deliberately")
        return super().command(state, shares)


class NotFinite(PdConsensus):
    def command(self, state, shares):
        command = super().command(state, shares)
        failing = self.uav_id == 2 and state.t_s >= 2.0
        return msgspec.structs.replace(command, thrust_n=math.nan) if failing else command


class BadShare(PdConsensus):
    def share(self, state):
        share = super().share(state)
        failing = self.uav_id == 2 and state.t_s >= 2.0
        return msgspec.structs.replace(share, pbar=(math.inf, 0.0, 0.0)) if failing else share
"""
WHAT = {
    "Raises": "in command(): ZeroDivisionError: deliberately",
    "NotFinite": "its command (AttitudeCommand) is refused by the wire (non-finite)",
    "BadShare": "in share(): its share is refused by the wire (non-finite)",
}


@pytest.mark.parametrize("kind", list(WHAT))
def test_a_law_that_fails_in_flight_is_counted_named_and_held_while_the_others_fly_on(kind, tmp_path):
    """UAV 2's law fails from 2 s on: each of its ticks is a LawFault, flown on the failsafe
    (holding the point where it failed); the verdict names it and the flight fails (exit 3
    in corral sim); the other UAVs' laws never fail and they fly on to agree."""
    shutil.copy(TUTORIAL_LAW, tmp_path / "pd_consensus.py")
    (tmp_path / "failing.py").write_text(FAILING)
    text = TUTORIAL.read_text().replace("pd_consensus:PdConsensus", f"failing:{kind}")
    scenario = decode(text, source="failing.toml", base_dir=tmp_path)
    s = run(scenario, plant="mujoco", duration_s=8.0)
    at_fault = run(scenario, plant="mujoco", duration_s=2.0)  # (the same floats up to the first failure)
    two = s.uav["2"]
    assert two.law_faults == 600 and two.law_fault == f"from 2.00 s: {WHAT[kind]}"
    assert s.flight_failed and f"UAV 2's law failed 600 ticks from 2.00 s: {WHAT[kind]}" in s.verdict
    held = math.dist(two.final_position_m, at_fault.uav["2"].final_position_m)
    assert held < 0.3, held  # (the failsafe holds where its commands stopped; it was moving at 2 s)
    others = [u for uid, u in s.uav.items() if uid != "2"]
    assert all(u.law_faults is msgspec.UNSET for u in others)
    betas = [u.final_beta_m for u in others]
    assert max(math.dist(a, b) for a in betas for b in betas) < 0.6  # (they agree among themselves, near 2)
    assert s.violations == 0


def _row(law: str, failed: bool = False, **kw) -> Row:
    base = dict(
        scenario="s", law=law, failed=failed, verdict="", violations=0, flips=0, contacts=0,
        time_to_consensus_s=5.0, min_margin_m=0.5, peak_thrust_fraction=0.5, saturated_s=0.0,
        law_faults=0, failsafe_s=0.0, long_enough=True,
    )  # fmt: skip
    return Row(**(base | kw))


def test_the_comparisons_table_and_verdict_say_which_law_failed_and_how():
    rows = [_row("paper"), _row("paper"), _row("linear", True, violations=12, min_margin_m=-0.2), _row("linear")]
    assert failed_laws(rows) == ["linear"]
    line = verdict(rows)
    assert line == "compare: FAILED: paper failed none of 2; linear failed 1 of 2 scenarios (beta left the box in 1)"
    lines = table(rows).splitlines()
    assert lines[0].split()[:3] == ["law", "flown", "failed"]
    assert lines[2].split()[:6] == ["linear", "2", "1", "1", "12", "0"] and "-0.200" in lines[2]
    assert verdict([_row("paper")]) == "compare: ok: paper failed none of 1"


def test_compare_flies_each_law_on_each_scenario(tmp_path, capsys):
    figure = tmp_path / "margins.png"
    argv = ["compare", str(PAPER), str(TUTORIAL), "--law", "paper", "--law", "linear"]
    code = cli.main(
        [*argv, "--law", str(TUTORIAL_LAW) + ":PdConsensus", "--jobs", "1", "--json", "--plot", str(figure)]
    )
    out, err = capsys.readouterr()
    rows = json.loads(out)
    assert code == 0, err
    assert [(r["scenario"], r["law"].rpartition("/")[2]) for r in rows] == [
        (name, law)
        for name in ("paper-sim", "pd-consensus")
        for law in ("paper", "linear", "pd_consensus.py:PdConsensus")
    ]
    assert all(not r["failed"] and r["error"] is None and r["time_to_consensus_s"] for r in rows), rows
    assert err.splitlines()[-1] == (
        "compare: ok: paper failed none of 2; linear failed none of 2; pd_consensus.py:PdConsensus failed none of 2"
    )
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_exits_3_when_a_law_fails(tmp_path, capsys):
    shutil.copy(TUTORIAL_LAW, tmp_path / "pd_consensus.py")
    (tmp_path / "failing.py").write_text(FAILING)
    code = cli.main(
        ["compare", str(TUTORIAL), "--law", "paper", "--law", str(tmp_path / "failing.py") + ":Raises", "--jobs", "1"]
    )
    out = capsys.readouterr().out  # (the table, then the verdict)
    assert code == EXIT_FLIGHT_FAILED
    assert (
        out.splitlines()[-1]
        == "compare: FAILED: paper failed none of 1; failing.py:Raises failed 1 of 1 scenarios (the law failed in 1)"
    )


LAWS_FLOWN = {  # a scenario per law: the linear law on paper-sim, the tutorial's on its own
    "linear": None,
    "tutorial": TUTORIAL,
}


def _scenario_of(kind: str, tmp_path: Path) -> Path:
    if kind == "tutorial":
        return TUTORIAL
    path = tmp_path / "paper-linear.toml"
    path.write_text(PAPER.read_text().replace('mode = "torque"', 'mode = "torque"\nlaw = "linear"'))
    return path


@pytest.mark.process
@pytest.mark.parametrize("kind", list(LAWS_FLOWN))
def test_lockstep_up_flies_a_law_bit_for_bit_as_sim(kind, up_factory, tmp_path):
    path = _scenario_of(kind, tmp_path)
    up = up_factory("--clock", "lockstep", "--duration", "10", scenario=path)
    code, err = up.finish()
    assert code == 0, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(path), plant="mujoco", duration_s=10.0)
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m)  # one machine: bit for bit
    assert distributed["violations"] == 0


@pytest.mark.process
@pytest.mark.parametrize("kind", list(LAWS_FLOWN))
def test_realtime_up_flies_a_law_with_50_ms_on_every_agents_link(kind, up_factory, tmp_path):
    path = _scenario_of(kind, tmp_path)
    delays = [f for uid in load(path).ids for f in ("--link-delay-ms", f"agent/{uid}=50")]
    up = up_factory("--clock", "realtime", "--duration", "20", *delays, scenario=path)
    code, err = up.finish()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["violations"] == 0 and not s["flight_failed"], s["verdict"]
    assert s["time_to_consensus_s"] is not None, s["verdict"]


def _tutorial_commands() -> list[str]:
    """The commands of docs/laws.md's "Fly it", as written."""
    text = (ROOT / "docs" / "laws.md").read_text()
    block = text.split("## Fly it\n", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


@pytest.mark.process
def test_the_tutorials_commands_run_as_written(tmp_path):
    """Each command of the tutorial, in a copy of examples/ and topologies/ (the runs' dirs
    go there, not into the checkout), ends with exit 0."""
    import shlex
    import subprocess
    import sys

    for folder in ("examples", "topologies"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    commands = _tutorial_commands()
    assert [c.split()[1] for c in commands] == ["check", "sim", "up", "up", "compare"]
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "corral"
        done = subprocess.run(
            [sys.executable, "-m", "corral", *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, (command, done.stderr[-3000:])
        shown = (done.stderr + done.stdout).strip()  # (as a terminal shows them: the result last)
        last = shown.splitlines()[-1] if shown else ""
        assert "FAILED" not in last, (command, last)


def test_a_law_fault_is_a_command_the_wire_takes_and_the_bridges_show():
    from corral.messages import LAW_FAULT_REASON_MAX, LawFault
    from corral.telemetry import Telemetry
    from corral.validate import IMPLAUSIBLE, check_command, limits_of

    scenario = load(PAPER)
    limits = limits_of(scenario)
    assert check_command(LawFault(5, "ZeroDivisionError: deliberately"), limits) is None
    assert check_command(LawFault(5, "x" * (LAW_FAULT_REASON_MAX + 1)), limits) == IMPLAUSIBLE
    assert check_command(LawFault(-1, "x"), limits) == IMPLAUSIBLE
    value = Telemetry(scenario).command(1, LawFault(5, "boom"))
    assert value == {"tick": 5, "mode": "law_fault", "reason": "boom"}


@pytest.mark.process
def test_compare_with_a_link_delay_flies_each_law_as_a_realtime_up(tmp_path):
    import subprocess
    import sys

    argv = [sys.executable, "-m", "corral", "compare", str(PAPER), "--law", "paper", "--law", "linear"]
    argv += ["--link-delay-ms", "50", "--duration", "12", "--json", "--quiet"]
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = json.loads(done.stdout)
    assert [r["law"] for r in rows] == ["paper", "linear"]
    assert all(r["error"] is None and not r["failed"] and r["time_to_consensus_s"] for r in rows), rows


def test_compare_gives_a_random_scenario_the_link_faults_and_the_duration_a_file_gets():
    from corral.commands import cli
    from corral.commands.compare import _flights

    argv = ["compare", str(PAPER), "--random", "2", "--law", "paper", "--law", "linear"]
    args = cli.parser().parse_args([*argv, "--link-delay-ms", "20", "--link-loss", "0.1", "--duration", "3"])
    flights = _flights(args)
    assert [f.name for f in flights] == ["paper-sim"] * 2 + ["random-1"] * 2 + ["random-2"] * 2
    assert all(f.link == {"link-delay-ms": 20.0, "link-loss": 0.1} and f.duration_s == 3.0 for f in flights), flights
    plain = _flights(cli.parser().parse_args(argv))  # (no flags: lockstep, each random one its own length)
    assert all(not f.link for f in plain) and all(f.duration_s for f in plain if f.name != "paper-sim")


@pytest.mark.process
def test_a_failing_law_in_lockstep_up_is_held_as_in_sim_and_nothing_waits_for_it(up_factory, tmp_path):
    """The LawFault answers the tick at once: the lockstep plant does not wait out its
    give-up time for a command that is not coming, and the run is sim's, bit for bit."""
    shutil.copy(TUTORIAL_LAW, tmp_path / "pd_consensus.py")
    (tmp_path / "failing.py").write_text(FAILING)
    path = tmp_path / "failing.toml"
    path.write_text(TUTORIAL.read_text().replace("pd_consensus:PdConsensus", "failing:Raises"))
    up = up_factory("--clock", "lockstep", "--duration", "6", scenario=path)
    code, err = up.finish(timeout_s=60.0)
    assert code == EXIT_FLIGHT_FAILED, err
    distributed = json.loads(up.summary.read_text())
    local = run(load(path), plant="mujoco", duration_s=6.0)
    assert distributed["uav"]["2"]["law_faults"] == local.uav["2"].law_faults == 400
    assert "UAV 2's law failed 400 ticks from 2.00 s: in command(): ZeroDivisionError" in distributed["verdict"]
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m)


def test_a_package_offers_a_law_by_name_in_the_entry_point_group(tmp_path, monkeypatch):
    """An installed distribution's entry point ``corral.laws`` (a dist-info folder on
    sys.path, as pip makes one) names a law a scenario can fly by that name."""
    import sys

    from corral.laws import load as law_load

    shutil.copy(TUTORIAL_LAW, tmp_path / "tutorial_laws.py")
    info = tmp_path / "tutorial_laws-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: tutorial-laws\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[corral.laws]\npd = tutorial_laws:PdConsensus\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(law_load, "_FOUND", {})
    text = TUTORIAL.read_text().replace('law = "pd_consensus:PdConsensus"', 'law = "pd"')
    scenario = decode(text, source="s.toml", base_dir=tmp_path / "elsewhere")
    assert scenario.control.law == "pd"
    law = make_law(scenario, 0)
    assert type(law).__name__ == "PdConsensus" and law.uav_id == scenario.ids[0]
    assert "tutorial_laws" in sys.modules


def _clock(scenario, trackers=None):
    from corral.config import initial_config
    from corral.plant.clock import PlantClock
    from corral.swarm import SwarmView
    from corral.validate import limits_of

    ids = scenario.ids
    return PlantClock(
        ids, SwarmView(ids, initial_config(scenario)), limits=limits_of(scenario), lockstep=True, stale_ticks=1,
        trackers=trackers or {},
    )  # fmt: skip


def test_the_plant_counts_a_tick_s_law_fault_once_and_refuses_a_command_against_it():
    """A re-sent state's answer again is no second failure; a command for a tick its law
    failed (or a law fault for a tick that has a command) conflicts and is dropped."""
    from corral.messages import AttitudeCommand, LawFault
    from corral.validate import CONFLICT

    scenario = load(TUTORIAL)
    clock = _clock(scenario)
    clock.published(0, 0)
    assert clock.on_command(1, LawFault(0, "boom"), 0) is False
    assert clock.on_command(1, LawFault(0, "boom"), 0) is False  # (the re-send's answer)
    assert clock.law_faults[1] == 1 and clock.first_law_fault[1] == (0, "boom")
    clock.on_command(1, AttitudeCommand(0, 0.3, 0.0, 0.0, 0.0), 0)
    clock.on_command(2, AttitudeCommand(0, 0.3, 0.0, 0.0, 0.0), 0)
    clock.on_command(2, LawFault(0, "late"), 0)
    assert clock.rejected.by_key == {"uav/1/cmd": {CONFLICT: 1}, "uav/2/cmd": {CONFLICT: 1}}
    assert clock.law_faults == {1: 1, 2: 0, 3: 0, 4: 0}
    assert clock.take(0)[:2] == [None, clock.latest[2]]  # UAV 1 flies the failsafe, UAV 2 its command


def test_a_vehicle_s_own_half_that_raises_or_is_not_finite_flies_the_failsafe_and_is_counted():
    from corral.messages import ReferenceCommand, TorqueCommand
    from corral.plant.clock import failsafe, hold_point

    class Onboard:
        def __init__(self, how):
            self.how = how

        def track(self, state, ref):
            if self.how == "raise":
                raise ValueError("no reference")
            return TorqueCommand(state.tick, math.nan, (0.0, 0.0, 0.0))

        def hold(self):
            pass

    scenario = load(PAPER)
    states = run_states(scenario)
    clock = _clock(scenario, trackers={1: Onboard("raise"), 2: Onboard("nan")})
    ref = ReferenceCommand(0, 0.0, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, (1.0,) * 3, 1.0, (0.0,) * 3, (0.0,) * 3,
                           (0.0,) * 3, 0.0, 0.0)  # fmt: skip
    flown = clock.fly(states[:2] + states[2:], [ref, ref, None, None], 0.26)
    for k in (0, 1):
        assert flown[k] == failsafe(states[k], 0.26, hold_point(states[k].pos_world_m, scenario.box.bounds))
    assert clock.law_faults[1] == clock.law_faults[2] == 1
    assert clock.first_law_fault[1] == (0, "in track(): ValueError: no reference")
    assert clock.first_law_fault[2] == (0, "in track(): non-finite")


def run_states(scenario):
    from corral.plant.ideal import IdealPlant

    return IdealPlant(scenario).states()

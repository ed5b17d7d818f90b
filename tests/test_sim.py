"""``corral sim`` end to end: the paper's figures on both plants, recordings, the CLI."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys

import msgspec
import pytest

from corral.messages import ReferenceCommand, Share, State
from corral.recording import mcap_file
from corral.scenario import load
from corral.sim.runner import run

from conftest import TOPOLOGIES


@pytest.fixture(scope="module")
def paper_sim():
    return load(TOPOLOGIES / "paper-sim.toml")


def _close(a, b):
    return max(abs(x - y) for x, y in zip(a, b))


@pytest.mark.parametrize("plant, spread_m, prediction_m", [("ideal", 0.01, 0.001), ("mujoco", 0.02, 0.01)])
def test_paper_sim_reaches_the_predicted_consensus(paper_sim, plant, spread_m, prediction_m):
    """The paper's law (governor off: its reference shaping moves the point by design; the
    governor's own bound is in tests/test_governor.py)."""
    paper_sim = msgspec.structs.replace(paper_sim, control=msgspec.structs.replace(paper_sim.control, governor="off"))
    s = run(paper_sim, plant=plant, duration_s=20.0)
    assert s.sim_time_s == pytest.approx(20.0)
    assert s.final_spread_m < spread_m
    assert _close(s.final_consensus_beta_m, s.predicted_consensus_beta_m) < prediction_m
    assert s.predicted_consensus_beta_m == pytest.approx([-0.262, -0.262, 3.619], abs=1e-3)
    assert s.violations == 0 and s.min_margin_m > 0.0
    assert s.time_to_consensus_s is not None and s.time_to_consensus_s < 15.0
    assert s.final_yaw_spread_rad < 0.01
    for uav in s.uav.values():
        assert abs(uav.final_yaw_rad) < 0.01  # yaw consensus at omega^T psi_d(0) = 0
        assert uav.missing_shares == 0


def test_leader_graph_gathers_at_the_leaders_reference():
    sc = load(TOPOLOGIES / "paper-sim-leader.toml")
    s = run(sc, plant="ideal", duration_s=20.0)
    assert s.predicted_consensus_beta_m == pytest.approx(
        [3.5 * math.tanh(-0.2), 3.5 * math.tanh(-0.05), 4 / (1 + math.exp(-2.1))]
    )
    assert s.final_spread_m < 0.01 and s.violations == 0
    assert _close(s.final_consensus_beta_m, s.predicted_consensus_beta_m) < 0.001


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_paper_experiment_holds_the_formation_within_the_dead_band(plant):
    sc = load(TOPOLOGIES / "paper-experiment.toml")
    s = run(sc, plant=plant)
    band = sc.control.dead_band_m
    betas = {int(i): u.final_beta_m for i, u in s.uav.items()}
    for e in sc.edge:  # every UAV has one in-neighbour here: |beta_j - beta_i| per axis
        for axis in (0, 1):
            assert abs(betas[e.from_][axis] - betas[e.to][axis]) * e.weight <= band + 0.005, (e, axis, betas)
    for uav in s.uav.values():
        assert uav.final_position_m[2] == pytest.approx(0.4, abs=0.01)  # z-bar_d fixed at 0.4
    assert s.final_spread_m < 2 * band


def test_recording_holds_every_message_and_decodes(tmp_path, paper_sim):
    path = tmp_path / "run.mcap"
    s = run(paper_sim, plant="ideal", duration_s=1.0, record=path, scenario_text="text of the scenario")
    ticks = round(1.0 * paper_sim.clock.control_rate_hz)
    records = list(mcap_file.read(path))
    assert s.recorded_messages == len(records) == 3 * 4 * ticks
    by_kind = {}
    for r in records:
        by_kind.setdefault(r.kind, []).append(r)
        assert r.topic == f"corral/paper-sim/uav/{r.uav_id}/{r.kind}"
    assert {k: len(v) for k, v in by_kind.items()} == {"state": 4 * ticks, "share": 4 * ticks, "cmd": 4 * ticks}
    assert all(isinstance(r.message, State) for r in by_kind["state"])
    assert all(isinstance(r.message, Share) for r in by_kind["share"])
    assert all(isinstance(r.message, ReferenceCommand) for r in by_kind["cmd"])  # (tracking onboard, the default)
    last = max(by_kind["state"], key=lambda r: r.message.tick)
    assert last.message.tick == ticks - 1 and last.log_time_ns == round(last.message.t_s * 1e9)
    assert mcap_file.metadata(path)["scenario"] == "text of the scenario"


@pytest.mark.process
def test_cli_sim_writes_the_summary(tmp_path):
    out = tmp_path / "s.json"
    rec = tmp_path / "r.mcap"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "corral",
            "sim",
            str(TOPOLOGIES / "paper-sim.toml"),
            "--plant",
            "ideal",
            "--duration",
            "2",
            "--summary",
            str(out),
            "--record",
            str(rec),
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    s = json.loads(out.read_text())
    for key in (
        "scenario",
        "runner",
        "plant",
        "clock",
        "n_uav",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "final_spread_m",
        "final_yaw_spread_rad",
        "predicted_consensus_beta_m",
        "final_consensus_beta_m",
        "time_to_consensus_s",
        "min_margin_m",
        "violations",
        "uav",
    ):
        assert key in s, key
    assert (
        s["runner"] == "sim" and s["clock"] == "lockstep" and s["n_uav"] == 4 and s["sim_time_s"] == pytest.approx(2.0)
    )
    assert set(s["uav"]) == {"1", "2", "3", "4"} and len(s["uav"]["1"]["final_position_m"]) == 3
    assert rec.stat().st_size > 0 and "2.0 s simulated" in proc.stdout


def test_sim_is_deterministic(paper_sim, tmp_path):
    """Two flights of one scenario in one process: the whole summary equal (but the wall
    clock's figures and the recording's path) and the recordings equal byte for byte. Exact
    equality holds here, within one run on one machine (across CPUs see test_unchanged.py)."""
    summaries, digests = [], []
    for name in ("a", "b"):
        rec = tmp_path / f"{name}.mcap"
        s = msgspec.to_builtins(run(paper_sim, plant="mujoco", duration_s=1.0, record=rec))
        assert s["recorded_messages"] > 0 and s["final_spread_m"] > 0
        summaries.append({k: v for k, v in s.items() if k not in ("wall_time_s", "real_time_factor", "recording")})
        digests.append(hashlib.sha256(rec.read_bytes()).hexdigest())
    assert summaries[0] == summaries[1]
    assert digests[0] == digests[1]


@pytest.mark.parametrize("path", sorted(TOPOLOGIES.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_flies_on_mujoco_at_its_shipped_rates(path):
    """The attitude loop's stability depends on the rate (docs/theory.md#attitude-gain-bound):
    fly each file as shipped."""
    sc = load(path)
    s = run(sc, plant="mujoco")
    assert s.violations == 0
    limit = 2 * sc.control.dead_band_m if sc.control.dead_band_m > 0 else 0.05
    assert s.final_spread_m < limit, s.final_spread_m


@pytest.mark.process
def test_ctrl_c_on_corral_sim_keeps_the_run_so_far_says_where_it_stopped_and_exits_130(tmp_path):
    """SIGINT mid-flight: the summary and the recording of the run so far are written (the
    MCAP file whole, readable to its end), and the last line says where it was interrupted."""
    import signal

    from procs import wait_for

    record, summary = tmp_path / "run.mcap", tmp_path / "summary.json"
    argv = ["sim", str(TOPOLOGIES / "paper-sim.toml"), "--duration", "600", "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "corral", *argv, "--record", str(record), "--summary", str(summary)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:  # the recording's first chunk on disk: the flight is under way
        wait_for(lambda: record.exists() and record.stat().st_size > 64_000, timeout_s=60.0, what="the recording")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    last = out.strip().splitlines()[-1]  # (stdout: the run's result)
    s = json.loads(summary.read_text())
    assert s["interrupted"] == "SIGINT" and 0 < s["sim_time_s"] < 600
    assert f"{s['sim_time_s']:.1f} s simulated" in last and "interrupted by SIGINT; ok: " in last, last
    states = [r for r in mcap_file.read(record) if r.kind == "state"]
    assert states and max(r.log_time_ns for r in states) / 1e9 >= s["sim_time_s"] - 0.02

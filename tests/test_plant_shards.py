"""A sharded plant (``corral up --plant-shards K``): K plant processes, each flying a contiguous
range of the UAVs, flies lockstep exactly as one plant does (and as ``corral sim``: one
machine, one run, bit for bit), its summary is one; a shard that dies fails the run instead
of hanging it; a shard count the swarm cannot take is refused, naming the flag."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from corral.plant.shards import shard_range
from corral.scenario import load
from corral.sim.runner import run

from conftest import PAPER, TOPOLOGIES, Watcher
from procs import wait_for

TWELVE = TOPOLOGIES / "swarm-12-weighted.toml"


@pytest.mark.parametrize("n_uav", [1, 4, 7, 12, 64, 257])
def test_the_shards_cover_every_uav_once_in_order_and_differ_by_at_most_one(n_uav):
    for shards in sorted({1, 2, 3, n_uav} & set(range(1, n_uav + 1))):
        ranges = [shard_range(n_uav, k, shards) for k in range(shards)]
        assert [i for r in ranges for i in r] == list(range(n_uav))
        assert max(map(len, ranges)) - min(map(len, ranges)) <= 1


@pytest.mark.parametrize(("n_uav", "shard", "shards"), [(4, 0, 0), (4, 0, 5), (4, 4, 4), (4, -1, 2)])
def test_a_shard_the_swarm_cannot_have_is_refused(n_uav, shard, shards):
    with pytest.raises(ValueError, match="shard"):
        shard_range(n_uav, shard, shards)


@pytest.mark.process
@pytest.mark.parametrize(("scenario", "shards", "duration_s"), [(TWELVE, 2, 6.0), (PAPER, 3, 10.0)])
def test_lockstep_with_plant_shards_is_sim_bit_for_bit(up_factory, scenario, shards, duration_s):
    up = up_factory(
        "--clock", "lockstep", "--duration", str(duration_s), "--plant-shards", str(shards), scenario=scenario
    )
    code, err = up.finish()
    assert code == 0, err
    roles = sorted((p["role"], p["id"]) for p in up.info["processes"] if p["role"].startswith("plant"))
    assert roles == [("plant", 0)] + [("plant-shard", k) for k in range(1, shards)]
    distributed = json.loads(up.summary.read_text())
    local = run(load(scenario), plant="mujoco", duration_s=duration_s)
    for uid, uav in local.uav.items():
        mine = distributed["uav"][uid]
        assert mine["final_position_m"] == list(uav.final_position_m)  # one machine, one run: bit for bit
        assert mine["final_beta_m"] == list(uav.final_beta_m) and mine["max_tilt_deg"] == uav.max_tilt_deg
        assert mine["max_thrust_fraction"] == uav.max_thrust_fraction  # (the shard's or the agent's figure)
    for key in ("final_spread_m", "time_to_consensus_s", "min_margin_m", "violations", "flight_failed"):
        assert distributed[key] == getattr(local, key), key
    for k in range(1, shards):  # every shard's counts, each sent a state message a tick
        counts = distributed["processes"][f"plant-shard-{k}"]
        assert counts["malformed"] == 0 and counts["late_ticks"] == 0 and counts["sent"] > duration_s * 100
    assert distributed["processes"]["plant"]["rejected"] == {}


@pytest.mark.process
def test_a_shard_that_dies_fails_the_run_and_nothing_waits_for_it(up_factory):
    up = up_factory("--clock", "lockstep", "--duration", "600", "--plant-shards", "2", scenario=TWELVE)
    watcher = Watcher(up.info["router"], up.info["swarm"], scenario=TWELVE)
    try:
        wait_for(lambda: watcher.tick > 10, what="the first ticks")
    finally:
        watcher.close()
    (shard,) = [p["pid"] for p in up.info["processes"] if p["role"] == "plant-shard"]
    os.kill(shard, signal.SIGKILL)
    code, err = up.finish(timeout_s=60.0)  # (the lead gives up on it after GIVE_UP_S, 10 s)
    assert code == 1, err
    assert f"corral up: failure: plant-shard 1 (pid {shard}) died: killed by signal 9" in err
    assert err.splitlines()[-1].endswith("; 2 process failures (above)"), err  # (the shard, then the lead)
    assert "plant shard 1 sent no states" in (up.run_dir / "plant-0.log").read_text()
    assert json.loads(up.summary.read_text())["sim_time_s"] < 600.0


@pytest.mark.process
@pytest.mark.parametrize(
    ("flags", "why"),
    [
        (["--plant-shards", "5"], "5 shards for 4 UAVs: at most one per UAV"),
        (["--plant-shards", "2", "--clock", "realtime"], "plant shards fly lockstep only"),
        (["--plant-shards", "0"], "must be an integer >= 1, got '0'"),
    ],
)
def test_a_shard_count_corral_up_cannot_fly_is_refused_naming_the_flag(flags, why, tmp_path):
    argv = [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--run-dir", str(tmp_path / "r"), *flags]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "--plant-shards" in done.stderr and why in done.stderr, done.stderr
    assert not (tmp_path / "r").exists()

"""Fuzz a real lockstep ``corral up`` (router, plant, four agents, supervisor): a foreign
client puts 10,000 payloads that no receiver may take (tests/fuzzing.py) on every key —
each UAV's state, share and cmd, config, run, a status key — and as many config/edit and
plant/states queries and liveliness tokens, as fast as it can, while the swarm flies.

No process dies, every query is answered, every payload is counted as rejected by every
receiver of its key (and nothing else is), and the run equals the same run without the
fuzz (``corral sim``, which lockstep ``corral up`` reproduces exactly) to 1e-9: nothing
invalid reached the law or the plant.
"""

from __future__ import annotations

import json

import pytest
from fuzzing import Fuzzer, Payloads

from corral import keys
from corral.scenario import load
from corral.sim.runner import run

from conftest import PAPER, Watcher
from procs import pid_alive, wait_for

PER_KEY = 10_000
DURATION_S = 900.0  # simulated; the fuzz must end before the run does (asserted)


@pytest.mark.slow
def test_fuzz_on_every_key_changes_nothing(up_factory):
    scenario = load(PAPER)
    up = up_factory("--clock", "lockstep", "--duration", str(DURATION_S))
    swarm, router = up.info["swarm"], up.info["router"]
    watch = Watcher(router, swarm)
    fuzzer = None
    try:
        wait_for(lambda: watch.tick > 5, what="states")
        fuzzer = Fuzzer(router, swarm, Payloads(scenario, lambda: watch.tick, seed=1), PER_KEY)
        fuzzer.run()
        wait_for(lambda: fuzzer.replies["config/edit"] == PER_KEY, timeout_s=120.0, what="every edit answered")
        wait_for(lambda: fuzzer.replies["plant/states"] == PER_KEY, timeout_s=120.0, what="every states query")
        last_fuzzed_tick = watch.tick
        assert all(pid_alive(pid) for pid in up.pids())
        code, err = up.finish(timeout_s=600.0)
    finally:
        if fuzzer is not None:
            fuzzer.close()
        watch.close()
    assert code == 0, err
    s = json.loads(up.summary.read_text())
    assert s["failures"] == []
    assert last_fuzzed_tick < round(DURATION_S / scenario.control_period_s), "the run ended before the fuzz did"

    rejected = s["rejected"]

    def count(key: str) -> int:
        return sum(rejected.get(key, {}).values())

    hearers = {uid: sum(1 for e in scenario.edge if e.from_ == uid) for uid in scenario.ids}
    for uid in scenario.ids:  # each payload dropped once by each receiver of its key
        assert count(keys.uav(uid, "state")) == PER_KEY, (uid, rejected.get(keys.uav(uid, "state")))
        assert count(keys.uav(uid, "share")) == PER_KEY * hearers[uid], (uid, rejected.get(keys.uav(uid, "share")))
        assert count(keys.uav(uid, "cmd")) == PER_KEY, (uid, rejected.get(keys.uav(uid, "cmd")))
    assert count(keys.CONFIG) == PER_KEY * (1 + len(scenario.ids))  # the plant and every agent
    assert count(keys.relative(swarm, keys.run_control(swarm))) == PER_KEY  # the plant
    assert count(keys.relative(swarm, keys.edit(swarm))) > 0  # the malformed ones (the rest are refused)

    undisturbed = run(scenario, plant="mujoco", duration_s=DURATION_S)
    for uid, uav in undisturbed.uav.items():
        got = s["uav"][uid]["final_position_m"]
        assert max(abs(a - b) for a, b in zip(got, uav.final_position_m)) <= 1e-9, uid
    assert s["violations"] == 0

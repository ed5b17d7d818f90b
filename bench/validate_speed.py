"""Benchmark: what validation costs per message, next to what decoding it costs.

The messages are those of a real run (paper-sim on the ideal plant, 300 ticks: its states,
shares and torque commands, and paper-experiment's attitude commands). For each kind, the
median over ``--repeats`` of the time per message of
- decoding it (``corral.codec.decoder``: msgpack bytes -> Struct), and
- validating it (``corral.validate``: the value checks, and for states, shares and commands
  the tick gate the protocols run after them).
Prints one JSON line per kind, then a table::

    python bench/validate_speed.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import msgspec

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.table import print_table  # noqa: E402
from corral import validate as v  # noqa: E402
from corral.agents.controller import from_scenario  # noqa: E402
from corral.codec import decoder, encode  # noqa: E402
from corral.messages import Command, Share, State  # noqa: E402
from corral.plant.ideal import IdealPlant  # noqa: E402
from corral.scenario import load  # noqa: E402


def flown(path: str, n_ticks: int) -> tuple[list, list, list]:
    scenario = load(ROOT / path)
    plant = IdealPlant(scenario)
    controllers = [from_scenario(scenario, k, rigid_body=False) for k in range(len(scenario.uav))]
    states, shares, commands = [], [], []
    for _ in range(n_ticks):
        now = plant.states()
        sh = {i: c.share(s) for i, c, s in zip(scenario.ids, controllers, now)}
        for k, (c, s) in enumerate(zip(controllers, now)):
            command = c.command(s, sh)
            plant.apply(k, command)
            commands.append(command)
        states.extend(now)
        shares.extend(sh.values())
        plant.step()
    return states, shares, commands


def per_message_us(fn, items: list, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for x in items:
            fn(x)
        times.append((time.perf_counter() - t0) / len(items) * 1e6)
    return statistics.median(times)


def _agent_tracking(scenario):
    """The commands timed are the agent's own loops' (tracking on the agent), as before the
    default became tracking onboard: a torque or attitude command's check, not its refusal."""
    return msgspec.structs.replace(scenario, control=msgspec.structs.replace(scenario.control, tracking="agent"))


def main(repeats: int) -> list[dict]:
    sim = _agent_tracking(load(ROOT / "topologies/paper-sim.toml"))
    exp = _agent_tracking(load(ROOT / "topologies/paper-experiment.toml"))
    limits, exp_limits = v.limits_of(sim), v.limits_of(exp)
    states, shares, commands = flown("topologies/paper-sim.toml", 300)
    _, _, attitude = flown("topologies/paper-experiment.toml", 300)

    def gated(check, limits):
        def run(x):
            if check(x, limits) is None:
                gate.admit(x.tick, x.tick - 10, x.tick + 2)

        gate = v.TickGate()
        return run

    kinds = [
        ("state", State, states, gated(v.check_state, limits)),
        ("share", Share, shares, gated(v.check_share, limits)),
        ("torque command", Command, commands, gated(v.check_command, limits)),
        ("attitude command", Command, attitude, gated(v.check_command, exp_limits)),
    ]
    rows = []
    for name, kind, items, validate in kinds:
        payloads = [encode(x) for x in items]
        decode = decoder(kind)
        row = {
            "message": name,
            "n": len(items),
            "decode_us": round(per_message_us(decode, payloads, repeats), 3),
            "validate_us": round(per_message_us(validate, items, repeats), 3),
        }
        row["validate_over_decode"] = round(row["validate_us"] / row["decode_us"], 2)
        print(json.dumps(row), flush=True)
        rows.append(row)
    print_table(
        "per message (median of repeats)",
        rows,
        "message | n:d | decode us=decode_us:.2f | validate us=validate_us:.2f | ratio=validate_over_decode:.2f",
    )
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    main(parser.parse_args().repeats)

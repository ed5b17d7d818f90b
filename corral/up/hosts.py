"""A swarm over several hosts: what each host runs (``corral compose SCENARIO --hosts A,B,...``).

Host k of K (its address ``A_k``) runs its own router, listening on ``tcp/A_k:PORT`` and linked
to the routers of the hosts before it (a full mesh: Zenoh routes between them, no relay of
corral's), the plant shard k of K (:func:`corral.plant.shards.shard_range`: a contiguous range
of the UAVs; shard 0, the lead, keeps the clock and the metrics and writes the run's
``plant.json``) and the agents of that shard's UAVs, every one a client of its host's router
only. Lockstep, as plant shards fly. The agents wait ``AGENT_PATIENCE_S`` for a plant (hundreds
of them take a minute to come up, and the hosts start when their operators start them); the
lead waits for every agent and shard as long as they keep coming up
(:mod:`corral.plant.process`). docs/machines.md shows it for four hosts.

:func:`host_commands` is every host's command lines (after ``corral``), which
``tests/test_multihost.py`` flies over four network namespaces; :func:`host_script` one host's
as a bash script that starts them in order and ends with its plant shard. Pure: no I/O.
"""

from __future__ import annotations

import shlex
from typing import NamedTuple

from corral.plant.shards import shard_range
from corral.scenario import Scenario

ROUTER_PORT = 7447
AGENT_PATIENCE_S = 600.0  # an agent's --plant-silence-s: how long it waits for the plant to come


class Host(NamedTuple):
    """One host's part: its address, its UAV ids and its command lines (after ``corral``) by
    name: ``router``, ``agent-<i>`` for each of its UAVs, ``plant`` (its shard) last."""

    index: int
    address: str
    uav_ids: tuple[int, ...]
    commands: dict[str, list[str]]


def host_commands(
    scenario: Scenario,
    scenario_file: str,
    addresses: list[str],
    *,
    swarm: str,
    duration_s: float,
    runs_dir: str,
    port: int = ROUTER_PORT,
) -> list[Host]:
    """Every host's part, host k at ``addresses[k]`` (see the module docstring)."""
    if not addresses:
        raise ValueError("at least one host")
    if len(set(addresses)) != len(addresses):
        raise ValueError("each host once")
    if len(addresses) > len(scenario.uav):
        raise ValueError(f"{len(addresses)} hosts for {len(scenario.uav)} UAVs: at most one host a UAV")
    k_hosts, ids = len(addresses), scenario.ids
    routers = [f"tcp/{a}:{port}" for a in addresses]
    out = []
    for k, own in enumerate(routers):
        mesh = [w for before in routers[:k] for w in ("--connect", before)]
        commands = {"router": ["router", "--listen", own, *mesh, "--id", str(k), "--swarm", swarm]}
        net = ["--swarm", swarm, "--connect", own, "--mode", "client", "--clock", "lockstep"]
        mine = tuple(ids[i] for i in shard_range(len(ids), k, k_hosts))
        for uid in mine:
            commands[f"agent-{uid}"] = ["agent", scenario_file, "--id", str(uid), *net]
            commands[f"agent-{uid}"] += ["--plant-silence-s", repr(AGENT_PATIENCE_S)]
        summary = f"{runs_dir}/plant.json" if k == 0 else f"{runs_dir}/plant-shard-{k}.json"
        shard = ["--shard", str(k), "--shards", str(k_hosts)] if k_hosts > 1 else []
        commands["plant"] = [
            *["plant", scenario_file, *net, *shard],
            *["--duration", repr(float(duration_s)), "--summary-out", summary],
        ]
        out.append(Host(k, addresses[k], mine, commands))
    return out


def host_script(host: Host, k_hosts: int, *, made_by: str, port: int = ROUTER_PORT) -> str:
    """Host ``host``'s part as a bash script: its router, until its port takes connections;
    its agents; its plant shard in the foreground; then it waits for its agents (they leave
    on the lead's end) and ends its router, with the shard's exit status. ``$CORRAL`` is the
    command (default ``corral``; ``python -m corral`` works too)."""
    lead = "the lead: it flies once every host's agents and shard are up" if host.index == 0 else "a shard"
    first, last = host.uav_ids[0], host.uav_ids[-1]

    def line(argv: list[str]) -> str:
        return "$corral " + " ".join(shlex.quote(w) for w in argv)

    agents = [name for name in host.commands if name.startswith("agent-")]
    text = [
        "#!/usr/bin/env bash",
        f"# corral: host {host.index} of {k_hosts} ({host.address}): its router, plant shard {host.index} ({lead})",
        f"# and the agents of UAVs {first} to {last}. Written by `{made_by}`:",
        "# run it on that host, every host its own (docs/machines.md); generate it again rather than edit it.",
        "set -u",
        "corral=${CORRAL:-corral}",
        "trap 'kill $(jobs -p) 2>/dev/null' EXIT  # (its router, and agents still waiting)",
        "trap 'exit 130' INT",
        "trap 'exit 143' TERM",
        line(host.commands["router"]) + " &",
        f"until (exec 3<>/dev/tcp/{host.address}/{port}) 2>/dev/null; do sleep 0.2; done  # its router listens",
        "agents=()",
    ]
    for name in agents:
        text += [line(host.commands[name]) + " &", "agents+=($!)"]
    text += [line(host.commands["plant"]), "code=$?", 'wait "${agents[@]}"', "exit $code"]
    return "\n".join(text) + "\n"

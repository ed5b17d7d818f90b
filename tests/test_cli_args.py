"""Every ``corral`` subcommand refuses a bad argument with one line naming it and exit 2.

A table of bad invocations (most run in-process through :func:`corral.commands.cli.main`, some
as real ``python -m corral`` processes), the pure validators of :mod:`corral.flags.args` on
good and bad values, the entry point's last-resort guard (exit 1, or 130 on Ctrl-C) and
the dashboard's warning when it binds anything but loopback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import msgspec
import pytest

from corral.commands import check as check_command
from corral.commands import cli
from corral.dashboard.exposure import exposure_warning, is_loopback
from corral.exit_codes import EXIT_BAD_INPUT
from corral.flags import args as valid
from corral.net.session import free_port
from corral.up import run_lock

from conftest import ROOT, TOPOLOGIES

SCENARIO = str(TOPOLOGIES / "paper-sim.toml")
TIMEOUT_S = 60.0
EDIT_TIMEOUT_S = 30.0  # corral edit may wait 5 s for a supervisor that does not answer


class Places(dict):
    """The paths a row's ``{name}`` stands for, each made when a row first names it (so that
    a row of the unit tier binds no socket: only ``{dead_run}`` needs a free port)."""

    def __init__(self, tmp_path: Path) -> None:
        super().__init__(sc=SCENARIO, tmp=str(tmp_path), missing=str(tmp_path / "missing.toml"))
        self.tmp_path = tmp_path
        self.locks: list[run_lock.RunLock] = []  # held until the row ends

    def __missing__(self, name: str) -> str:
        tmp = self.tmp_path
        path = tmp / name.replace("_", "-")
        if name == "file":
            path.write_text("not a directory")
        elif name == "bad":
            path = tmp / "bad.toml"
            path.write_text('name = "x"\nnot toml [[[\n')
        elif name == "three":  # three mistakes, one per section: each named, UAVs by id
            path = tmp / "three.toml"
            path.write_text(THREE_MISTAKES)
        elif name == "fake_mcap":
            path = tmp / "fake.mcap"
            path.write_bytes(valid.MCAP_MAGIC)
        elif name == "dead_run":  # a run whose router is gone: nothing listens on its port
            path.mkdir()
            (path / "run.json").write_text(json.dumps({"router": f"tcp/127.0.0.1:{free_port()}", "swarm": "gone"}))
        elif name == "some_run":  # a run's dir naming its scenario (nothing is asked of its router)
            path.mkdir()
            run = {"router": "tcp/127.0.0.1:9", "swarm": "x", "scenario": SCENARIO}
            (path / "run.json").write_text(json.dumps(run))
        elif name == "live_run":  # a run dir a live corral up holds (this process, through its lock)
            self.locks.append(run_lock.take(path, wait_s=0.0))
        elif name == "pem":  # a CA certificate (only its being a file is looked at before connecting)
            path = tmp / "ca.pem"
            path.write_text("-----BEGIN CERTIFICATE-----\n")
        elif name == "agent_1":  # agent 1's credential file, as corral credentials writes it
            path = tmp / "agent-1.json"
            path.write_text(json.dumps({"user": "agent-1", "password": "0123abcd"}))
        elif name == "not_json":
            path.mkdir()
            (path / "run.json").write_text("{ half")
        else:
            raise KeyError(name)
        self[name] = str(path)
        return self[name]


@pytest.fixture
def places(tmp_path: Path):
    made = Places(tmp_path)
    yield made
    for lock in made.locks:
        lock.release()


IN, SUB = "in-process", "subprocess"
THREE_MISTAKES = (
    'name = "three"\n[gains]\nk1 = 0.0\n[box]\nz = [0.0, 4.0]\n'
    "[[uav]]\nid = 1\nposition = [0.0, 0.0, 1.0]\n[[uav]]\nid = 3\nposition = [1.0, 0.0, 4.5]\n"
    "[[edge]]\nfrom = 1\nto = 3\n[[edge]]\nfrom = 3\nto = 7\n"
)
THREE_FIELDS = ("$.gains.k1: must be > 0", "$.uav[id=3].position: initial beta_z", "$.edge[1].to: unknown UAV id 7")
BAD = [  # (how, argv, the argument's name the error line must carry)
    # a flag the subcommand does not have, or an abbreviated one: named, with the subcommand
    (IN, "sim {sc} --durration 5", "--durration 5"),
    (SUB, "up {sc} --headles --duration 1", "--headles"),
    (IN, "check {sc} --js", "--js"),
    # edit: a UAV id the run's scenario does not have, before anything is sent
    (IN, "edit --run-dir {some_run} add-edge 1 7", "TO"),
    (IN, "edit --run-dir {some_run} remove-edge 9 1", "FROM"),
    (IN, "edit --run-dir {some_run} offset 5 --none", "ID"),
    # sim: durations, paths, choices
    (SUB, "sim {sc} --duration nan", "--duration"),
    (IN, "sim {sc} --duration -5", "--duration"),
    (IN, "sim {sc} --duration inf", "--duration"),
    (IN, "sim {sc} --duration 0", "--duration"),
    (IN, "sim {sc} --duration soon", "--duration"),
    (IN, "sim {missing}", "SCENARIO"),
    (IN, "sim {bad}", "SCENARIO"),
    (IN, "sim {sc} --summary {file}/summary.json", "--summary"),
    (IN, "sim {sc} --record {tmp}", "--record"),
    (IN, "sim {sc} --plant bogus", "--plant"),
    # check: a scenario that does not exist or does not load (also with --json)
    (SUB, "check {missing}", "SCENARIO"),
    (IN, "check {bad} --json", "SCENARIO"),
    # a file with three mistakes: one line saying how many, then one per mistake (every command that loads one)
    (IN, "check {three}", "SCENARIO", THREE_FIELDS),
    (IN, "sim {three}", "SCENARIO", THREE_FIELDS),
    (SUB, "up {three} --headless --duration 1", "SCENARIO", THREE_FIELDS),
    (IN, "check {sc} --link-delay-ms -5", "--link-delay-ms"),
    (IN, "check {sc} --link-delay-ms agent/3=5", "--link-delay-ms"),  # a delay on every link, not a target's
    # plot: a recording that is not MCAP, an output folder that cannot be made
    (IN, "plot {sc}", "RECORDING.mcap"),
    (IN, "plot {tmp}/missing.mcap", "RECORDING.mcap"),
    (IN, "plot {fake_mcap} --out {file}", "--out"),
    (IN, "plot {fake_mcap} --out {file}/plots", "--out"),
    # router: endpoints and swarm ids
    (SUB, "router --listen foo", "--listen"),
    (IN, "router --listen tcp/127.0.0.1:70000", "--listen"),
    (IN, "router --listen http/127.0.0.1:7447", "--listen"),
    (IN, "router --swarm a/b", "--swarm"),
    # up: durations, ports, hosts, endpoints, swarm ids, run dirs, scenarios
    (IN, "up {sc} --duration -1", "--duration"),
    (IN, "up {sc} --dashboard-port 0", "--dashboard-port"),
    (IN, "up {sc} --dashboard-port 65536", "--dashboard-port"),
    (IN, "up {sc} --dashboard-port 80.5", "--dashboard-port"),
    (IN, ["up", "{sc}", "--dashboard-host", "bad host"], "--dashboard-host"),
    (IN, "up {sc} --dashboard-host http://example.com", "--dashboard-host"),
    (IN, "up {sc} --router 127.0.0.1:7447", "--router"),
    (IN, ["up", "{sc}", "--swarm", ""], "--swarm"),
    (IN, "up {sc} --swarm x$y", "--swarm"),
    (IN, "up {sc} --run-dir {file}", "--run-dir"),
    (IN, "up {sc} --headless --run-dir {live_run}", "--run-dir"),  # another corral up's: refused before it writes
    (SUB, "up {sc} --headless --run-dir {live_run} --secure", "--run-dir"),
    (IN, "up {sc} --summary {tmp}", "--summary"),
    (SUB, "up {missing} --headless", "SCENARIO"),
    # dashboard
    (IN, "dashboard {sc} --swarm x --port -1", "--port"),
    (IN, ["dashboard", "{sc}", "--swarm", "x", "--host", ""], "--host"),
    (IN, "dashboard {sc} --swarm x --host 999.1.1.1", "--host"),
    (IN, "dashboard {sc} --swarm x --draw-hz nan", "--draw-hz"),
    (IN, "dashboard {sc} --swarm a#b", "--swarm"),
    (IN, "dashboard {bad} --swarm x", "SCENARIO"),
    # agent: ids (negative, not an integer, not in the scenario), endpoints, files
    (SUB, "agent {sc} --id 9 --swarm x", "--id"),
    (IN, "agent {sc} --id -1 --swarm x", "--id"),
    (IN, "agent {sc} --id one --swarm x", "--id"),
    (IN, "agent {sc} --id 1", "--swarm"),
    (IN, "agent {sc} --id 1 --swarm x --connect tcp/127.0.0.1:0", "--connect"),
    (IN, "agent {sc} --id 1 --swarm x --listen tls/[::1:7447", "--listen"),
    (IN, "agent {sc} --id 1 --swarm x --mode router", "--mode"),
    (IN, "agent {sc} --id 1 --swarm x --zenoh-config {missing}", "--zenoh-config"),
    (IN, "agent {sc} --id 1 --swarm x --counts-out {tmp}", "--counts-out"),
    # plant
    (IN, "plant {sc} --swarm x --duration nan", "--duration"),
    (IN, "plant {sc} --swarm x --summary-out {file}/plant.json", "--summary-out"),
    (IN, "plant {sc} --swarm a?b", "--swarm"),
    (IN, "plant {missing} --swarm x", "SCENARIO"),
    # record
    (IN, "record {sc} --swarm x --out {file}/r.mcap", "--out"),
    (IN, "record {sc} --swarm x --out {tmp}/r.mcap --connect udp/:7447", "--connect"),
    (IN, "record {missing} --swarm x --out {tmp}/r.mcap", "SCENARIO"),
    # edit: run dirs without a run or without a swarm, ids, weights, offsets, transitions
    (SUB, "edit --run-dir {tmp} pause", "--run-dir"),
    (SUB, "edit --run-dir {dead_run} pause", "--run-dir"),
    (IN, "edit --run-dir {tmp}/nope pause", "--run-dir"),
    (IN, "edit --run-dir {not_json} resume", "--run-dir"),
    (IN, "edit --run-dir {tmp} add-edge 1 -2", "TO"),
    (IN, "edit --run-dir {tmp} remove-edge x 2", "FROM"),
    (IN, "edit --run-dir {tmp} add-edge 1 2 --weight 0", "--weight"),
    (IN, "edit --run-dir {tmp} set-weight 1 2 nan", "W"),
    (IN, "edit --run-dir {tmp} offset -3 --none", "ID"),
    (IN, "edit --run-dir {tmp} offset 1 --constant 0 inf 0", "--constant"),
    (IN, "edit --run-dir {tmp} offset 1 --circle -1 0 0", "--circle"),
    (IN, "edit --run-dir {tmp} offset 1 --none --transition -2", "--transition"),
    (IN, "edit --run-dir {tmp} reset --transition nan", "--transition"),
    (IN, "edit --run-dir {tmp} frobnicate", "EDIT"),
    (IN, "fly {sc}", "COMMAND"),
    # link faults (corral/flags/link_faults.py): corral up --link-*, corral proxy, corral link
    (IN, "up {sc} --link-delay-ms agent/3", "--link-delay-ms"),
    (IN, "up {sc} --link-delay-ms agent/x=50", "--link-delay-ms"),
    (IN, "up {sc} --link-delay-ms agent/9=50", "--link-delay-ms"),  # no UAV 9 in paper-sim
    (IN, "up {sc} --link-delay-ms router=5", "--link-delay-ms"),
    (IN, "up {sc} --link-delay-ms recorder=5", "--link-delay-ms"),  # no --record
    (IN, "up {sc} --headless --link-delay-ms dashboard=5", "--link-delay-ms"),
    (IN, "up {sc} --link-delay-ms plant=5 --link-delay-ms plant=6", "--link-delay-ms"),
    (IN, "up {sc} --secure --link-delay-ms plant=5", "--link-delay-ms"),
    (IN, "up {sc} --link-jitter-ms plant=nan", "--link-jitter-ms"),
    (IN, "up {sc} --link-loss agent/1=0.9", "--link-loss"),
    (IN, "up {sc} --link-stall agent/1=10", "--link-stall"),
    (IN, "up {sc} --link-stall agent/1=10:0", "--link-stall"),
    (SUB, "proxy --upstream tcp/127.0.0.1:0", "--upstream"),
    (IN, "proxy", "--upstream"),
    (IN, "proxy --upstream udp/127.0.0.1:7447", "--upstream"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --listen tls/127.0.0.1:0", "--listen"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --delay-ms -1", "--delay-ms"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --jitter-ms 1e9", "--jitter-ms"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --loss 1", "--loss"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --stall 5", "--stall"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --stall -1:2", "--stall"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --seed -1", "--seed"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --swarm x", "--target"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --target agent/1", "--swarm"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --swarm x --target plant/0", "--target"),
    (IN, "proxy --upstream tcp/127.0.0.1:7447 --counts-out {tmp}", "--counts-out"),
    (SUB, "link {tmp} agent/1", "RUN-DIR"),  # no run.json
    (IN, "link {tmp}/nope agent/1", "RUN-DIR"),
    (IN, "link {not_json} agent/1", "RUN-DIR"),
    (IN, "link {dead_run} agent/1", "RUN-DIR"),  # its supervisor (which answers fault/link) is gone
    (IN, "link {tmp} agent/one", "TARGET"),
    (IN, "link {tmp} agent/1 --delay-ms inf", "--delay-ms"),
    (IN, "link {tmp} agent/1 --loss -0.1", "--loss"),
    (IN, "link {tmp} agent/1 --stall-s 0", "--stall-s"),
    # secure mode: its flags and commands
    (IN, "up {sc} --tls", "--tls"),
    (IN, "up {sc} --secure --router tcp/127.0.0.1:7447", "--secure"),
    (IN, "router --users {missing}", "--users"),
    (IN, "agent {sc} --id 1 --swarm x --credentials {missing}", "--credentials"),
    (IN, "plant {sc} --swarm x --tls-ca {missing}", "--tls-ca"),
    # ... secure mode's flags that could not log in, said before any session (which hung, or said a Rust path)
    (SUB, "agent {sc} --id 3 --swarm x --connect tls/127.0.0.1:7447 --tls-ca {pem}", "--tls-ca"),  # peer
    (IN, "agent {sc} --id 3 --swarm x --mode client --tls-ca {pem}", "--tls-ca"),
    (IN, "plant {sc} --swarm x --tls-ca {pem}", "--tls-ca"),
    (IN, "record {sc} --swarm x --out {tmp}/r.mcap --tls-ca {pem}", "--tls-ca"),
    (IN, "dashboard {sc} --swarm x --tls-ca {pem}", "--tls-ca"),
    (SUB, "agent {sc} --id 2 --swarm x --credentials {agent_1} --tls-ca {pem}", "--credentials"),  # agent 1's
    (IN, "agent {sc} --id 2 --swarm x --mode client --credentials {agent_1}", "--credentials"),
    (IN, "plant {sc} --swarm x --credentials {agent_1}", "--credentials"),
    (IN, "record {sc} --swarm x --out {tmp}/r.mcap --credentials {agent_1}", "--credentials"),
    (IN, "dashboard {sc} --swarm x --credentials {agent_1}", "--credentials"),
    (IN, "foxglove {sc} --swarm x --credentials {agent_1}", "--credentials"),  # no user in the ACL
    (IN, "agent {sc} --id 1 --swarm x --credentials {sc}", "--credentials"),  # not a credential file
    (IN, "agent {sc} --id 1 --swarm x --credentials {pem}", "--credentials"),
    (IN, "certs --out {file}/certs", "--out"),
    (IN, "certs --out {tmp}/certs --days nan", "--days"),
    (IN, "credentials {sc} --swarm a/b --out {tmp}/creds", "--swarm"),
    (IN, "credentials {missing} --swarm x --out {tmp}/creds", "SCENARIO"),
    (IN, "ros2-interfaces --prefix {file}/prefix", "--prefix"),
    (IN, "ros2-interfaces --prefix {file}", "--prefix"),
    # process faults: corral up --restart, corral fault's run dir, action, target, --for
    (IN, "up {sc} --restart always", "--restart"),
    (SUB, "fault {tmp} kill agent/1", "RUN-DIR"),
    (SUB, "fault {dead_run} kill agent/1", "RUN-DIR"),
    (IN, "fault {tmp}/nope kill agent/1", "RUN-DIR"),
    (IN, "fault {not_json} stop plant", "RUN-DIR"),
    (IN, "fault {tmp} explode agent/1", "ACTION"),
    (IN, "fault {tmp} kill agent/x", "TARGET"),
    (IN, "fault {tmp} kill supervisor", "TARGET"),
    (IN, "fault {tmp} kill uav/3", "TARGET"),
    (IN, "fault {tmp} stop agent/1 --for 0", "--for"),
    (IN, "fault {dead_run} kill agent/1 --for 2", "--for"),
    # live lies: corral fault RUN-DIR lie|honest agent/<i> (the fields of an [[adversary]])
    (IN, "fault {tmp} lie agent/1", "--kind"),
    (IN, "fault {tmp} lie plant --kind frozen", "TARGET"),
    (IN, "fault {tmp} lie agent/1 --kind ramp", "--rate-m-s"),
    (IN, "fault {tmp} lie agent/1 --kind frozen --sigma-m 1", "--sigma-m"),
    (IN, "fault {tmp} lie agent/1 --kind noise --sigma-m 0", "--sigma-m"),
    (IN, "fault {tmp} lie agent/1 --kind constant --value-m 1 2 nan", "--value-m"),
    (IN, "fault {tmp} lie agent/1 --kind liar", "--kind"),
    (IN, "fault {tmp} kill agent/1 --kind frozen", "--kind"),
    (IN, "fault {tmp} honest agent/1 --force", "--force"),
    (IN, "fault {tmp} honest agent/1 --for 2", "--for"),
    (IN, "fault {tmp} lie agent/1 --kind frozen --seed 3", "--seed"),
    (IN, "fault {tmp} honest agent/1 --seed 3", "--seed"),
    # edge faults (corral/flags/edge_faults.py) on sim, up, check, faults and edit fault
    (IN, "sim {sc} --edge-delay-ms -5", "--edge-delay-ms"),
    (IN, "sim {sc} --edge-delay-ms 1-3=5", "--edge-delay-ms"),  # no edge 1 -> 3 in paper-sim
    (IN, "sim {sc} --edge-delay-ms 1-x=5", "--edge-delay-ms"),
    (IN, "sim {sc} --edge-loss 2", "--edge-loss"),
    (IN, "sim {sc} --edge-burst 0.1", "--edge-burst"),
    (IN, "sim {sc} --edge-burst 0.1,0", "--edge-burst"),
    (IN, "sim {sc} --edge-window 5:2", "--edge-window"),
    (IN, "sim {sc} --edge-trace {missing}", "--edge-trace"),
    (IN, "sim {sc} --seed -1", "--seed"),
    (IN, "up {sc} --edge-jitter-ms x", "--edge-jitter-ms"),
    (IN, "check {sc} --edge-delay-ms 9-1=5", "--edge-delay-ms"),
    (IN, "compare {sc}", "--law"),  # (required)
    (IN, "compare --law paper", "SCENARIO"),  # neither a file nor --random
    (IN, "compare {sc} --law paper --law paper", "--law"),
    (IN, "compare {sc} --law nolaw", "--law"),  # a law that does not load, before anything flies
    (IN, "compare --law paper --random 10001", "--random"),
    (IN, "faults {sc}", "--sweep"),
    (IN, "faults {sc} --sweep wind=1", "--sweep"),
    (IN, "faults {sc} --sweep edge-loss=0,2", "--sweep"),
    (IN, "faults {sc} --sweep edge-delay-ms=0,0", "--sweep"),
    (IN, "faults {sc} --sweep edge-delay-ms=1 --sweep edge-delay-ms=2", "--sweep"),
    (IN, "faults {missing} --tolerance", "SCENARIO"),
    (IN, "faults {sc} --realtime --sweep edge-delay-ms=5", "--sweep"),  # realtime sweeps link faults
    (IN, "faults {sc} --sweep link-delay-ms=5", "--sweep"),  # lockstep sweeps edge faults
    (IN, "faults {sc} --realtime --sweep link-loss=0.9", "--sweep"),
    (IN, "faults {sc} --realtime --plant ideal --sweep link-delay-ms=0", "--plant"),
    (IN, "faults {sc} --tolerance --duration 0", "--duration"),
    (IN, "edit --run-dir {tmp} fault", "fault"),
    (IN, "edit --run-dir {tmp} fault --clear --edge-loss 0.1", "--clear"),
    (IN, "edit --run-dir {tmp} fault --edge-delay-ms 1-1=5", "--edge-delay-ms"),
    # compose: the scenario, where the file goes, the swarm id, the run's flags
    (SUB, "compose {missing}", "SCENARIO"),
    (IN, "compose {bad}", "SCENARIO"),
    (IN, "compose {sc} --out {tmp}", "--out"),
    (IN, "compose {sc} --out {file}/docker-compose.yml", "--out"),
    (IN, "compose {sc} --swarm a/b", "--swarm"),
    (IN, "compose {sc} --duration 0", "--duration"),
    (IN, "compose {sc} --clock fast", "--clock"),
    (IN, "compose {sc} --links mesh", "--links"),
    # Foxglove: corral export, corral foxglove, corral up --foxglove
    (SUB, "export {sc} --foxglove {tmp}/out.mcap", "RUN.mcap"),  # not MCAP
    (IN, "export {fake_mcap} --foxglove {tmp}/out.mcap", "RUN.mcap"),  # MCAP without a scenario
    (IN, "export {fake_mcap}", "--foxglove"),
    (IN, "export {fake_mcap} --foxglove {tmp}", "--foxglove"),
    (IN, "export {fake_mcap} --foxglove {fake_mcap}", "--foxglove"),  # the recording itself
    (IN, "export {tmp}/missing.mcap --foxglove {tmp}/out.mcap", "RUN.mcap"),
    (SUB, "foxglove {sc} --swarm x --port 0", "--port"),
    (IN, "foxglove {sc} --swarm x --port 65536", "--port"),
    (IN, "foxglove {sc} --swarm x --host 999.1.1.1", "--host"),
    (IN, "foxglove {sc} --swarm x --rate-hz 0", "--rate-hz"),
    (IN, "foxglove {sc} --swarm a/b", "--swarm"),
    (IN, "foxglove {missing} --swarm x", "SCENARIO"),
    (IN, "foxglove {sc} --swarm x --connect tcp/127.0.0.1", "--connect"),
    (IN, "up {sc} --foxglove 0", "--foxglove"),
    (IN, "up {sc} --foxglove port", "--foxglove"),
    (IN, "up {sc} --secure --foxglove", "--foxglove"),
    # ROS 2: corral export --ros2, corral ros2, corral up --ros2
    (IN, "export {fake_mcap} --foxglove {tmp}/out.mcap --ros2 {tmp}/bag", "--ros2"),  # one or the other
    (IN, "export {fake_mcap} --ros2 {fake_mcap}", "--ros2"),  # a file, not a folder
    (IN, "export {fake_mcap} --ros2 {tmp}", "--ros2"),  # holds the recording
    (IN, "export {fake_mcap} --ros2 {tmp}/bag", "RUN.mcap"),  # MCAP without a scenario
    (IN, "ros2 {sc} --swarm x --domain 233", "--domain"),
    (IN, "ros2 {sc} --swarm x --domain -1", "--domain"),
    (IN, "ros2 {sc} --swarm x --rate-hz 0", "--rate-hz"),
    (IN, "ros2 {sc} --swarm a/b", "--swarm"),
    (IN, "ros2 {missing} --swarm x", "SCENARIO"),
    (SUB, "ros2 {sc} --swarm x --domain zero", "--domain"),
    (IN, "up {sc} --ros2 300", "--ros2"),
    (IN, "up {sc} --secure --ros2-edits", "--ros2-edits"),  # (no bridge to grant; --secure --ros2 flies)
    (IN, "up {sc} --ros2 --ros2-edits", "--ros2-edits"),  # (rmw_zenoh without --secure: it edits already)
    (IN, "up {sc} --ros2 --ros2-rmw zenoh --ros2-edits", "--ros2-edits"),
    (IN, "credentials {sc} --swarm x --out {tmp}/c --ros2-edits", "--ros2-edits"),
    # corral new: how many, the kinds, where it goes (never over a file without --force)
    (IN, "new 0", "N"),
    (IN, "new 10001", "N"),
    (IN, "new 12 --graph star", "--graph"),
    (IN, "new 12 --offset spiral", "--offset"),
    (IN, "new 12 --graph circulant --degree 6", "--degree"),
    (IN, "new 12 --out {file}", "--out"),
    (IN, "new 12 --out {tmp}", "--out"),
    (SUB, "new twelve", "N"),
    # plant shards
    (IN, "up {sc} --plant-shards 0", "--plant-shards"),
    (IN, "plant {sc} --swarm x --shard 2 --shards 2", "--shard"),
]


def _argv(template: str | list[str], places: dict[str, str]) -> list[str]:
    words = template.split(" ") if isinstance(template, str) else template
    return [w.format_map(places) for w in words]


def _run_in_process(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def _run_process(argv: list[str]) -> tuple[int, str, str]:
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    done = subprocess.run(
        [sys.executable, "-m", "corral", *argv],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=EDIT_TIMEOUT_S if argv[0] == "edit" else TIMEOUT_S,
    )
    return done.returncode, done.stdout, done.stderr


# The subcommands the table covers: all of them (a new one gets rows here, and type= checks in its module).
COVERED = {
    "new",
    "check",
    "compare",
    "faults",
    "sim",
    "plot",
    "router",
    "up",
    "dashboard",
    "edit",
    "agent",
    "plant",
    "record",
    "proxy",
    "link",
    "certs",
    "credentials",
    "fault",
    "compose",
    "export",
    "foxglove",
    "ros2",
    "ros2-interfaces",
}


def test_the_table_covers_every_subcommand_and_enough_processes():
    commands = {(row[1].split(" ") if isinstance(row[1], str) else row[1])[0] for row in BAD}
    assert set(cli.parser()._subparsers._group_actions[0].choices) == COVERED
    assert commands >= COVERED, COVERED - commands
    assert len(BAD) >= 30 and sum(row[0] == SUB for row in BAD) >= 5


def test_every_subcommand_is_a_module_of_its_name_with_add_arguments_and_run():
    for name, (path, line) in cli.COMMANDS.items():
        module = importlib.import_module(path)
        assert path == f"corral.commands.{name.replace('-', '_')}" and line, name
        assert callable(module.add_arguments) and callable(module.run), name


def test_only_the_parsed_subcommand_gets_its_arguments(capsys):
    """cli.COMMANDS is read lazily: ``corral --help`` fills no subcommand's parser, and a
    subcommand fills its own alone (its module's ``add_arguments``, its ``run`` as ``func``)."""
    top = cli.parser()
    subs = top._subparsers._group_actions[0].choices
    with pytest.raises(SystemExit):
        top.parse_args(["--help"])
    assert "check" in capsys.readouterr().out
    assert all(sub.get_default("func") is None for sub in subs.values())
    assert top.parse_args(["check", SCENARIO]).func is check_command.run
    assert [name for name, sub in subs.items() if sub.get_default("func") is not None] == ["check"]


HELP_IMPORTS = (
    "import sys\nfrom corral.commands import cli\n"
    "try:\n    cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
    "print(' '.join(sorted(m for m in sys.modules if m.startswith('corral.'))), file=sys.stderr)\n"
)


@pytest.mark.process
def test_corral_help_imports_no_subcommand_module():
    done = subprocess.run(
        [sys.executable, "-c", HELP_IMPORTS], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert done.returncode == 0 and "COMMAND" in done.stdout, done.stderr
    assert done.stderr.split() == [
        "corral.commands",
        "corral.commands.cli",
        "corral.exit_codes",
        "corral.flags",
        "corral.flags.args",
    ], done.stderr


def _row(how: str, template: str | list[str], name: str, problems: tuple[str, ...] = ()):
    """A row as a test case: a real process, or a run dir whose router is gone (a socket),
    makes it a process test (tests/conftest.py, tiers). ``problems``: a scenario's, each on
    a line of its own after the first."""
    process = how == SUB or "{dead_run}" in str(template)
    marks = [pytest.mark.process] if process else []
    return pytest.param(how, template, name, problems, id=f"{how}: {template}", marks=marks)


@pytest.mark.parametrize(("how", "template", "name", "problems"), [_row(*r) for r in BAD])
def test_a_bad_argument_is_one_line_naming_it_and_exit_2(how, template, name, problems, places, capsys):
    argv = _argv(template, places)
    code, out, err = _run_in_process(argv, capsys) if how == IN else _run_process(argv)
    assert "Traceback" not in out + err, err
    assert code == EXIT_BAD_INPUT, (code, err)
    lines = err.strip().splitlines()
    if problems:  # a scenario's problems: the first line says how many, then one a line naming file and field
        assert lines[0].endswith(f": {len(problems)} errors"), err
        path = argv[1]
        assert len(lines) == 1 + len(problems), err
        for line, problem in zip(lines[1:], problems):
            assert line.startswith(f"  {path}: {problem}"), line
        lines = lines[:1]
    assert len(lines) == 1, err  # the error and nothing else: no usage text, no warning
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1, err
    assert errors[0].startswith(f"corral {argv[0]}") or argv[0] == "fly", errors[0]
    forms = (
        f"argument {name}",
        f"arguments are required: {name}",
        f"unrecognized arguments: {name}",
        f"one of the arguments {name}",  # a required group (corral export: --foxglove or --ros2)
    )
    assert any(form in errors[0] for form in forms), errors[0]


def test_another_uav_s_credentials_name_both_users_and_the_id(places, capsys):
    argv = _argv("agent {sc} --id 2 --swarm x --credentials {agent_1}", places)
    code, _out, err = _run_in_process(argv, capsys)
    assert code == 2 and err == (
        f"corral agent: error: argument --credentials: {places['agent_1']!r} is the login of agent-1, "
        "and corral agent --id 2 logs in as agent-2 (its file: credentials/agent-2.json)\n"
    )


@pytest.mark.process
def test_corral_edit_says_no_supervisor_answered_naming_the_run_dir(places):
    code, _out, err = _run_process(_argv("edit --run-dir {dead_run} pause", places))
    assert code == 2 and "argument --run-dir: no supervisor answered" in err, err


@pytest.mark.process
def test_corral_edit_with_a_router_but_no_supervisor_waits_then_says_so(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen(
        [sys.executable, "-m", "corral", "router", "--listen", endpoint, "--swarm", "nobody"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        ready = threading.Event()
        threading.Thread(target=lambda: (router.stdout.readline(), ready.set()), daemon=True).start()
        assert ready.wait(TIMEOUT_S), "the router did not say it was listening"
        (tmp_path / "run.json").write_text(json.dumps({"router": endpoint, "swarm": "nobody"}))
        code, out, err = _run_process(["edit", "--run-dir", str(tmp_path), "pause"])
    finally:
        router.kill()
        router.wait(TIMEOUT_S)
    assert "Traceback" not in out + err
    assert code == 2 and err.count("\n") == 1, err
    assert "corral edit: error: argument --run-dir: no supervisor answered: swarm nobody" in err, err


def test_the_good_values_still_parse():
    args = cli.parser().parse_args(["sim", SCENARIO, "--duration", "2.5", "--summary", "-"])
    assert args.duration == 2.5 and str(args.summary) == "-"
    args = cli.parser().parse_args(["router"])
    assert args.listen == "tcp/127.0.0.1:7447" and args.swarm is None
    args = cli.parser().parse_args(["edit", "--run-dir", str(ROOT), "offset", "0", "--circle", "0.5", "-0.3", "1"])
    assert args.uav_id == 0 and args.circle == [0.5, -0.3, 1.0] and args.transition == 2.0


# -- the pure validators -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("check", "good", "bad"),
    [
        (valid.positive_number, {"1": 1.0, "0.002": 0.002, "1e3": 1000.0}, ["0", "-5", "nan", "inf", "-inf", "", "x"]),
        (valid.finite_number, {"-2.5": -2.5, "0": 0.0}, ["nan", "inf", "", "one"]),
        (valid.non_negative_number, {"0": 0.0, "3": 3.0}, ["-0.1", "nan", "inf"]),
        (valid.uav_id, {"0": 0, "17": 17}, ["-1", "1.5", "", "one"]),
        (valid.port, {"1": 1, "8080": 8080, "65535": 65535}, ["0", "-1", "65536", "80.5", "", "http"]),
        (
            valid.host,
            {h: h for h in ("127.0.0.1", "0.0.0.0", "::1", "::", "localhost", "a-b.example.com", "fe80::1")},
            ["", " ", "bad host", "999.1.1.1", "http://x", "host:8080", "-a.b", "a..b", "[::1]"],
        ),
        (
            valid.endpoint,
            {e: e for e in ("tcp/127.0.0.1:7447", "udp/localhost:1", "tls/[::1]:65535", "tcp/router.lan:7447")},
            [
                "127.0.0.1:7447",
                "tcp/127.0.0.1",
                "tcp/127.0.0.1:0",
                "tcp/127.0.0.1:70000",
                "quic/127.0.0.1:7447",
                "tcp/::1:7447",
                "tcp/:7447",
                "tcp/127.0.0.1:7447/x",
                "http://127.0.0.1:7447",
                "",
            ],
        ),
        (valid.listen_endpoint, {"tcp/127.0.0.1:0": "tcp/127.0.0.1:0"}, ["tcp/127.0.0.1:-1", "tcp/0.0.0.0"]),
        (valid.ros_domain, {"0": 0, "42": 42, "232": 232}, ["-1", "233", "1.5", "zero", ""]),
        (
            valid.swarm_id,
            {s: s for s in ("paper-sim-3fa2c1", "a_b.c", "X9")},
            ["", "a/b", "a*", "a$b", "a?b", "a#b", "a b", "é"],
        ),
    ],
    ids=lambda v: getattr(v, "__name__", ""),
)
def test_a_validator_takes_the_good_and_refuses_the_bad(check, good, bad):
    for text, value in good.items():
        assert check(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError) as info:
            check(text)
        assert repr(text) in str(info.value), str(info.value)  # says what it got


def test_the_default_swarm_id_of_any_scenario_name_is_valid():
    assert valid.swarm_id_of("paper-sim", "3fa2c1") == "paper-sim-3fa2c1"
    assert valid.swarm_id_of("my swarm/1 *é", "ab") == "my-swarm-1----ab"


def test_the_path_validators(tmp_path):
    a_file = tmp_path / "f"
    a_file.write_bytes(valid.MCAP_MAGIC + b"rest")
    other = tmp_path / "g.mcap"
    other.write_bytes(b"PK\x03\x04 not mcap")
    assert valid.existing_file(str(a_file)) == a_file and valid.mcap_file(str(a_file)) == a_file
    assert valid.existing_dir(str(tmp_path)) == tmp_path
    assert valid.output_dir(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
    assert valid.output_file(str(tmp_path / "new" / "s.json")) == tmp_path / "new" / "s.json"
    assert valid.output_file(str(a_file)) == a_file  # overwriting a file is fine
    assert str(valid.summary_file("-")) == "-"
    assert not (tmp_path / "new").exists()  # the checks create nothing
    for check, text in [
        (valid.existing_file, tmp_path / "nope"),
        (valid.existing_file, tmp_path),
        (valid.existing_dir, a_file),
        (valid.existing_dir, tmp_path / "nope"),
        (valid.mcap_file, other),
        (valid.output_dir, a_file),
        (valid.output_dir, a_file / "sub"),
        (valid.output_dir, ""),
        (valid.output_file, tmp_path),
        (valid.output_file, a_file / "x.json"),
        (valid.output_file, ""),
        (valid.summary_file, a_file / "deeper" / "x.json"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError):
            check(str(text))


# -- the last-resort guard of the entry point ---------------------------------------------------


def _raise(exc: BaseException):
    def command(args) -> int:
        raise exc

    return command


def test_an_unexpected_error_is_one_line_and_exit_1(monkeypatch, capsys):
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    monkeypatch.setattr(check_command, "run", _raise(RuntimeError("the disk\nmore lines")))
    code, out, err = _run_in_process(["check", SCENARIO], capsys)
    assert code == 1
    assert err == "corral check: error: RuntimeError: the disk (set CORRAL_DEBUG=1 for the traceback)\n"


def test_a_command_whose_module_does_not_import_is_one_line_and_exit_1(monkeypatch, capsys):
    """A broken install (a dependency missing) while the subcommand's module is imported,
    during parsing: one line naming the command and the import error, not a traceback."""
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    monkeypatch.setitem(cli.COMMANDS, "check", ("corral.commands.no_such_module", "broken"))
    code, out, err = _run_in_process(["check", SCENARIO], capsys)
    assert code == 1 and out == ""
    assert err == (
        "corral check: error: cannot load the command: ModuleNotFoundError: No module named "
        "'corral.commands.no_such_module' (set CORRAL_DEBUG=1 for the traceback)\n"
    )
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(ModuleNotFoundError):
        cli.main(["check", SCENARIO])


def test_a_rust_source_path_is_never_shown_and_a_refused_session_is_its_own_line(monkeypatch, capsys):
    from corral.net.connect import CannotConnect

    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    said = "Unable to connect to any of [Single(tls/127.0.0.1:7447)]!  at /root/.cargo/git/x/orchestrator.rs:447."
    monkeypatch.setattr(check_command, "run", _raise(RuntimeError(said)))
    code, _out, err = _run_in_process(["check", SCENARIO], capsys)
    assert code == 1 and ".rs" not in err and ".cargo" not in err, err
    assert err.startswith("corral check: error: RuntimeError: Unable to connect to any of [Single(tls/127.0.0.1:7447)]")
    monkeypatch.setattr(check_command, "run", _raise(CannotConnect("the router at tls/H:1 refused (--credentials)")))
    assert _run_in_process(["check", SCENARIO], capsys) == (
        1,
        "",
        "corral check: error: the router at tls/H:1 refused (--credentials)\n",
    )


def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys):
    monkeypatch.setattr(check_command, "run", _raise(KeyboardInterrupt()))
    assert _run_in_process(["check", SCENARIO], capsys) == (130, "", "corral check: interrupted by SIGINT\n")


def test_corral_debug_shows_the_traceback(monkeypatch):
    monkeypatch.setattr(check_command, "run", _raise(RuntimeError("boom")))
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(RuntimeError, match="boom"):
        cli.main(["check", SCENARIO])


BOOM = (
    "import sys\nfrom corral.commands import check, cli\n"
    "def boom(args):\n    raise ZeroDivisionError('deliberately')\n"
    "check.run = boom\nsys.exit(cli.main(['check', sys.argv[1]]))\n"
)


@pytest.mark.parametrize("debug", [False, True])
@pytest.mark.process
def test_the_guard_in_a_real_process(debug):
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    if debug:
        env[cli.DEBUG_ENV] = "1"
    done = subprocess.run(
        [sys.executable, "-c", BOOM, SCENARIO], cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert done.returncode == 1
    if debug:
        assert "Traceback" in done.stderr and "ZeroDivisionError: deliberately" in done.stderr
    else:
        assert done.stderr == (
            "corral check: error: ZeroDivisionError: deliberately (set CORRAL_DEBUG=1 for the traceback)\n"
        )


# -- the dashboard binds loopback; anywhere else it warns -----------------------------------------


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.53", "localhost", "LOCALHOST", "::1"])
def test_loopback_needs_no_warning(host):
    assert is_loopback(host) and exposure_warning(host) is None


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.5", "10.0.0.1", "corral.example.com"])
def test_any_other_address_warns_that_anyone_can_edit_the_swarm(host):
    warning = exposure_warning(host)
    assert not is_loopback(host) and warning is not None and "\n" not in warning
    assert warning.startswith("corral dashboard: warning: ") and host in warning
    assert "anyone who can reach" in warning and "edit the swarm" in warning


def test_the_dashboard_defaults_to_loopback():
    assert cli.parser().parse_args(["dashboard", SCENARIO, "--swarm", "x"]).host == "127.0.0.1"
    assert cli.parser().parse_args(["up", SCENARIO]).dashboard_host == "127.0.0.1"


@pytest.mark.parametrize(
    ("flags", "warned"),
    [([], False), (["--dashboard-host", "0.0.0.0"], True), (["--dashboard-host", "0.0.0.0", "--headless"], False)],
)
def test_corral_up_warns_before_it_starts_a_dashboard_off_loopback(flags, warned, monkeypatch, capsys):
    import corral.up.process

    seen = {}
    monkeypatch.setattr(corral.up.process, "main", lambda up, scenario: seen.update(msgspec.structs.asdict(up)) or 0)
    code, _out, err = _run_in_process(["up", SCENARIO, *flags], capsys)
    assert code == 0 and seen["dashboard_host"] == (flags[1] if flags else "127.0.0.1")
    assert seen["swarm"].startswith("paper-sim-") and valid.swarm_id(seen["swarm"])
    expected = exposure_warning("0.0.0.0", prog="corral up") + "\n" if warned else ""
    assert err == expected


# The real dashboard process up to the bind: zenoh.open is replaced by an exit, so nothing
# listens and no packet leaves; the warning comes before it.
DASHBOARD = (
    "import sys, zenoh\nfrom corral.commands import cli\n"
    "def stop(conf):\n    sys.exit(3)\n"
    "zenoh.open = stop\nsys.exit(cli.main(['dashboard', sys.argv[1], '--swarm', 'x', *sys.argv[2:]]))\n"
)


@pytest.mark.parametrize(("host", "warned"), [("0.0.0.0", True), ("127.0.0.1", False)])
@pytest.mark.process
def test_the_dashboard_process_warns_when_bound_off_loopback(host, warned):
    done = subprocess.run(
        [sys.executable, "-c", DASHBOARD, SCENARIO, "--host", host],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 3, done.stderr
    warnings = [line for line in done.stderr.splitlines() if "warning:" in line]
    assert warnings == ([exposure_warning(host)] if warned else []), done.stderr

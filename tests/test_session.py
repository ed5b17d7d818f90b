"""The common Zenoh flags of every process (``net.session``): what each turns into, a
listen endpoint that another process can really reach, a config file taken as the base,
and ``corral agent --listen`` binding where it is told."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading

import pytest
import zenoh

from corral.commands.cli import parser
from corral.net.session import DEFAULT_ENDPOINT, ZenohOptions, free_port, session_config, zenoh_config

from conftest import TOPOLOGIES
from procs import TIMEOUT_S, wait_for


def test_defaults_a_peer_of_the_loop_listens_on_an_ephemeral_port_of_the_router_s_host():
    conf = zenoh_config(ZenohOptions(connect=("tcp/127.0.0.1:7999",)), default_mode="peer")
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    tool = zenoh_config(ZenohOptions(), default_mode="client")
    assert json.loads(tool.get_json("mode")) == "client"
    assert json.loads(tool.get_json("connect/endpoints")) == [DEFAULT_ENDPOINT]


def test_the_command_line_flags_reach_the_config():
    args = parser().parse_args(
        [
            "agent",
            "s.toml",
            "--id",
            "1",
            "--swarm",
            "x",
            "--router",
            "tcp/127.0.0.1:1",
            "--connect",
            "tcp/127.0.0.1:2",
            "--listen",
            "tcp/127.0.0.1:3",
            "--mode",
            "client",
        ]
    )
    assert args.connect == ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"] and args.listen == ["tcp/127.0.0.1:3"]
    from corral.flags.options import zenoh_config_of

    conf = zenoh_config_of(args, loop=True, login=("agent", 1))
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:3"]


def test_a_config_file_is_the_base_and_the_flags_override_it(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text(
        '{ mode: "peer", scouting: { multicast: { enabled: false } }, '
        'connect: { endpoints: ["tcp/127.0.0.1:1111"] }, transport: { link: { tx: { lease: 2500 } } } }'
    )
    conf = zenoh_config(ZenohOptions(connect=(), config_file=str(path)))
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1111"]
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 2500
    conf = zenoh_config(ZenohOptions(connect=("tcp/127.0.0.1:2222",), mode="client", config_file=str(path)))
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:2222"]
    assert json.loads(conf.get_json("mode")) == "client"


@pytest.mark.process
def test_a_peer_s_listen_endpoint_is_reachable_without_any_router():
    """What another machine needs: a peer bound where told, that a session connecting to
    that endpoint (and nothing else) exchanges messages with."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    peer_conf = zenoh_config(ZenohOptions(connect=(), listen=(endpoint,), mode="peer"))
    with zenoh.open(peer_conf) as peer, zenoh.open(session_config(mode="client", connect=[endpoint])) as other:
        got = threading.Event()
        other.declare_subscriber("corral/t/x", lambda s: got.set())
        wait_for(lambda: (peer.put("corral/t/x", b"1"), got.is_set())[1], what="a message across the listen endpoint")


@pytest.mark.process
def test_corral_agent_binds_its_listen_endpoint(tmp_path):
    router_ep, agent_ep = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    router = subprocess.Popen(
        [sys.executable, "-m", "corral", "router", "--listen", router_ep], stdout=subprocess.PIPE, text=True
    )
    try:
        assert router.stdout.readline().startswith("corral router listening")
        agent = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "corral",
                "agent",
                str(TOPOLOGIES / "paper-sim.toml"),
                "--id",
                "1",
                "--swarm",
                "t",
                "--connect",
                router_ep,
                "--listen",
                agent_ep,
            ],
            stderr=subprocess.PIPE,
        )
        try:
            wait_for(lambda: _accepts(agent_ep), what="the agent to listen on its endpoint")
            # the agent's liveliness token, seen by a client that connects to the agent's endpoint only
            with zenoh.open(session_config(mode="client", connect=[agent_ep])) as direct:
                seen = threading.Event()
                direct.liveliness().declare_subscriber("corral/t/alive/agent/1", lambda s: seen.set(), history=True)
                assert seen.wait(TIMEOUT_S), "the agent is not reachable on its --listen endpoint"
        finally:
            agent.terminate()
            agent.wait(TIMEOUT_S)
    finally:
        router.terminate()
        router.wait(TIMEOUT_S)


def _accepts(endpoint: str) -> bool:
    host, _, port = endpoint.removeprefix("tcp/").rpartition(":")
    with socket.socket() as s:
        return s.connect_ex((host, int(port))) == 0

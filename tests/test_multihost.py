"""Several machines: the compose files validate and their commands parse; a swarm spread
over network namespaces flies what one machine flies.

The compose files (the top-level ``docker-compose.yml`` and one ``corral compose`` writes)
go through Debian's ``docker-compose config``, which needs no engine and refuses unknown
keys; every corral service's command goes through corral's own parser. The top-level file
must equal ``corral compose topologies/paper-sim.toml``.

The multi-host runs build four "machines" as Linux network namespaces, each with one veth
into a bridge that lives in a fifth namespace: addresses 10.77.0.1-4 exist only in there,
no namespace has a default route and nothing is connected to the host's interfaces. The
router is in the first, the plant and the recorder in the second, agents 1, 2 in the third,
3, 4 in the fourth; every process is started by ``ip netns exec NS python -m corral ...``.
Once with the commands of docs/machines.md by hand (peers listening on their namespace's address),
once with the compose file's commands but the dashboard's (the router's name resolved
through the namespace's ``/etc/hosts``, peers on ``tcp/0.0.0.0:0``, ``corral router`` for
zenohd). Lockstep equals ``corral sim`` bit for bit (one machine, one run), the agents' peers link across namespaces,
and the recorder has every message. Needs root, ``ip`` and ``ss``; skips, saying why,
where namespaces cannot be made.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from corral.commands import cli
from corral.exit_codes import EXIT_BAD_INPUT
from corral.new_scenario import scenario_text
from corral.plant.shards import shard_range
from corral.recording import mcap_file as rec
from corral.scenario import load
from corral.sim.runner import run
from corral.up import compose
from corral.up.hosts import host_commands

from conftest import PAPER, ROOT, TOPOLOGIES, process_fixture
from procs import pid_alive, wait_for

TOP_LEVEL = ROOT / "docker-compose.yml"
DOCKER_COMPOSE = shutil.which("docker-compose")
SUBNET = ipaddress.ip_network("10.77.0.0/24")
HOSTS = ("router", "plant", "agents-a", "agents-b")  # 10.77.0.1, .2, .3, .4
AGENT_HOST = {1: "agents-a", 2: "agents-a", 3: "agents-b", 4: "agents-b"}
FLIGHT_S = 3.0
RUN_TIMEOUT_S = 120.0
STOP_TIMEOUT_S = 10.0


# -- the compose files ---------------------------------------------------------------------


def _compose_text(capsys, *argv: str) -> str:
    assert cli.main(["compose", *argv]) == 0
    return capsys.readouterr().out


def _config(path: Path) -> dict:
    """The file as docker-compose reads it (``config``: validated, merged, normalised),
    parsed by docker-compose's own interpreter's YAML library."""
    if DOCKER_COMPOSE is None:
        pytest.skip("docker-compose is not installed (make setup installs Debian's)")
    done = subprocess.run([DOCKER_COMPOSE, "-f", str(path), "config"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    interpreter = Path(DOCKER_COMPOSE).read_text().splitlines()[0].removeprefix("#!").split()
    to_json = "import json, sys, yaml; json.dump(yaml.safe_load(sys.stdin), sys.stdout)"
    parsed = subprocess.run([*interpreter, "-c", to_json], input=done.stdout, capture_output=True, text=True)
    assert parsed.returncode == 0, parsed.stderr
    return json.loads(parsed.stdout)


def test_the_top_level_file_is_what_corral_compose_writes(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert TOP_LEVEL.read_text() == _compose_text(capsys, "topologies/paper-sim.toml")


def test_corral_compose_out_writes_the_file_and_says_where(tmp_path, capsys):
    out = tmp_path / "deep" / "swarm.yml"
    assert cli.main(["compose", str(TOPOLOGIES / "swarm-12-weighted.toml"), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    text = out.read_text()
    assert '"agent-12":' not in text and "agent-12:" in text and "--listen" in text


def _corral_services(config: dict) -> dict[str, list[str]]:
    return {name: s["command"] for name, s in config["services"].items() if name != compose.ROUTER_SERVICE}


def _on_host(argv: list[str], scenarios: Path, runs: Path) -> list[str]:
    """A container's command with its two mounts replaced by the host's folders."""
    return [
        str(scenarios / w.removeprefix(compose.SCENARIOS_DIR + "/"))
        if w.startswith(compose.SCENARIOS_DIR + "/")
        else str(runs / w.removeprefix(compose.RUNS_DIR + "/"))
        if w.startswith(compose.RUNS_DIR + "/")
        else w
        for w in argv
    ]


@pytest.mark.parametrize(
    ("scenario", "flags"),
    [("paper-sim.toml", []), ("swarm-12-weighted.toml", ["--links", "routed", "--clock", "lockstep"])],
)
@pytest.mark.process
def test_both_compose_files_validate_and_every_command_parses(scenario, flags, tmp_path, capsys):
    path = TOP_LEVEL if not flags else tmp_path / "compose" / "docker-compose.yml"
    if flags:
        assert cli.main(["compose", str(TOPOLOGIES / scenario), "--out", str(path), *flags]) == 0
    config = _config(path)
    loaded = load(TOPOLOGIES / scenario)
    router = config["services"][compose.ROUTER_SERVICE]
    assert router["image"] == f"eclipse/zenoh:{compose.zenoh_version()}"
    assert router["command"] == compose.router_command() and "--no-multicast-scouting" in router["command"]
    services = _corral_services(config)
    agents = {}
    for name, argv in services.items():
        s = config["services"][name]
        assert s["build"]["args"]["ZENOH_VERSION"] == compose.zenoh_version()
        assert Path(s["build"]["context"], "Dockerfile").is_file()
        assert any(v.startswith(f"{TOPOLOGIES}:{compose.SCENARIOS_DIR}:ro") for v in s["volumes"]), s["volumes"]
        args = cli.parser().parse_args(_on_host(argv, TOPOLOGIES, tmp_path))  # an unknown flag exits here
        assert args.command == name.split("-")[0].replace("recorder", "record") and callable(args.func)
        assert args.connect == [f"tcp/{compose.ROUTER_SERVICE}:{compose.ROUTER_PORT}"]
        assert args.swarm == f"{loaded.name}-compose"
        assert Path(args.scenario) == TOPOLOGIES / scenario
        if args.command in ("plant", "agent"):  # peers listen where others reach them, or are clients
            routed = "--links" in flags
            assert (args.mode, args.listen) == (("client", None) if routed else (None, [compose.ANY_PORT_LISTEN]))
            assert args.clock == ("lockstep" if flags else "realtime")
        if args.command == "agent":
            agents[args.id] = name
        assert s["restart"] == ("no" if name == "plant" else "on-failure")
    assert agents == {uid: f"agent-{uid}" for uid in loaded.ids}
    assert set(services) == {"plant", "recorder", "dashboard", *agents.values()}
    assert config["services"]["dashboard"]["ports"][0].startswith("127.0.0.1:8080:8080")
    assert config["networks"]["swarm"]["internal"] is True


@pytest.mark.process
def test_docker_compose_config_refuses_an_unknown_key(tmp_path):
    """The check above could fail: ``config`` rejects what compose would not run."""
    bad = tmp_path / "docker-compose.yml"
    bad.write_text(TOP_LEVEL.read_text().replace('    restart: "no"\n', '    restart: "no"\n    restrat: "no"\n'))
    if DOCKER_COMPOSE is None:
        pytest.skip("docker-compose is not installed (make setup installs Debian's)")
    done = subprocess.run([DOCKER_COMPOSE, "-f", str(bad), "config"], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0 and "restrat" in done.stderr, done.stderr


def test_a_trace_file_outside_the_scenario_folder_is_refused(tmp_path, capsys):
    (tmp_path / "trace.csv").write_text("t_s,delay_ms\n0,10\n")
    folder = tmp_path / "scenarios"
    folder.mkdir()
    text = PAPER.read_text() + '\n[[fault]]\nkind = "trace"\nfile = "../trace.csv"\n'
    (folder / "s.toml").write_text(text)
    assert load(folder / "s.toml").fault  # it loads: the trace is read from the folder above
    assert cli.main(["compose", str(folder / "s.toml")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "argument SCENARIO" in err and "outside the scenario's folder" in err, err


# -- network namespaces ----------------------------------------------------------------------


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")
    return done


class Hosts:
    """:data:`HOSTS` as namespaces ``<tag>-<host>``, each with ``eth0`` at 10.77.0.<k>/24,
    all plugged into ``br0`` in the namespace ``<tag>-switch``; ``names`` resolve in each
    through ``/etc/netns/<ns>/hosts``."""

    def __init__(self, tag: str) -> None:
        self.tag = tag
        self.ns = {host: f"{tag}-{host}" for host in HOSTS}
        self.addr = {host: str(SUBNET[k]) for k, host in enumerate(HOSTS, start=1)}
        self.switch = f"{tag}-switch"
        self.made: list[str] = []

    def create(self, names: dict[str, str]) -> None:
        _ip("netns", "add", self.switch)
        self.made.append(self.switch)
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for k, host in enumerate(HOSTS, start=1):
            ns = self.ns[host]
            _ip("netns", "add", ns)
            self.made.append(ns)
            # both ends made inside the namespaces: nothing ever appears among the host's links
            _ip("link", "add", "eth0", "netns", ns, "type", "veth", "peer", "name", f"port{k}", "netns", self.switch)
            _ip("-n", self.switch, "link", "set", f"port{k}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{self.addr[host]}/{SUBNET.prefixlen}", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            etc = Path("/etc/netns") / ns
            etc.mkdir(parents=True, exist_ok=True)
            etc.joinpath("hosts").write_text(
                "127.0.0.1 localhost\n" + "".join(f"{self.addr[h]} {name}\n" for name, h in names.items())
            )

    def remove(self) -> None:
        for ns in reversed(self.made):
            _ip("netns", "delete", ns, check=False)
            shutil.rmtree(Path("/etc/netns") / ns, ignore_errors=True)
        self.made.clear()

    def routes(self, host: str) -> list[str]:
        return _ip("-n", self.ns[host], "-4", "route", "show").stdout.splitlines()

    def links(self, ns: str) -> set[str]:
        lines = _ip("-n", ns, "-o", "link", "show").stdout.splitlines()
        return {line.split(":")[1].strip().split("@")[0] for line in lines}

    def links_of_host(self) -> set[str]:
        """The root namespace's links (none of ours may be there)."""
        return {line.split(":")[1].strip().split("@")[0] for line in _ip("-o", "link", "show").stdout.splitlines()}

    def peers_of(self, host: str) -> set[str]:
        """The remote addresses of this namespace's established TCP connections."""
        out = subprocess.run(
            ["ip", "netns", "exec", self.ns[host], "ss", "-Htn", "state", "established"],
            capture_output=True,
            text=True,
            timeout=30,
        ).stdout
        return {line.split()[-1].rsplit(":", 1)[0] for line in out.splitlines() if line.strip()}


def _why_no_namespaces() -> str | None:
    if sys.platform != "linux":
        return "network namespaces are Linux's"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (CI and this machine run the tests as root)"
    if shutil.which("ip") is None or shutil.which("ss") is None:
        return "iproute2's ip and ss are not installed"
    return None


@pytest.fixture
@process_fixture
def hosts():
    why = _why_no_namespaces()
    if why is not None:
        pytest.skip(why)
    h = Hosts(f"corral{os.getpid()}")
    try:
        h.create({compose.ROUTER_SERVICE: "router"})
    except RuntimeError as exc:
        h.remove()
        pytest.skip(f"network namespaces cannot be made here: {exc}")
    try:
        yield h
    finally:
        h.remove()
        assert not any(Path("/run/netns", ns).exists() for ns in h.ns.values())


class Procs:
    """Processes started in namespaces, each logging to a file; stopped by PID."""

    def __init__(self, hosts: Hosts, logs: Path) -> None:
        self.hosts, self.logs = hosts, logs
        self.started: dict[str, subprocess.Popen] = {}

    def start(self, name: str, host: str, argv: list[str], *, script: Path | None = None) -> subprocess.Popen:
        """``corral ARGV`` in the host's namespace (``script``: that bash script, its ``corral``
        this interpreter's; it leads a process group of its own)."""
        log = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115  (the child's, for its life)
        corral = [sys.executable, "-m", "corral"]
        run = ["env", f"CORRAL={' '.join(corral)}", "bash", str(script)] if script is not None else [*corral, *argv]
        cmd = ["ip", "netns", "exec", self.hosts.ns[host], *run]
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        self.started[name] = proc
        return proc

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def logs_text(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)[-2000:]}" for n in self.started)

    def stop_all(self) -> None:
        """SIGTERM to each, SIGKILL to what is left after a grace period, wait for all."""
        for proc in self.started.values():
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
        for proc in self.started.values():
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(STOP_TIMEOUT_S)
            with contextlib.suppress(ProcessLookupError):  # (a script's children: its process group)
                os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture
def procs(hosts, tmp_path):
    p = Procs(hosts, tmp_path)
    try:
        yield p
    finally:
        p.stop_all()
        assert not any(pid_alive(proc.pid) for proc in p.started.values())


def _hand_commands(hosts: Hosts, swarm: str, runs: Path) -> dict[str, tuple[str, list[str]]]:
    """docs/machines.md's commands for machines by hand: name -> (host, argv after corral)."""
    router = f"tcp/{hosts.addr['router']}:{compose.ROUTER_PORT}"
    scen = str(PAPER)
    out = {"router": ("router", ["router", "--listen", router, "--swarm", swarm])}
    net = ["--swarm", swarm, "--connect", router]
    plant_listen = f"tcp/{hosts.addr['plant']}:0"
    out["recorder"] = ("plant", ["record", scen, *net, "--out", str(runs / "run.mcap")])
    for uid, host in AGENT_HOST.items():
        listen = f"tcp/{hosts.addr[host]}:0"
        out[f"agent-{uid}"] = (host, ["agent", scen, "--id", str(uid), *net, "--listen", listen, "--clock", "lockstep"])
    end = ["--duration", str(FLIGHT_S), "--summary-out", str(runs / "plant.json")]
    out["plant"] = ("plant", ["plant", scen, *net, "--listen", plant_listen, "--clock", "lockstep", *end])
    return out


def _compose_commands(swarm: str, runs: Path) -> dict[str, tuple[str, list[str]]]:
    """The compose file's commands (``corral compose --clock lockstep``), the router's being
    ``corral router`` on the address the name ``router`` resolves to."""
    doc = compose.document(
        load(PAPER), PAPER, out_dir=ROOT, swarm=swarm, clock="lockstep", duration_s=FLIGHT_S, links="auto"
    )
    listen = f"tcp/0.0.0.0:{compose.ROUTER_PORT}"
    out = {"router": ("router", ["router", "--listen", listen, "--swarm", swarm])}
    host_of = {"plant": "plant", "recorder": "plant", "dashboard": "plant"}
    for name, service in doc["services"].items():
        if name not in (compose.ROUTER_SERVICE, "dashboard"):
            host = host_of.get(name) or AGENT_HOST[int(name.split("-")[1])]
            out[name] = (host, _on_host(service["command"], TOPOLOGIES, runs))
    out["plant"] = out.pop("plant")  # started last, as corral up does
    return out


def _fly(procs: Procs, commands: dict[str, tuple[str, list[str]]], recording: Path, before_plant) -> float:
    """Start every process in its namespace, the router first, the plant once the recorder
    has opened its file and ``before_plant()`` holds; wait for the plant's end, after which
    every process but the router leaves by itself (the plant ended the run; exit 0). The
    wall time from the router's start."""
    t0 = time.perf_counter()
    host, argv = commands["router"]
    router = procs.start("router", host, argv)
    wait_for(lambda: "corral router listening" in procs.log("router") or router.poll() is not None, what="the router")
    assert router.poll() is None, procs.log("router")
    for name, (host, argv) in commands.items():
        if name not in ("router", "plant"):
            procs.start(name, host, argv)
    wait_for(lambda: recording.exists() or any(p.poll() is not None for p in procs.started.values()))
    before_plant()
    host, argv = commands["plant"]
    plant = procs.start("plant", host, argv)
    try:
        code = plant.wait(RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise AssertionError("the plant did not finish\n" + procs.logs_text()) from None
    wall_s = time.perf_counter() - t0
    assert code == 0, procs.logs_text()
    others = {n: p for n, p in procs.started.items() if n not in ("plant", "router")}
    wait_for(lambda: all(p.poll() is not None for p in others.values()), timeout_s=3.0, what="all gone after the plant")
    ended = "the plant ended its run (duration)"
    left = {n: p.returncode for n, p in others.items() if p.returncode != 0 or ended not in procs.log(n)}
    assert not left, (left, procs.logs_text())
    return wall_s


def _assert_isolated(hosts: Hosts) -> None:
    """Only the namespaces' subnet is routable from them, and the host has none of their links."""
    for host in HOSTS:
        routes = hosts.routes(host)
        assert routes and not any(r.startswith("default") for r in routes), routes
        assert all(ipaddress.ip_network(r.split()[0]).subnet_of(SUBNET) for r in routes), routes
        assert hosts.links(hosts.ns[host]) == {"lo", "eth0"}
    assert hosts.links(hosts.switch) == {"lo", "br0", *(f"port{k}" for k in range(1, len(HOSTS) + 1))}
    assert not {"br0", "port1", "port2", "port3", "port4"} & hosts.links_of_host()


@pytest.mark.parametrize("how", ["by-hand", "compose"])
@pytest.mark.process
def test_a_swarm_over_four_namespaces_flies_as_on_one_machine(how, hosts, procs, tmp_path):
    _assert_isolated(hosts)
    runs = tmp_path / "runs"
    runs.mkdir()
    swarm = f"multihost-{how}"
    commands = _hand_commands(hosts, swarm, runs) if how == "by-hand" else _compose_commands(swarm, runs)
    if how == "by-hand":  # exactly docs/machines.md's flags: --connect the router, --listen this host
        assert all(
            "--connect" in argv and "tcp/10.77.0.1:7447" in argv for n, (_, argv) in commands.items() if n != "router"
        )
    recorder = commands["recorder"][1]
    recording = Path(recorder[recorder.index("--out") + 1])
    # the agents' peers link directly across the namespaces, before the plant (which joins them) starts
    a, b, router = hosts.addr["agents-a"], hosts.addr["agents-b"], hosts.addr["router"]

    def linked() -> None:  # a: agents 1 and 2 link to each other, to 3 and 4 in b, and to the router
        wait_for(
            lambda: hosts.peers_of("agents-a") == {a, b, router} == hosts.peers_of("agents-b"),
            what="the agents linked across the namespaces",
        )

    wall_s = _fly(procs, commands, recording, linked)

    distributed = json.loads((runs / "plant.json").read_text())
    local = run(load(PAPER), plant="mujoco", duration_s=FLIGHT_S)
    worst = max(
        abs(x - y)
        for uid, uav in local.uav.items()
        for x, y in zip(distributed["uav"][uid]["final_position_m"], uav.final_position_m)
    )
    print(f"{how}: {FLIGHT_S} s of lockstep flight over namespaces in {wall_s:.2f} s wall; worst |dp| {worst:.3g} m")
    assert worst == 0.0  # one machine, one run: bit for bit
    assert distributed["sim_time_s"] == pytest.approx(FLIGHT_S)

    procs.stop_all()  # (the recorder closed its file when the plant ended the run)
    records = list(rec.read(recording))
    ticks = range(round(FLIGHT_S * load(PAPER).clock.control_rate_hz))
    for kind in ("state", "share", "cmd"):  # every UAV's every tick, through the router to a client
        missing = {(i, k) for i in load(PAPER).ids for k in ticks} - {
            (r.uav_id, r.message.tick) for r in records if r.kind == kind
        }
        assert not missing, (kind, len(missing), min(missing))


# -- a swarm over four hosts: a router each, meshed, a plant shard and agents each -----------


def _mesh_commands(hosts: Hosts, swarm: str, scenario: Path, n: int, runs: Path, flight_s: float) -> dict:
    """What ``corral compose --hosts`` writes for the four hosts (corral/up/hosts.py, the
    commands of docs/machines.md): on host k its router (linked to the routers of the hosts
    before it: a full mesh), plant shard k of four and the agents of shard k's UAVs, clients
    of their host's router only."""
    parts = host_commands(
        load(scenario),
        str(scenario),
        [hosts.addr[h] for h in HOSTS],
        swarm=swarm,
        duration_s=flight_s,
        runs_dir=str(runs),
    )
    assert [len(p.uav_ids) for p in parts] == [len(shard_range(n, k, len(HOSTS))) for k in range(len(HOSTS))]
    out: dict[str, tuple[str, list[str]]] = {}
    for part, host in zip(parts, HOSTS):
        for name, argv in part.commands.items():
            key = f"{name}-{part.index}" if name in ("router", "plant") else name
            out[key] = (host, argv)
    return out


def _fly_mesh(hosts: Hosts, procs: Procs, commands: dict, timeout_s: float, stragglers: bool = False) -> float:
    """The routers first (each listening), then the agents, the shards, the lead last; until
    the lead's end, after which every process but the routers leaves by itself, exit 0 (with
    ``stragglers``: every one that left, exit 0; one still waiting 30 s on is named and ended
    by the test). The wall time."""
    t0 = time.perf_counter()
    for name in [n for n in commands if n.startswith("router-")]:
        router = procs.start(name, *commands[name])
        wait_for(lambda n=name, r=router: "listening" in procs.log(n) or r.poll() is not None, what=name)
        assert router.poll() is None, procs.log(name)
    wait_for(  # the mesh: every host's namespace holds TCP links to the other three routers
        lambda: all(hosts.peers_of(h) >= {hosts.addr[o] for o in HOSTS if o != h} for h in HOSTS), what="the mesh"
    )
    order = [n for n in commands if n.startswith("agent-")] + [f"plant-{k}" for k in range(len(HOSTS) - 1, -1, -1)]
    for name in order:
        procs.start(name, *commands[name])
    try:
        code = procs.started["plant-0"].wait(timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError("the lead plant did not finish\n" + procs.logs_text()) from None
    wall_s = time.perf_counter() - t0
    assert code == 0, procs.logs_text()
    others = {n: p for n, p in procs.started.items() if not n.startswith("router-") and n != "plant-0"}
    try:
        wait_for(lambda: all(p.poll() is not None for p in others.values()), timeout_s=30.0, what="all gone")
    except AssertionError:
        if not stragglers:
            raise
    waiting = sorted(n for n, p in others.items() if p.poll() is None)
    if waiting:  # (the known gap: over the mesh at 256 some agents hear the token go but not the end)
        assert all(n.startswith("agent-") for n in waiting), waiting
        print(f"still waiting for the plant 30 s after its end (ended by the test): {', '.join(waiting)}")
    assert all(p.returncode == 0 for p in others.values() if p.poll() is not None), procs.logs_text()
    return wall_s


def _assert_mesh_flies_as_sim(
    hosts: Hosts, procs: Procs, tmp_path: Path, n: int, flight_s: float, timeout_s: float, stragglers: bool = False
):
    scenario = tmp_path / f"mesh-{n}.toml"
    scenario.write_text(scenario_text(n, name=f"mesh-{n}", duration_s=flight_s))
    runs = tmp_path / "runs"
    runs.mkdir()
    commands = _mesh_commands(hosts, f"mesh-{n}", scenario, n, runs, flight_s)
    wall_s = _fly_mesh(hosts, procs, commands, timeout_s, stragglers)
    for host in HOSTS:  # each host's processes link to its own router; across hosts only the routers
        assert hosts.peers_of(host) <= {hosts.addr[h] for h in HOSTS}
    distributed = json.loads((runs / "plant.json").read_text())
    local = run(load(scenario), plant="mujoco", duration_s=flight_s)
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m), uid  # bit for bit
    assert distributed["outcome"]["final_spread_m"] == local.final_spread_m
    for k in range(1, len(HOSTS)):
        assert json.loads((runs / f"plant-shard-{k}.json").read_text())["counts"]["late_ticks"] == 0
    print(
        f"{n} UAVs over {len(HOSTS)} hosts: {flight_s} s of lockstep flight in {wall_s:.1f} s wall (start-up included)"
    )


@pytest.mark.process
def test_a_swarm_over_four_hosts_each_with_its_router_shard_and_agents_flies_as_sim(hosts, procs, tmp_path):
    """16 UAVs, four a host: about 15 s here."""
    _assert_isolated(hosts)
    _assert_mesh_flies_as_sim(hosts, procs, tmp_path, 16, flight_s=2.0, timeout_s=RUN_TIMEOUT_S)


@pytest.mark.process
def test_the_scripts_of_corral_compose_hosts_fly_as_sim_one_a_namespace(hosts, procs, tmp_path):
    """``corral compose --hosts`` for 16 UAVs over the four namespaces, each host's script run
    in its namespace as written (the lead's last, as docs/machines.md says): every script
    ends 0 once its shard has, and lockstep equals ``corral sim`` bit for bit."""
    scenario, out, runs = tmp_path / "hosts-16.toml", tmp_path / "scripts", tmp_path / "runs"
    scenario.write_text(scenario_text(16, name="hosts-16", duration_s=2.0))
    addresses = ",".join(hosts.addr[h] for h in HOSTS)
    argv = ["compose", str(scenario), "--hosts", addresses, "--out-dir", str(out), "--runs-dir", str(runs)]
    assert cli.main(argv) == 0
    runs.mkdir()
    for k in reversed(range(len(HOSTS))):
        script = out / f"host-{k}.sh"
        assert os.access(script, os.X_OK) and f"host {k} of 4 ({hosts.addr[HOSTS[k]]})" in script.read_text()
        procs.start(f"host-{k}", HOSTS[k], [], script=script)
    for k in range(len(HOSTS)):
        try:
            code = procs.started[f"host-{k}"].wait(RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"host {k}'s script did not end\n" + procs.logs_text()) from None
        assert code == 0, procs.logs_text()
    distributed = json.loads((runs / "plant.json").read_text())
    local = run(load(scenario), plant="mujoco", duration_s=2.0)
    for uid, uav in local.uav.items():
        assert distributed["uav"][uid]["final_position_m"] == list(uav.final_position_m), uid  # bit for bit
    for k in range(1, len(HOSTS)):
        assert json.loads((runs / f"plant-shard-{k}.json").read_text())["counts"]["late_ticks"] == 0


def test_corral_compose_hosts_refuses_what_it_cannot_place(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(scenario_text(3, name="s"))
    for argv, flag, why in [
        (["--hosts", "10.0.0.1,10.0.0.2,10.0.0.3,10.0.0.4"], "--hosts", "4 hosts for 3 UAVs"),
        (["--hosts", "10.0.0.1,10.0.0.1"], "--hosts", "each host once"),
        (["--hosts", "10.0.0.1", "--clock", "realtime"], "--clock", "lockstep only"),
    ]:
        assert cli.main(["compose", str(scenario), *argv, "--out-dir", str(tmp_path / "o")]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert f"argument {flag}" in err and why in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.process
def test_256_uavs_over_four_hosts_fly_as_sim(hosts, procs, tmp_path):
    """256 UAVs, 64 a host (each its router, its plant shard and 64 agents): about 60-90 s here
    (most of it the agents' start-up on two cores; 0.5 s of flight). A known gap, reported: at
    this size some agents by hand hear the lead's token go but not its end over the mesh, and
    wait on their --plant-silence-s; the test names and ends them (at 16 UAVs every process
    must leave by itself, exit 0)."""
    _assert_mesh_flies_as_sim(hosts, procs, tmp_path, 256, flight_s=0.5, timeout_s=900.0, stragglers=True)

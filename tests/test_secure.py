"""Secure mode (docs/security.md) on real processes: a real ``corral router`` with users and
the generated ACL, real credentials, ``corral up --secure`` swarms on 127.0.0.1.

- no credentials or a wrong password: ``zenoh.open`` fails;
- agent 1's credentials reach the plant on ``uav/1/cmd`` and not on ``uav/2/cmd``;
- an impostor with agent 1's credentials putting commands and shares for UAV 2 during a
  secure lockstep flight changes nothing (to 1e-9), and the secure flight equals the
  insecure one (the ACL stops nothing legitimate); credential files are 0600;
- TLS: a client with the CA connects and data flows, without it the link fails;
  ``corral up --secure --tls`` flies;
- the generated ACL itself (pure).
"""

from __future__ import annotations

import json
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from corral import keys
from corral.acl import access_control, allows
from corral.codec import decoder, encode
from corral.messages import Share, State, TorqueCommand
from corral.net.secure import ACL_FILE, USERS_FILE, credential_path, secure_router_config, write_secrets
from corral.net.session import client_config, free_port, session_config

from conftest import TOPOLOGIES, process_fixture
from procs import TIMEOUT_S, wait_for

PAPER = TOPOLOGIES / "paper-sim.toml"
SWARM = "sec"
DURATION_S = "3"


def corral(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "corral", *args], **kw)


def start_router(*args: str) -> subprocess.Popen:
    """``corral router ARGS`` once it says it listens."""
    proc = corral("router", "--swarm", SWARM, *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line: list[str] = []
    ready = threading.Event()
    threading.Thread(target=lambda: (line.append(proc.stdout.readline()), ready.set()), daemon=True).start()
    assert ready.wait(TIMEOUT_S) and line[0].startswith("corral router listening"), proc.stderr.read()
    return proc


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def private(path: Path) -> bool:
    return stat.S_IMODE(path.stat().st_mode) == 0o600


@pytest.fixture(scope="module")
@process_fixture
def secure_router(tmp_path_factory):
    """A router with the users and ACL that ``corral credentials`` writes for paper-sim."""
    d = tmp_path_factory.mktemp("secure")
    assert (
        subprocess.run(
            [sys.executable, "-m", "corral", "credentials", str(PAPER), "--swarm", SWARM, "--out", str(d)],
            capture_output=True,
            timeout=TIMEOUT_S,
        ).returncode
        == 0
    )
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = start_router("--listen", endpoint, "--users", str(d / USERS_FILE), "--acl", str(d / ACL_FILE))
    yield endpoint, d
    stop(proc)


@pytest.mark.process
def test_no_credentials_or_a_wrong_password_is_refused(secure_router):
    endpoint, d = secure_router
    with pytest.raises(zenoh.ZError):
        zenoh.open(client_config(endpoint))
    wrong = d / "wrong.json"
    wrong.write_text(json.dumps({"user": "agent-1", "password": "not-the-password"}))
    with pytest.raises(zenoh.ZError):
        zenoh.open(client_config(endpoint, credentials=wrong))
    with zenoh.open(client_config(endpoint, credentials=credential_path(d, "agent", 1))):
        pass  # the right one opens
    assert private(d / USERS_FILE) and all(private(p) for p in (d / "credentials").iterdir())


def test_agent_1_credentials_reach_the_plant_on_its_own_command_key_only(secure_router):
    endpoint, d = secure_router
    got: list[str] = []
    sentinel = threading.Event()
    with (
        zenoh.open(client_config(endpoint, credentials=credential_path(d, "plant", 0))) as plant,
        zenoh.open(client_config(endpoint, credentials=credential_path(d, "agent", 1))) as agent,
    ):

        def on_cmd(sample: zenoh.Sample) -> None:
            got.append(str(sample.key_expr))
            if str(sample.key_expr) == keys.cmd(SWARM, 1):
                sentinel.set()

        for i in (1, 2):  # as the plant does: one subscriber per UAV
            plant.declare_subscriber(keys.cmd(SWARM, i), on_cmd)
        pub1, pub2 = agent.declare_publisher(keys.cmd(SWARM, 1)), agent.declare_publisher(keys.cmd(SWARM, 2))
        for _ in range(100):  # the subscription reaches the agent's side asynchronously
            pub2.put(b"forged")  # denied at the router, always sent before the allowed one
            pub1.put(b"own")
            if sentinel.wait(0.1):
                break
    assert sentinel.is_set() and set(got) == {keys.cmd(SWARM, 1)}


def test_the_dashboard_sees_the_tokens_and_only_the_supervisor_answers_edits(secure_router):
    endpoint, d = secure_router

    def open_as(role: str, ident: int = 0) -> zenoh.Session:
        return zenoh.open(client_config(endpoint, credentials=credential_path(d, role, ident)))

    with open_as("dashboard") as dash, open_as("agent", 1) as agent, open_as("edit") as edit:
        seen: set[str] = set()
        both = threading.Event()

        def on_token(sample: zenoh.Sample) -> None:
            seen.add(keys.relative(SWARM, str(sample.key_expr)))
            if {"alive/agent/1", "wire/4/1"} <= seen:
                both.set()

        live = dash.liveliness()
        live.declare_subscriber(keys.alive(SWARM, "*", "*"), on_token, history=True)
        live.declare_subscriber(keys.wire(SWARM, "*", "*"), on_token, history=True)
        # agent 1 posing as the supervisor: its queryable on config/edit is never asked (declared
        # before its tokens on the same link, so the router has it once the dashboard sees them)
        agent.declare_queryable(keys.edit(SWARM), lambda q: q.reply(keys.edit(SWARM), b'{"forged": true}'))
        agent.liveliness().declare_token(keys.alive(SWARM, "agent", 1))
        agent.liveliness().declare_token(keys.wire(SWARM, 4, 1))
        agent.liveliness().declare_token(keys.alive(SWARM, "plant", 0))  # not its token: denied
        assert both.wait(TIMEOUT_S) and "alive/plant/0" not in seen
        assert [r for r in edit.get(keys.edit(SWARM), payload=b"{}", timeout=1.0) if r.ok is not None] == []
        with open_as("supervisor") as sup:
            sup.declare_queryable(keys.edit(SWARM), lambda q: q.reply(keys.edit(SWARM), b"ok"))
            replies: list[bytes] = []
            wait_for(
                lambda: (
                    replies.extend(
                        r.ok.payload.to_bytes() for r in edit.get(keys.edit(SWARM), timeout=0.5) if r.ok is not None
                    )
                    or replies
                ),
                what="the supervisor's reply",
            )
            assert set(replies) == {b"ok"}


class Impostor:
    """A client with agent 1's credentials that, until stopped, puts zero-thrust commands
    and far-off shares for UAV 2 stamped with the ticks it sees on agent 1's state."""

    def __init__(self, router: str, credentials: Path) -> None:
        self.session = zenoh.open(client_config(router, credentials=credentials))
        self.tick, self.sent = 0, 0
        self.stop = threading.Event()
        decode = decoder(State)
        self.session.declare_subscriber(keys.state(SWARM, 1), lambda s: self._seen(decode(s.payload.to_bytes())))
        self.thread = threading.Thread(target=self._attack, daemon=True)
        self.thread.start()

    def _seen(self, state: State) -> None:
        self.tick = max(self.tick, state.tick)

    def _attack(self) -> None:
        cmd = self.session.declare_publisher(keys.cmd(SWARM, 2))
        share = self.session.declare_publisher(keys.share(SWARM, 2))
        while not self.stop.is_set():
            for tick in (self.tick, self.tick + 1):
                cmd.put(encode(TorqueCommand(tick, 0.0, (0.0, 0.0, 0.0))))
                share.put(encode(Share(tick, tick * 0.01, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 0.0, 0.0)))
                self.sent += 2
            self.stop.wait(0.002)  # pacing only

    def close(self) -> None:
        self.stop.set()
        self.thread.join(TIMEOUT_S)
        self.session.close()


def fly(tmp: Path, *flags: str, attack: bool = False) -> tuple[dict, Path, int]:
    """A lockstep ``corral up --headless`` of paper-sim for 3 s: its summary, run dir and,
    with ``attack``, how many messages the impostor put (0 without)."""
    run_dir = tmp / "run"
    summary = tmp / "summary.json"
    up = corral(
        "up", str(PAPER), "--headless", "--duration", DURATION_S, "--swarm", SWARM, "--run-dir", str(run_dir),
        "--summary", str(summary), *flags, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    impostor = None
    try:
        if attack:
            wait_for(lambda: (run_dir / "run.json").exists() or up.poll() is not None, what="run.json")
            router = json.loads((run_dir / "run.json").read_text())["router"]
            impostor = Impostor(router, credential_path(run_dir, "agent", 1))
            started = time.monotonic()
            wait_for(lambda: up.poll() is not None and time.monotonic() - started >= 3.0, 120.0, "the flight")
        _, err = up.communicate(timeout=120)
    finally:
        if impostor is not None:
            impostor.close()
        if up.poll() is None:
            up.kill()
            up.communicate()
    assert up.returncode == 0, err
    if impostor is not None:
        assert impostor.tick > 0 and impostor.sent > 100  # it saw the flight and put all along
    return json.loads(summary.read_text()), run_dir, impostor.sent if impostor else 0


def finals(summary: dict) -> dict[str, list[float]]:
    return {uid: uav["final_position_m"] for uid, uav in summary["uav"].items()}


def assert_same(a: dict, b: dict) -> None:
    fa, fb = finals(a), finals(b)
    assert fa.keys() == fb.keys()
    for uid in fa:
        assert max(abs(x - y) for x, y in zip(fa[uid], fb[uid])) <= 1e-9, uid


@pytest.mark.process
def test_an_impostor_with_agent_1_credentials_changes_nothing_and_secure_flies_as_insecure(tmp_path):
    for name in ("calm", "attacked", "plain"):
        (tmp_path / name).mkdir()
    calm, run_dir, _ = fly(tmp_path / "calm", "--secure")
    attacked, _, sent = fly(tmp_path / "attacked", "--secure", attack=True)
    plain, _, _ = fly(tmp_path / "plain")
    assert calm["sim_time_s"] == pytest.approx(float(DURATION_S)) and calm["failures"] == []
    assert_same(attacked, calm)  # UAV 2 (and every other) to 1e-9 under the impostor's puts
    assert_same(calm, plain)  # the ACL stops nothing the swarm needs
    info = json.loads((run_dir / "run.json").read_text())
    assert info["secure"] and info["links"] == "routed"  # secure mode: clients of the router only
    creds = run_dir / "credentials"
    assert stat.S_IMODE(creds.stat().st_mode) == 0o700
    assert len(list(creds.iterdir())) == 4 + 5 and all(private(p) for p in creds.iterdir())
    assert private(run_dir / USERS_FILE)
    assert sent > 0


@pytest.mark.process
def test_tls_with_the_ca_connects_and_without_it_fails(tmp_path):
    out = tmp_path / "certs"
    assert (
        subprocess.run(
            [sys.executable, "-m", "corral", "certs", "--out", str(out)], capture_output=True, timeout=TIMEOUT_S
        ).returncode
        == 0
    )
    assert private(out / "ca-key.pem") and private(out / "router-key.pem")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_router(
        "--listen", endpoint, "--tls-cert", str(out / "router.pem"), "--tls-key", str(out / "router-key.pem")
    )
    try:
        with pytest.raises(zenoh.ZError):
            zenoh.open(client_config(endpoint))  # the router's certificate is not trusted
        plain = session_config(mode="client", connect=[f"tcp/127.0.0.1:{endpoint.rsplit(':', 1)[1]}"])
        with pytest.raises(zenoh.ZError):
            zenoh.open(plain)  # nor is plain TCP served there
        ca = out / "ca.pem"
        with zenoh.open(client_config(endpoint, tls_ca=ca)) as a, zenoh.open(client_config(endpoint, tls_ca=ca)) as b:
            heard = threading.Event()
            b.declare_subscriber(keys.state(SWARM, 1), lambda s: heard.set(), allowed_origin=zenoh.Locality.REMOTE)
            for _ in range(100):
                a.put(keys.state(SWARM, 1), b"x")
                if heard.wait(0.1):
                    break
            assert heard.is_set()
    finally:
        stop(router)


@pytest.mark.process
def test_secure_tls_swarm_flies(tmp_path):
    summary, run_dir, _ = fly(tmp_path, "--secure", "--tls")
    info = json.loads((run_dir / "run.json").read_text())
    assert info["router"].startswith("tls/127.0.0.1:") and info["tls_ca"]
    assert summary["sim_time_s"] == pytest.approx(float(DURATION_S)) and summary["failures"] == []


# -- credentials fail fast, by name (docs/security.md's recipe by hand) ---------------------------
FAIL_S = 5.0  # a credential that cannot log in is said within this, in every mode: never a hang


@pytest.fixture(scope="module")
@process_fixture
def secure_tls_router(tmp_path_factory):
    """docs/security.md's router by hand: ``corral credentials``, ``corral certs``, a ``tls/``
    router with the users and the ACL; (its endpoint, the secrets' folder)."""
    d = tmp_path_factory.mktemp("secure-tls")
    for argv in (["credentials", str(PAPER), "--swarm", SWARM, "--out", str(d)], ["certs", "--out", str(d / "certs")]):
        done = subprocess.run([sys.executable, "-m", "corral", *argv], capture_output=True, timeout=TIMEOUT_S)
        assert done.returncode == 0, done.stderr
    endpoint = f"tls/127.0.0.1:{free_port()}"
    proc = start_router(
        "--listen", endpoint, "--users", str(d / USERS_FILE), "--acl", str(d / ACL_FILE),
        "--tls-cert", str(d / "certs" / "router.pem"), "--tls-key", str(d / "certs" / "router-key.pem"),
    )  # fmt: skip
    yield endpoint, d
    stop(proc)


def agent_by_hand(endpoint: str, *flags: str) -> tuple[int, str, float]:
    """``corral agent`` of paper-sim, started by hand against ``endpoint``: its exit code,
    stderr and wall seconds (killed, and failed, after 3 FAIL_S: a hang)."""
    t0 = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "corral", "agent", str(PAPER), "--swarm", SWARM, "--connect", endpoint, *flags],
        capture_output=True,
        text=True,
        timeout=3 * FAIL_S,
    )
    return done.returncode, done.stderr, time.monotonic() - t0


def said_in_one_line(err: str, *names: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert ".rs:" not in err and ".cargo" not in err, err  # never a Rust source path
    assert err.startswith("corral agent: error: "), err
    for name in names:
        assert name in err, (name, err)
    return err


@pytest.mark.parametrize("mode", ["peer", "client"])
@pytest.mark.process
def test_a_ca_without_credentials_or_another_uav_s_credentials_is_bad_input_naming_the_flags(mode, secure_tls_router):
    """The recipe's hangs: ``--tls-ca`` without ``--credentials`` (peer: silent until killed;
    client: a ZError with a Rust path), ``--id 2`` with ``agent-1.json`` (silent in both)."""
    endpoint, d = secure_tls_router
    ca = str(d / "certs" / "ca.pem")
    code, err, took_s = agent_by_hand(endpoint, "--id", "3", "--mode", mode, "--tls-ca", ca)
    assert code == 2 and took_s < FAIL_S, (code, took_s, err)
    said_in_one_line(err, "argument --tls-ca: needs --credentials")
    agent_1 = str(credential_path(d, "agent", 1))
    code, err, took_s = agent_by_hand(endpoint, "--id", "2", "--mode", mode, "--credentials", agent_1, "--tls-ca", ca)
    assert code == 2 and took_s < FAIL_S, (code, took_s, err)
    said_in_one_line(err, "argument --credentials: ", "agent-1", "--id 2", "agent-2")


@pytest.mark.parametrize("mode", ["peer", "client"])
@pytest.mark.process
def test_a_login_the_router_refuses_is_one_line_naming_the_flag_within_5_s(mode, secure_tls_router, secure_router):
    """What only the router can tell, found by connecting: a wrong password, a CA that did not
    sign the router's certificate, no credentials at all for a secure router on plain tcp/
    (peer: silent before); and a router that is not there. Exit 1, one line, under 5 s."""
    endpoint, d = secure_tls_router
    ca, wrong = str(d / "certs" / "ca.pem"), d / f"wrong-{mode}.json"
    wrong.write_text(json.dumps({"user": "agent-3", "password": "not-the-password"}))
    mine = str(credential_path(d, "agent", 3))
    nobody = f"tcp/127.0.0.1:{free_port()}"
    cases = [
        (endpoint, ["--credentials", str(wrong), "--tls-ca", ca], ("refused the login of agent-3", "--credentials")),
        (endpoint, ["--credentials", mine, "--tls-ca", str(d / "certs" / "router.pem")], ("--tls-ca",)),
        (secure_router[0], [], ("refused this session", "--credentials")),
        (nobody, ["--credentials", mine], ("nothing answers at " + nobody, "--router")) if mode == "client" else None,
    ]
    for where, flags, names in filter(None, cases):
        code, err, took_s = agent_by_hand(where, "--id", "3", "--mode", mode, *flags)
        assert code == 1 and took_s < FAIL_S, (flags, code, took_s, err)
        said_in_one_line(err, *names)


@pytest.mark.process
def test_a_peer_with_the_right_login_opens_and_links(secure_tls_router):
    """The check that finds a refused peer does not refuse a good one: linked at once."""
    from corral.net.connect import open_session
    from corral.net.session import ZenohOptions, zenoh_config

    endpoint, d = secure_tls_router
    mine, ca = str(credential_path(d, "agent", 3)), str(d / "certs" / "ca.pem")
    options = ZenohOptions(connect=(endpoint,), mode="peer", credentials=mine, tls_ca=ca)
    t0 = time.monotonic()
    with open_session(zenoh_config(options, default_mode="peer")) as session:
        assert list(session.info.routers_zid())
    assert time.monotonic() - t0 < 1.0


# -- the generated ACL (pure) ----------------------------------------------------------------
IDS = [1, 2, 3, 4]
ACL = access_control(SWARM, IDS)


def test_agent_i_may_put_on_its_own_keys_and_on_no_other_agent_s():
    for i in IDS:
        me = f"agent-{i}"
        for key in (keys.share(SWARM, i), keys.cmd(SWARM, i), keys.status(SWARM, "agent", i)):
            assert allows(ACL, me, "put", "ingress", key), (me, key)
        for j in IDS:
            if j != i:
                for key in (keys.share(SWARM, j), keys.cmd(SWARM, j), keys.status(SWARM, "agent", j)):
                    assert not allows(ACL, me, "put", "ingress", key), (me, key)
                assert allows(ACL, me, "liveliness_token", "ingress", keys.wire(SWARM, j, i))
                assert not allows(ACL, me, "liveliness_token", "ingress", keys.wire(SWARM, i, j))
                assert allows(ACL, me, "put", "egress", keys.share(SWARM, j))  # it hears any neighbour
        for key in (keys.state(SWARM, i), keys.config(SWARM), keys.run_control(SWARM)):
            assert not allows(ACL, me, "put", "ingress", key), (me, key)
        assert allows(ACL, me, "liveliness_token", "ingress", keys.alive(SWARM, "agent", i))
        assert not allows(ACL, me, "liveliness_token", "ingress", keys.alive(SWARM, "plant", 0))
        assert not allows(ACL, me, "declare_queryable", "ingress", keys.config(SWARM))


def test_only_the_supervisor_answers_edits_and_tools_only_read():
    users = ["supervisor-0", "plant-0", "recorder-0", "dashboard-0", "edit-0", *(f"agent-{i}" for i in IDS)]
    for user in users:
        mine = user == "supervisor-0"
        for edit in (keys.edit(SWARM), keys.link_fault(SWARM)):  # (fault/link refuses in a secure run: it is asked)
            assert allows(ACL, user, "declare_queryable", "ingress", edit) == mine, user
            assert allows(ACL, user, "reply", "ingress", edit) == mine, user
            assert allows(ACL, user, "query", "ingress", edit) == (user in ("dashboard-0", "edit-0")), user
        assert allows(ACL, user, "put", "ingress", keys.config(SWARM)) == mine, user
    for i in IDS:
        assert allows(ACL, "plant-0", "put", "ingress", keys.state(SWARM, i))
        assert not allows(ACL, "plant-0", "put", "ingress", keys.cmd(SWARM, i))
        for tool in ("recorder-0", "dashboard-0", "edit-0"):
            for key in (keys.state(SWARM, i), keys.share(SWARM, i), keys.cmd(SWARM, i)):
                assert not allows(ACL, tool, "put", "ingress", key)
    assert allows(ACL, "recorder-0", "declare_subscriber", "ingress", keys.everything(SWARM))
    assert not allows(ACL, "dashboard-0", "declare_subscriber", "ingress", keys.state(SWARM, 1))
    assert not allows(ACL, "nobody", "put", "ingress", keys.cmd(SWARM, 1))  # default deny
    assert not allows(ACL, "agent-1", "put", "ingress", keys.cmd("another-swarm", 1))


def test_the_router_s_config_holds_the_generated_acl_unchanged(tmp_path):
    """What ``corral credentials`` writes is what Zenoh's router parses: the ``access_control``
    read back from its ``zenoh.Config`` equals the generated ACL, rule for rule and subject
    for subject (Zenoh adds unset subject fields as null); a rule Zenoh does not know is
    refused rather than dropped, so a typo in the generator cannot silently open a key."""
    write_secrets(tmp_path, SWARM, IDS)
    conf = secure_router_config(zenoh.Config(), acl=tmp_path / ACL_FILE)
    parsed = json.loads(conf.get_json("access_control"))
    subjects = [{k: v for k, v in subject.items() if v is not None} for subject in parsed.pop("subjects")]
    assert subjects == ACL["subjects"]
    assert parsed == {k: v for k, v in ACL.items() if k != "subjects"}
    assert parsed["default_permission"] == "deny" and parsed["enabled"] is True
    wrong = json.loads((tmp_path / ACL_FILE).read_text())
    wrong["rules"][0]["permision"] = wrong["rules"][0].pop("permission")
    (tmp_path / "wrong.json").write_text(json.dumps(wrong))
    with pytest.raises(zenoh.ZError):
        secure_router_config(zenoh.Config(), acl=tmp_path / "wrong.json")

"""``corral up``: start the swarm as separate processes, hold the configuration, stop cleanly.

Starts (each a ``python -m corral ...`` child in its own session, so a terminal's Ctrl-C
reaches only the supervisor, which then stops them in order; each holds the supervisor's
lifeline, :mod:`corral.up.lifeline`, and ends by itself within about 2 s if the supervisor
dies, SIGKILL included):
router (unless ``--router`` names one), the dashboard (unless ``--headless``), the Foxglove
bridge (``--foxglove``), ROS 2 bridge (``--ros2``), plant, one agent per UAV, recorder (``--record``). Writes
``DIR/run.json`` (swarm id, router endpoint, every process's role, id and PID, recording
path, dashboard URL once it serves, with its token, which is in ``DIR/dashboard-token`` too;
both files 0600) and, at the end, the summary. Stops everything on SIGINT/SIGTERM or when
the plant finishes ``--duration``: SIGTERM, then SIGKILL after a grace period, and waits
for every child. Exits nonzero if any process failed (a nonzero exit, or death before
the end, unless injected). A child that dies is started again (``--restart on-failure``,
the default: with backoff, up to a limit; never the plant), and faults are injected into
children on request (the ``fault/process`` queryable): :mod:`corral.up.faults`; link faults
on any agent, live (the ``fault/link`` queryable): :mod:`corral.up.link_faults`.

It is the single writer of ``config``: it answers edit requests on ``config/edit`` (a
queryable; JSON in, JSON out), publishes every accepted version, and answers ``config``
queries with the version in force (for agents that start late).
Asks the plant's ``plant/states`` for the current positions when an offset edit needs
them for its box check (it does not subscribe to the states: that would put one more
receiver on every state of the loop, measured 12-25 % of lockstep speed at 4 UAVs).
Edits are handled one at a time on a thread of their own, not in Zenoh's callback,
because an offset edit itself queries the plant. It watches its children as OS
processes (exit codes), not through liveliness.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional

import msgspec
import zenoh

from corral import keys
from corral.acl import Ros2Access
from corral.codec import Rejected, encode, encode_json, json_decoder
from corral.config import Refused, apply_edit, check_offset_edit, initial_config, lengthened, paced_note
from corral.dashboard.page_token import TOKEN_ENV, TOKEN_FILE
from corral.exit_codes import EXIT_FLIGHT_FAILED
from corral.faults.edge import describe
from corral.faults.processes import DEFAULT_POLICY
from corral.flags.args import BadInput
from corral.flags.options import DASHBOARD_PORT
from corral.graph import Graph
from corral.messages import Config, Edit, EditReply, Lie, Pause, Reset, RunControl, SetOffset, Status
from corral.net.connect import open_session
from corral.net.plant_states import ask_states
from corral.net.receive import Counts
from corral.net.secure import ACL_FILE, USERS_FILE, credential_path, write_secrets
from corral.net.session import DEFAULT_ENDPOINT, client_config, free_port, routed
from corral.scenario import Scenario, adversary_problems, to_toml
from corral.sim.runner import write_summary
from corral.summary import PlantPart, RunSummary, ShardPart, with_outcome
from corral.theory.prediction import has_theory, predicted_consensus_beta, why_no_consensus
from corral.up import run_lock
from corral.up.child_output import first_line
from corral.up.children import READY_S, ROUTER_READY, Child, Children, watch_dashboard
from corral.up.faults import ProcessFaults
from corral.up.progress import RunProgress
from corral.up.run_dir import RunFile, RunProcess, write_private, write_run
from corral.validate import combined
from corral.verdict import judged


class UpOptions(msgspec.Struct, frozen=True, kw_only=True):
    """``corral up``'s options, built once from its command line (:mod:`corral.commands.up`)."""

    scenario_path: Path
    run_dir: Path
    swarm: str  # (corral.commands.up picks the default: the scenario's name and a random suffix)
    clock: str = "lockstep"
    duration_s: Optional[float] = None  # None: the scenario's
    router: Optional[str] = None  # an endpoint: the run's router is someone else's; None: ours
    record: Optional[Path] = None
    summary: Optional[Path] = None
    headless: bool = True
    dashboard_host: str = "127.0.0.1"
    dashboard_port: int = DASHBOARD_PORT
    dashboard_token: Optional[str] = None  # None: the page needs none (corral.commands.up: loopback only)
    links: str = "auto"  # peer | routed | auto (corral.net.session.routed)
    secure: bool = False
    tls: bool = False
    link_faults: dict[str, Any] = msgspec.field(default_factory=dict)  # target -> its LinkSettings
    restart: str = DEFAULT_POLICY
    plant_shards: int = 1  # plant processes, each a contiguous range of the UAVs (lockstep)
    foxglove_port: Optional[int] = None  # --foxglove: the bridge's port
    ros2_domain: Optional[int] = None  # --ros2: the ROS 2 bridge's domain
    ros2_edits: bool = False  # --ros2-edits: a secure run's bridge may send edits on (always, insecure)
    ros2_rmw: str = "zenoh"  # --ros2-rmw: zenoh (rmw_zenoh's wire) or dds (an rclpy node)
    changed_scenario: bool = False  # the command line changed the scenario: every process flies the run dir's copy


SCENARIO_FILE = "scenario.toml"  # in the run dir: the scenario as flown, when the command line changed it
STATES_QUERY_S = 2.0  # longest wait for the plant's states when an offset edit needs them
ROUTER_ATTEMPTS = 3


def free_endpoint(preferred: str = DEFAULT_ENDPOINT) -> str:
    """``preferred`` if its port is free on its host (port 0: any), else a free port on 127.0.0.1."""
    host, _, port = preferred.removeprefix("tcp/").rpartition(":")
    if int(port) != 0:
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Zenoh does: TIME_WAIT is free
            try:
                s.bind((host, int(port)))
                return preferred
            except OSError:
                pass
    return f"tcp/127.0.0.1:{free_port()}"


class Supervisor:
    """One ``corral up`` run: the configuration authority (edits, ``config``) and the run's
    life (its children, the wait, the stop, the summary). Constructing it starts nothing and
    writes nothing; :meth:`prepare` makes the run dir."""

    def __init__(self, options: UpOptions, scenario: Scenario) -> None:
        self.options = o = options
        self.scenario_path = Path(o.scenario_path)
        self.scenario = scenario
        self.clock = o.clock
        self.duration_s = scenario.duration_s if o.duration_s is None else o.duration_s
        self.swarm = o.swarm
        self.run_dir = Path(o.run_dir)
        self.own_router = o.router is None
        self.router = o.router or ""  # (ours: chosen by prepare)
        self.record = o.record
        self.children = Children(self.run_dir, self.write_run_json)
        self.dir_lock: Optional[run_lock.RunLock] = None  # (prepare takes it)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.config: Config = initial_config(self.scenario)
        self.positions: dict[int, tuple[float, float, float]] = {u.id: tuple(u.position) for u in self.scenario.uav}
        self.t_s = 0.0
        self.decode_edit = json_decoder(Edit)
        self.edit_queue: queue.Queue[zenoh.Query] = queue.Queue()
        self.counts = Counts()
        self._next_status = 0.0
        self.progress: Optional[RunProgress] = None  # (declared with the supervisor's session)
        self.headless = o.headless
        self.secure, self.tls = o.secure or o.tls, o.tls
        # every process a client of the router in secure mode, so that its ACL sees every message
        self.routed = self.secure or routed(o.links, len(scenario.uav))
        self.certs: dict[str, Path] = {}
        self.dashboard_url: Optional[str] = None  # the newest the dashboard said it serves
        self._dashboard_announced = False
        from corral.up.proxies import Proxies  # (--link-*: the link-fault proxies)

        self.proxies = Proxies(dict(o.link_faults), swarm=self.swarm, run_dir=self.run_dir)
        self._shut_down = False
        self.process_faults = ProcessFaults(  # fault/process requests, restarts (--restart)
            self.children,
            o.restart,
            swarm=self.swarm,
            stop=self.stop,
            counts=self.counts,
            router=lambda: self.router,
            own_router=self.own_router,
            record=o.record,
            on_dashboard_url=self._on_dashboard_url,
        )
        from corral.up.link_faults import LinkFaults  # (fault/link: live link faults on any agent)

        self.link_faults = LinkFaults(
            self.proxies,
            restart_with=self.process_faults.restart_with,
            start=self._start,
            running=lambda: {f"{c.role}/{c.ident}" for c in self.children},
            swarm=self.swarm,
            secure=self.secure,
            stop=self.stop,
            counts=self.counts,
        )

    def prepare(self) -> None:
        """The run dir, before anything starts: its lock first (:mod:`corral.up.run_lock`;
        :class:`~corral.up.run_lock.InUse` if another run holds it, and then nothing is
        written), the scenario as flown if the command line changed it, secure mode's secrets
        and certificates; and our router's endpoint."""
        self.dir_lock = run_lock.take(self.run_dir)
        self.children.hold_fds = (self.dir_lock.fd,)  # the dir stays ours until the last child ends
        if not self.headless and self.options.dashboard_token is not None:
            write_private(self.run_dir / TOKEN_FILE, self.options.dashboard_token + "\n")
        else:  # (an earlier run's, in a run dir named again)
            (self.run_dir / TOKEN_FILE).unlink(missing_ok=True)
        if self.options.changed_scenario:  # every process flies this file
            self.scenario_path = self.run_dir / SCENARIO_FILE
            self.scenario_path.write_text(to_toml(self.scenario))
        if self.own_router:
            self.router = free_endpoint()
        if self.secure:
            domain = self.options.ros2_domain
            ros2 = None if domain is None else Ros2Access(domain, edits=self.options.ros2_edits)
            write_secrets(self.run_dir, self.swarm, self.scenario.ids, ros2)
        if self.tls:
            from corral.net.certs import make_certs

            self.certs = make_certs(self.run_dir / "certs")  # names localhost and 127.0.0.1
            self.router = "tls/" + self.router.partition("/")[2]

    # -- processes ------------------------------------------------------------------
    def _corral(self, *args: str) -> list[str]:
        return [sys.executable, "-m", "corral", *args]

    def _start(self, role: str, ident: Any, *args: str) -> Child:
        return self.children.start(role, ident, self._corral(*args))

    def secure_args(self, role: str, ident: Any) -> list[str]:
        """The flags of a child's credential file and CA in secure mode (paths, no secret)."""
        if not self.secure:
            return []
        out = ["--credentials", str(credential_path(self.run_dir, role, ident))]
        return out + (["--tls-ca", str(self.certs["ca.pem"])] if self.tls else [])

    def session_config(self) -> zenoh.Config:
        """The supervisor's own client session (its credentials in secure mode)."""
        if not self.secure:
            return client_config(self.router)
        ca = self.certs["ca.pem"] if self.tls else None
        return client_config(self.router, credentials=credential_path(self.run_dir, "supervisor", 0), tls_ca=ca)

    def _router_args(self) -> list[str]:
        if not self.secure:
            return []
        out = ["--users", str(self.run_dir / USERS_FILE), "--acl", str(self.run_dir / ACL_FILE)]
        return out + (
            ["--tls-cert", str(self.certs["router.pem"]), "--tls-key", str(self.certs["router-key.pem"])]
            if self.tls
            else []
        )

    def start_router(self, attempts: int = ROUTER_ATTEMPTS) -> None:
        """Start our router on ``self.router``. Another ``corral up`` starting at the same
        moment may take the port between our check and the router's bind: then the router
        exits without its ready line, and we try again on a free port."""
        for _ in range(attempts):
            router = self._start(
                "router", 0, "router", "--listen", self.router, "--swarm", self.swarm, *self._router_args()
            )
            line = first_line(router.stdout, READY_S)
            if line is None:
                raise RuntimeError(f"the router did not start on {self.router}")
            if line.startswith(ROUTER_READY):
                return
            router.proc.wait(READY_S)
            self.children.forget(router)
            print(
                f"corral up: the router could not listen on {self.router}; trying another port",
                file=sys.stderr,
                flush=True,
            )
            self.router = free_endpoint("tcp/127.0.0.1:0")
            if self.tls:
                self.router = "tls/" + self.router.partition("/")[2]
        raise RuntimeError(f"the router did not start after {attempts} attempts (last: {self.router})")

    def start_all(self, session: zenoh.Session) -> None:
        """Every process but the router, on the supervisor's ``session`` (a client of it)."""
        scen = str(self.scenario_path)
        self.session = session
        common = ["--connect", self.router, "--swarm", self.swarm, "--clock", self.clock]
        if self.routed:  # plant and agents as clients of the router (corral/net/session.py says why)
            common += ["--mode", "client"]
        self._declare()
        self.proxies.start(self._start, self.router)  # before the processes whose links they carry
        if not self.headless:
            self._start_dashboard(scen)
        if self.options.foxglove_port is not None:  # the Foxglove bridge: a client off the loop, like the dashboard
            from corral.up.bridges import start_foxglove

            net = ["--connect", self.router, "--swarm", self.swarm]
            start_foxglove(self._start, net, scen, self.options.foxglove_port)
        if self.options.ros2_domain is not None:  # the ROS 2 bridge: a client off the loop, like the dashboard
            from corral.up.bridges import start_ros2

            net = ["--connect", self.router, "--swarm", self.swarm]
            net += self.secure_args("ros2", 0)
            # its user may not query config/edit (--secure), or anyone on the DDS network could (dds)
            if (self.secure or self.options.ros2_rmw == "dds") and not self.options.ros2_edits:
                net.append("--no-edits")
            start_ros2(self._start, net, scen, self.options.ros2_domain, self.router, self.options.ros2_rmw)
        for u in self.scenario.uav:
            counts = str(self.run_dir / f"agent-{u.id}.json")
            own = self.secure_args("agent", u.id)
            net = self.proxies.net_args(f"agent/{u.id}", common)
            self._start("agent", u.id, "agent", scen, "--id", str(u.id), *net, *own, "--counts-out", counts)
        if self.record is not None:
            net = self.proxies.net_args("recorder", ["--connect", self.router, "--swarm", self.swarm])
            self._start(
                "recorder", 0, "record", scen, *net, *self.secure_args("recorder", 0), "--out", str(self.record)
            )
        end = ["--duration", str(self.duration_s), "--summary-out", str(self.run_dir / "plant.json")]
        if self.record is not None:
            end.append("--await-recorder")  # the recording holds the run from tick 0
        shards = self.options.plant_shards
        if shards > 1:  # the shards first: the lead waits for their tokens before tick 0
            for k in range(1, shards):
                part = [
                    "--summary-out",
                    str(self.run_dir / f"plant-shard-{k}.json"),
                    "--duration",
                    str(self.duration_s),
                ]
                self._start("plant-shard", k, "plant", scen, *common, "--shard", str(k), "--shards", str(shards), *part)
            end += ["--shards", str(shards)]
        net = self.proxies.net_args("plant", common)
        self._start("plant", 0, "plant", scen, *net, *self.secure_args("plant", 0), *end)
        self.write_run_json()

    # -- dashboard (a client off the loop: its first stdout line is its URL) -------------------
    def _start_dashboard(self, scen: str) -> None:
        net = ["--connect", self.router, "--swarm", self.swarm, "--clock", self.clock]
        net = self.proxies.net_args("dashboard", net)
        page = ["--host", self.options.dashboard_host, "--port", str(self.options.dashboard_port)]
        token = self.options.dashboard_token  # (in its environment: ps shows a command line to every user)
        env = {TOKEN_ENV: token} if token is not None else {}
        argv = self._corral("dashboard", scen, *net, *self.secure_args("dashboard", 0), *page)
        child = self.children.start("dashboard", 0, argv + ([] if token is not None else ["--no-token"]), env=env)
        watch_dashboard(child, self._on_dashboard_url)

    def _on_dashboard_url(self, url: str) -> None:
        """The dashboard serves ``url`` (again, after a restart, maybe on another port)."""
        with self.lock:
            if url != self.dashboard_url:
                self.dashboard_url, self._dashboard_announced = url, False

    def _announce_dashboard(self) -> None:
        """Say the dashboard's URL once it serves, and again if a restart moved it."""
        with self.lock:
            url, say = self.dashboard_url, self.dashboard_url is not None and not self._dashboard_announced
            self._dashboard_announced = self._dashboard_announced or say
        if say:
            print(f"dashboard: {url}", file=sys.stderr, flush=True)
            self.write_run_json()

    def write_run_json(self) -> None:
        run = RunFile(
            swarm=self.swarm,
            scenario=str(self.scenario_path),
            router=self.router,
            clock=self.clock,
            links="routed" if self.routed else "peer",
            supervisor_pid=os.getpid(),
            processes=[RunProcess(c.role, c.ident, c.proc.pid) for c in self.children],
            recording=str(self.record) if self.record else None,
            failures=list(self.children.failures),
            restart=self.process_faults.policy,
            restarts=list(self.process_faults.restarts),
            dashboard_url=self.dashboard_url if self._dashboard_announced else None,
            dashboard_token=None if self.headless else self.options.dashboard_token,
            secure=self.secure,
            link_faults=self.proxies.run_links(),  # target -> its proxy (corral link)
            tls_ca=str(self.certs["ca.pem"]) if self.tls else None,
            edit_credentials=str(credential_path(self.run_dir, "edit", 0)) if self.secure else None,
        )
        write_run(self.run_dir, run)

    # -- zenoh ----------------------------------------------------------------------
    def _declare(self) -> None:
        s = self.session
        self.config_pub = s.declare_publisher(keys.config(self.swarm), congestion_control=zenoh.CongestionControl.BLOCK)
        self.run_pub = s.declare_publisher(
            keys.run_control(self.swarm), congestion_control=zenoh.CongestionControl.BLOCK
        )
        threading.Thread(target=self._edit_worker, name="edits", daemon=True).start()
        s.declare_queryable(keys.edit(self.swarm), self._on_edit)
        s.declare_queryable(keys.config(self.swarm), self._on_config_query)
        self.process_faults.declare(s)
        self.link_faults.declare(s)
        self.alive_token = s.liveliness().declare_token(keys.alive(self.swarm, "supervisor", 0))
        self.status_pub = s.declare_publisher(keys.status(self.swarm, "supervisor", 0))
        self.progress = RunProgress(s, self.swarm, self.scenario, self.duration_s, self.counts)  # (a terminal's)

    def _on_config_query(self, query: zenoh.Query) -> None:
        with self.lock:
            payload = encode(self.config)
        query.reply(keys.config(self.swarm), payload)

    def _on_edit(self, query: zenoh.Query) -> None:
        self.edit_queue.put(query)  # answered by _edit_worker (a callback must not block on a query)

    def _edit_worker(self) -> None:
        while True:
            query = self.edit_queue.get()
            try:
                reply = self.handle_edit(query.payload.to_bytes() if query.payload is not None else b"")
                query.reply(keys.edit(self.swarm), encode_json(reply))
            except Exception as exc:  # a broken link must not end the worker
                print(f"corral up: could not answer an edit: {exc}", file=sys.stderr, flush=True)
            finally:
                query.drop()

    def _refresh_positions(self) -> None:
        """The plant's current state of every UAV into ``positions`` and ``t_s`` (kept as they
        were if the plant does not answer within ``STATES_QUERY_S``)."""
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, counts=self.counts)
        with self.lock:
            for uid, st in zip(self.scenario.ids, states or ()):
                self.positions[uid] = st.pos_world_m
                self.t_s = max(self.t_s, st.t_s)

    def handle_edit(self, data: bytes) -> EditReply:
        """Decode one edit request, apply it if it is valid, and say what happened."""
        edit = self.decode_edit(data)
        if isinstance(edit, Rejected):
            self.counts.rejected(edit, keys.edit(self.swarm))
            return EditReply(False, f"malformed edit request: {edit.reason}", self.config.version)
        match edit:
            case Pause(paused=paused):
                self.run_pub.put(encode(RunControl(paused)))
                return EditReply(True, "paused" if paused else "resumed", self.config.version)
            case SetOffset():
                try:  # (before asking the plant for positions: a bad request costs no query)
                    check_offset_edit(edit, set(self.scenario.ids))
                except Refused as exc:
                    return EditReply(False, str(exc), self.config.version)
                self._refresh_positions()
            case Reset():
                self._refresh_positions()  # (the simulation time: the transitions' start)
            case Lie(adversary=adv):
                for name, reason in adversary_problems(adv, set(self.scenario.ids)):  # (no query for a bad one)
                    return EditReply(False, f"adversary {name}: {reason}", self.config.version)
                self._refresh_positions()  # (the simulation time: the live lie's start_s)
        with self.lock:
            try:
                new = apply_edit(
                    self.config, edit, scenario=self.scenario, positions_m=dict(self.positions), t_s=self.t_s
                )
            except Refused as exc:
                return EditReply(False, str(exc), self.config.version)
            paced = lengthened(edit, self.config, new)
            self.config = new
            self.config_pub.put(encode(new))
            self.progress.config(new)
        return EditReply(True, f"version {new.version}{paced_note(paced)}", new.version)

    # -- life -----------------------------------------------------------------------
    def wait(self) -> None:
        """Until the plant ends, a stop is asked, or a process dies."""
        plant = self.children.plant
        assert plant is not None, "start_all starts the plant"
        while not self.stop.is_set():
            plant = self.children.plant or plant
            if plant.proc.poll() is not None:
                break
            for c in self.children:  # (a copy: a restart replaces its child in the list)
                code = c.proc.poll()
                if code == 0 and c.role == "plant-shard":  # (a shard ends on the lead's end tick: the run's end)
                    c.expected_exit = True
                if code is not None and not c.expected_exit and c is not plant:
                    c.expected_exit = True
                    self.process_faults.exited(c, code)  # a failure unless injected; restarted per --restart
            self.process_faults.restart_due()
            self.stop.wait(0.1)
            self._announce_dashboard()
            self.progress.update()
            if time.monotonic() >= self._next_status:
                self._next_status = time.monotonic() + 1.0
                c = self.counts
                self.status_pub.put(
                    encode(Status("supervisor", 0, c.sent, c.received, c.malformed, self.t_s, self.config.version))
                )
        code = plant.proc.poll()
        if code not in (None, 0):
            self.children.failed(plant, code)

    def summary(self, wall_s: float) -> RunSummary:
        """The run's summary: the plant's part (``plant.json``) and every process's counts."""
        out = RunSummary(
            scenario=self.scenario.name,
            runner="up",
            plant="mujoco",
            clock=self.clock,
            n_uav=len(self.scenario.uav),
            predicted_consensus_beta_m=predicted_consensus_beta(self.scenario),
            swarm=self.swarm,
            command_wall_time_s=wall_s,
            config_version=self.config.version,
            no_consensus_because=why_no_consensus(  # (the graph in force at the end)
                Graph.of(self.scenario.ids, [(e.from_id, e.to_id, e.weight) for e in self.config.edges])
            )
            or msgspec.UNSET,
        )
        processes: dict[str, Any] = {}
        plant_path = self.run_dir / "plant.json"
        plant = msgspec.json.decode(plant_path.read_bytes(), type=PlantPart) if plant_path.exists() else None
        uav = dict(plant.uav) if plant is not None else {}
        shard_counts = {}
        for k in range(1, self.options.plant_shards):  # what each shard's clock knows of its UAVs
            path = self.run_dir / f"plant-shard-{k}.json"
            if not path.exists():
                continue
            part = msgspec.json.decode(path.read_bytes(), type=ShardPart)
            shard_counts[f"plant-shard-{k}"] = part.counts
            for uid, fields in part.uav.items():
                if uid in uav:
                    uav[uid] = msgspec.structs.replace(uav[uid], **fields)
        for u in self.scenario.uav:
            path = self.run_dir / f"agent-{u.id}.json"
            agent = processes[f"agent-{u.id}"] = json.loads(path.read_text()) if path.exists() else None
            if agent is not None and str(u.id) in uav:
                if self.scenario.control.tracking == "agent":  # the vehicle's figures that the agent knows
                    uav[str(u.id)] = msgspec.structs.replace(
                        uav[str(u.id)],
                        **{k: agent[k] for k in ("governor_active_s", "saturated_ticks", "max_thrust_fraction")},
                    )  # (tracking onboard: the plant's loops know them, in its part)
                if plant is not None and plant.normals is not None:  # W-MSR's trimming, a liar's lies
                    uav[str(u.id)] = msgspec.structs.replace(
                        uav[str(u.id)],
                        trimmed_from=agent.get("trimmed_from", {}),
                        # a liar (the plant's: every UAV a version made one): the lies of its last process
                        lies=(agent.get("lies") or 0) if u.id not in plant.normals.normal_ids else msgspec.UNSET,
                    )
        if plant is not None:
            processes = {"plant": plant.counts, **shard_counts, **processes}
            out = msgspec.structs.replace(
                out,
                sim_time_s=plant.sim_time_s,
                wall_time_s=plant.wall_time_s,
                real_time_factor=plant.real_time_factor,
                uav=uav,
                control_latency_us=plant.control_latency_us or msgspec.UNSET,
            )
            if self.proxies.settings:  # what the link faults make of the point
                point, allowing = self._link_point(plant.sim_time_s)
                out = msgspec.structs.replace(out, predicted_consensus_beta_m=point, predicted_for=allowing)
            out = with_outcome(out, plant.outcome)
            if plant.normals is not None:  # the normals' trimming, from their agents' counts
                known = [processes.get(f"agent-{i}") for i in plant.normals.normal_ids]
                trimmed = None if None in known else sum(sum(a.get("trimmed_from", {}).values()) for a in known)
                out = msgspec.structs.replace(
                    out, resilience=msgspec.structs.replace(plant.normals, trimmed_values=trimmed)
                )
        processes["supervisor"] = {"malformed": self.counts.malformed, "rejected": self.counts.rejections.by_key}
        processes.update(self.proxies.counts())
        rejected = combined(*(p.get("rejected", {}) for p in processes.values() if p is not None))
        out_of_sync = combined(*(p.get("out_of_sync", {}) for p in processes.values() if p is not None))
        faults = self.process_faults
        out = msgspec.structs.replace(out, restarts=list(faults.restarts), process_faults=list(faults.injected))
        edge_faults = self.scenario.fault or self.config.faults
        if edge_faults:  # (the agents' references are not on the wire: J is corral sim's)
            why = "corral up does not see the agents' references: corral sim and corral faults compute J"
            if self.clock == "lockstep":
                why += " (lockstep corral up flies the same floats)"
            out = msgspec.structs.replace(
                out,
                faults=[describe(f) for f in self.config.faults],
                fault_theory={"applies": False, "why_not": why},
                lost_shares=sum(
                    (p or {}).get("lost_shares", 0) for k, p in processes.items() if k.startswith("agent-")
                ),
            )
        failures = list(self.children.failures)
        out = msgspec.structs.replace(
            out, processes=processes, failures=failures, rejected=rejected, out_of_sync=out_of_sync
        )
        return judged(out, self.scenario.control_period_s) if plant is not None else out

    def _link_point(self, sim_time_s: float) -> tuple[Optional[list[float]], str]:
        """With link faults: the consensus point they move it to and what it allows for, or
        None and why none is predicted. Constant delays on agents' links, tracking onboard
        and nothing else changed: a flight of the scenario with those delays
        (:mod:`corral.sim.link_delay_point`); else the zero-delay point where the links
        move nothing that is predicted (tracking on the agent: the point is not predicted
        for its delays either)."""
        settings = self.proxies.settings
        loop = {t: s for t, s in settings.items() if t == "plant" or t.startswith("agent/")}
        if not loop:  # off the loop (the dashboard, the recorder): the point is the zero-delay one
            return predicted_consensus_beta(self.scenario), "zero delay: no link of the loop is faulted"
        if self.clock == "lockstep":  # every tick waits for every message: the delays change no float
            return predicted_consensus_beta(self.scenario), "lockstep: the links' delays change no float"
        if self.scenario.control.tracking != "onboard":
            return None, "the link delays' point is predicted for tracking onboard only"
        if not has_theory(self.scenario):
            return None, f"the law {self.scenario.control.law!r} has no predicted point"
        if any(s.jitter_ms > 0.0 or s.loss > 0.0 or s.stalls for s in loop.values()):
            return None, "jitter, loss or a stall on a link: the delays are not constant"
        if "plant" in loop:
            return None, "a delay on the plant's link"
        counts = self.proxies.counts()
        if self.proxies.live or any((c or {}).get("changes", 0) for c in counts.values()):
            return None, "a link changed during the run (corral link)"
        if self.config.version != 0 or self.scenario.fault or self.config.faults:
            return None, "the configuration changed or edge faults acted"
        if self.scenario.adversary or self.config.adversaries or self.scenario.resilience.f:
            return None, "a lying agent or W-MSR's trimming moves the point"
        if self.process_faults.injected or self.process_faults.restarts:
            return None, "a process fault acted"
        from corral.sim.link_delay_point import fly

        delays = {int(t.split("/", 1)[1]): s.delay_ms for t, s in loop.items()}
        found = fly(self.scenario, delays, sim_time_s)
        levels = sorted(set(delays.values()))
        what = f"{levels[0]:g} ms" if len(levels) == 1 else "/".join(f"{x:g}" for x in levels) + " ms"
        return list(found.landed_beta_m), f"for {what} each way on the links of agents {', '.join(map(str, delays))}"

    def shutdown(self) -> None:
        if not self._shut_down:
            self._shut_down = True
            if self.progress is not None:
                self.progress.close()
            self.process_faults.before_stop()  # no restarts from here on; stopped children continue
            self.children.stop(self.process_faults.was_injected)


def main(options: UpOptions, scenario: Scenario) -> int:
    """Fly ``scenario`` (``options.scenario_path``'s, or as the command line changed it) as
    processes until the plant's end or a signal; the exit code (1: a process failed)."""
    sup = Supervisor(options, scenario)
    run_dir = options.run_dir
    signalled: list[int] = []  # the signal that stopped the run, if one did

    def on_signal(signum: int, _frame: object) -> None:
        signalled.append(signum)
        sup.stop.set()

    wall0 = time.perf_counter()
    try:
        sup.prepare()
    except run_lock.InUse as exc:  # (before our signal handlers: nothing of ours has started)
        raise BadInput("--run-dir", str(exc)) from None
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        if sup.own_router:
            sup.start_router()
        with open_session(sup.session_config()) as session:
            try:
                sup.start_all(session)
                print(
                    f"corral up: swarm {sup.swarm} on {sup.router}, {len(sup.scenario.uav)} agents, run dir {run_dir}",
                    file=sys.stderr,
                    flush=True,
                )
                sup.wait()
            finally:
                sup.shutdown()  # before the session closes: the children first, the router last
    finally:
        sup.shutdown()  # a router that did not start: whatever did
    result = sup.summary(time.perf_counter() - wall0)
    if signalled:
        result = msgspec.structs.replace(result, interrupted=signal.Signals(signalled[0]).name)
    if options.summary is not None:
        write_summary(result, options.summary)
    for failure in sup.children.failures:
        print(f"corral up: failure: {failure}", file=sys.stderr)
    last = f"corral up: {result.sim_time_s:.1f} s simulated" if result.sim_time_s is not msgspec.UNSET else "corral up"
    if signalled:
        last += f", interrupted by {signal.Signals(signalled[0]).name}"
    if isinstance(result.verdict, str):
        last += f"; {result.verdict}"
    if sup.children.failures:  # (the flight's verdict is of what flew; the run itself failed)
        k = len(sup.children.failures)
        last += f"; {k} process failure{'s' if k > 1 else ''} (above)"
    sys.stderr.flush()
    print(last, flush=True)  # (stdout: the run's result; what happened on the way is stderr's)
    return exit_code(result, signalled[0] if signalled else None)


def exit_code(result: RunSummary, signalled: Optional[int]) -> int:
    """``corral up``'s exit status: 1 a process failed, then 128 + the signal that stopped
    the run (130 for Ctrl-C), then 3 a failed flight (corral.verdict), else 0."""
    if result.failures:
        return 1
    if signalled is not None:
        return 128 + signalled
    return EXIT_FLIGHT_FAILED if result.flight_failed is True else 0

"""``corral dashboard``: the browser dashboard as its own process, a Zenoh client off the loop.

Reads   the states by asking the plant's ``plant/states`` once a frame (30 Hz of wall time),
        ``config`` (and one ``config`` query at start, for the version in force),
        ``status/*/*``; liveliness ``alive/*/*`` and ``wire/*/*`` (with history). It does not
        subscribe to ``uav/<i>/state``: a subscriber adds a receiver to every state the plant
        sends however little of it is drawn (measured: 14 % of lockstep speed at 4 UAVs with
        Zenoh downsampling the states to 60 Hz at the dashboard; a query a frame costs the
        plant one reply). Never ``share`` or ``cmd``.
Writes  ``status/dashboard/0`` (1 Hz); liveliness ``alive/dashboard/0``; edit requests on
        ``config/edit`` through :func:`corral.edit.send` when a user edits in the page.

Zenoh callbacks only decode and hand the message to :class:`dashboard.state.DashboardModel`;
the main thread polls the states and draws at ``draw_hz`` (30 Hz) of wall time whatever the
plant's rate (it keeps polling while no browser is connected, so that a late one gets the
plots from the start, and skips only the drawing). The first line on stdout is
``dashboard: http://HOST:PORT`` once the server listens (viser takes the next free port if
PORT is busy); everything printed later goes to stderr. SIGINT / SIGTERM stop it cleanly.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import msgspec
import viser
import zenoh

from corral import keys
from corral.config import Config, EdgeWeight
from corral.edit import send
from corral.messages import Status
from corral.plant_states import ask_states
from corral.scenario import ScenarioError, load
from corral.zenoh_config import client_config
from dashboard.app import DashboardApp
from dashboard.state import DashboardModel

DRAW_HZ = 30.0
STATES_QUERY_S = 0.2  # longest wait for the plant's answer in one frame
CONFIG_QUERY_TIMEOUT_S = 2.0
STATUS_S = 1.0
SERVER_STOP_WAIT_S = 0.5


def load_presets(folder: Path, ids: list[int]) -> dict[str, tuple[EdgeWeight, ...]]:
    """Scenario files in ``folder`` with exactly these UAV ids: name -> their edges."""
    presets = {}
    for path in sorted(Path(folder).glob("*.toml")):
        try:
            sc = load(path)
        except (ScenarioError, OSError):
            continue
        if sorted(sc.ids) == sorted(ids):
            presets[sc.name] = tuple(EdgeWeight(e.from_, e.to, e.weight) for e in sc.edge)
    return presets


def subscribe(session: zenoh.Session, swarm: str, model: DashboardModel) -> list:
    """Declare every subscription that feeds ``model``; returns the handles (keep them)."""
    config_decoder = msgspec.msgpack.Decoder(Config)
    status_decoder = msgspec.msgpack.Decoder(Status)
    prefix = keys.prefix(swarm) + "/"
    monotonic = time.monotonic
    def on_config(sample: zenoh.Sample) -> None:
        try:
            model.on_config(config_decoder.decode(sample.payload.to_bytes()))
        except (msgspec.DecodeError, msgspec.ValidationError):
            model.on_malformed()

    def on_status(sample: zenoh.Sample) -> None:
        try:
            model.on_status(status_decoder.decode(sample.payload.to_bytes()), monotonic())
        except (msgspec.DecodeError, msgspec.ValidationError):
            model.on_malformed()

    def on_token(sample: zenoh.Sample) -> None:
        model.on_token(str(sample.key_expr).removeprefix(prefix), sample.kind == zenoh.SampleKind.PUT)

    handles = [session.declare_subscriber(keys.config(swarm), on_config)]
    handles.append(session.declare_subscriber(keys.status(swarm, "*", "*"), on_status))
    live = session.liveliness()
    handles.append(live.declare_subscriber(keys.alive(swarm, "*", "*"), on_token, history=True))
    handles.append(live.declare_subscriber(keys.wire(swarm, "*", "*"), on_token, history=True))
    for reply in session.get(keys.config(swarm), timeout=CONFIG_QUERY_TIMEOUT_S):
        if reply.ok is not None:
            on_config(reply.ok)
    return handles


def main(scenario_path: str, *, router: str, swarm: str, host: str = "127.0.0.1", port: int = 8080,
         clock: str = "unknown", draw_hz: float = DRAW_HZ) -> int:
    url_out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # the URL line goes here ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever libraries print, to stderr
    scenario = load(scenario_path)
    model = DashboardModel(scenario)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(client_config(router)) as session:
        subscriptions = subscribe(session, swarm, model)
        server = viser.ViserServer(host=host, port=port, label=f"corral · {scenario.name}", verbose=False)
        try:
            app = DashboardApp(server, scenario, send_edit=lambda edit: send(router, swarm, edit),
                               presets=load_presets(Path(scenario_path).parent, scenario.ids), clock=clock, swarm=swarm)
            token = session.liveliness().declare_token(keys.alive(swarm, "dashboard", 0))
            status_pub = session.declare_publisher(keys.status(swarm, "dashboard", 0))
            print(f"dashboard: http://{host}:{server.get_port()}", file=url_out, flush=True)
            poll = StatePoller(session, swarm, scenario.ids, model)
            _draw_loop(server, app, model, stop, draw_hz, poll, lambda: status_pub.put(msgspec.msgpack.encode(
                Status("dashboard", 0, 0, model.received, model.malformed, model.latest_t_s(), model.latest_version()))))
            token.undeclare()
        finally:
            # viser's stop() waits for its connections to close (seconds with a browser
            # attached, more under load); give it a bounded moment, its threads are daemons.
            stopper = threading.Thread(target=server.stop, daemon=True)
            stopper.start()
            stopper.join(SERVER_STOP_WAIT_S)
        del subscriptions
    url_out.close()
    return 0


class StatePoller:
    """One ``plant/states`` query a call: every UAV's current state into the model (nothing
    if the plant is not up, does not answer within ``STATES_QUERY_S``, or is paused on a
    tick already taken)."""

    def __init__(self, session: zenoh.Session, swarm: str, ids: list[int], model: DashboardModel) -> None:
        self.session, self.swarm, self.ids, self.model = session, swarm, list(ids), model
        self.last_tick = -1

    def __call__(self) -> None:
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, on_malformed=self.model.on_malformed)
        if not states or states[0].tick == self.last_tick:
            return
        self.last_tick = states[0].tick
        now = time.monotonic()
        for uid, state in zip(self.ids, states):
            self.model.on_state(uid, state, now)


def _draw_loop(server: viser.ViserServer, app: DashboardApp, model: DashboardModel, stop: threading.Event,
               draw_hz: float, poll: Callable[[], None], publish_status: Callable[[], None]) -> None:
    """Poll the states and draw at ``draw_hz`` of wall time (no catching up after a slow
    frame) until ``stop``."""
    period_s = 1.0 / draw_hz
    next_s = time.monotonic()
    next_status_s = next_s
    while not stop.is_set():
        poll()
        now = time.monotonic()
        if server.get_clients():
            with_trails, with_text = app.wants_detail()
            app.draw(model.snapshot(now, with_trails=with_trails, with_text=with_text))
        if now >= next_status_s:
            next_status_s = now + STATUS_S
            publish_status()
        next_s = max(next_s + period_s, time.monotonic())
        stop.wait(max(0.0, next_s - time.monotonic()))

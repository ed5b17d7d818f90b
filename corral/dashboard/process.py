"""``corral dashboard``: the browser dashboard as its own process, a Zenoh client off the loop.

Reads   the states by asking the plant's ``plant/states`` once a frame (30 Hz of wall time),
        ``config`` (and one ``config`` query at start, for the version in force),
        ``status/*/*``; liveliness ``alive/*/*`` and ``wire/*/*`` (with history). It does not
        subscribe to ``uav/<i>/state``: a subscriber adds a receiver to every state the plant
        sends however little of it is drawn (measured: 14 % of lockstep speed at 4 UAVs with
        Zenoh downsampling the states to 60 Hz at the dashboard; a query a frame costs the
        plant one reply). Never ``share`` or ``cmd``.
Writes  ``status/dashboard/0`` (1 Hz: the counts of what it received and dropped as
        malformed, states included); liveliness ``alive/dashboard/0``; edit requests on
        ``config/edit`` through :func:`corral.net.edits.request_edit` and process faults on
        ``fault/process`` through :func:`corral.net.process_faults.request_fault`, on the
        dashboard's own session, when a user edits or injects a fault in the page.

Zenoh callbacks (:func:`corral.net.receive.subscribe`) only decode, count and hand the message
to :class:`corral.dashboard.state.DashboardModel`; the main thread polls the states and draws at
``draw_hz`` (30 Hz) of wall time whatever the plant's rate (it keeps polling while no
browser is connected, so that a late one gets the plots from the start, and skips only
the drawing). The first line on stdout is
``dashboard: http://HOST:PORT/?token=TOKEN`` once the server listens (viser takes the next
free port if PORT is busy); everything printed later goes to stderr. The page shows nothing
and takes no edit without that token (:mod:`corral.dashboard.page_token`,
:mod:`corral.dashboard.page_gate`); with ``token`` None (``--no-token``, loopback only) it
is open to whoever reaches it, and the URL has no token. Bound to anything but loopback
(127.0.0.1, the default), it first warns on stderr that whoever reaches the page (with its
token) can edit the swarm (:mod:`corral.dashboard.exposure`). SIGINT / SIGTERM stop it cleanly. Started by hand
(not by ``corral up``) it also stops at the plant's end of run or after
``--plant-silence-s`` without a plant (:mod:`corral.net.plant_watch`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Optional

import viser
import zenoh

from corral import keys
from corral.codec import decoder, encode
from corral.dashboard.app import DashboardApp
from corral.dashboard.exposure import exposure_warning
from corral.dashboard.page_gate import gated
from corral.dashboard.page_token import url_with_token
from corral.dashboard.state import DashboardModel
from corral.messages import Config, EdgeWeight, Status
from corral.net.connect import open_session
from corral.net.edits import request_edit
from corral.net.link_faults import request_link_fault
from corral.net.plant_states import ask_states
from corral.net.plant_watch import PlantWatch
from corral.net.process_faults import request_fault
from corral.net.receive import Counts, get, subscribe
from corral.scenario import ScenarioError, load
from corral.validate import combined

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


def subscribe_model(session: zenoh.Session, swarm: str, model: DashboardModel, counts: Counts) -> list:
    """Declare every subscription that feeds ``model`` (counting in ``counts``) and ask
    for the configuration in force; returns the handles (keep them)."""
    decode_config = decoder(Config)
    monotonic = time.monotonic

    def on_token(sample: zenoh.Sample) -> None:
        model.on_token(keys.relative(swarm, str(sample.key_expr)), sample.kind == zenoh.SampleKind.PUT)

    handles = [
        subscribe(session, keys.config(swarm), decode_config, model.on_config, counts),
        subscribe(
            session,
            keys.status(swarm, "*", "*"),
            decoder(Status),
            lambda status: model.on_status(status, monotonic()),
            counts,
        ),
    ]
    live = session.liveliness()
    handles.append(live.declare_subscriber(keys.alive(swarm, "*", "*"), on_token, history=True))
    handles.append(live.declare_subscriber(keys.wire(swarm, "*", "*"), on_token, history=True))
    for config in get(session, keys.config(swarm), decode_config, timeout_s=CONFIG_QUERY_TIMEOUT_S, counts=counts):
        counts.received += 1
        model.on_config(config)
    return handles


def main(
    conf: zenoh.Config,
    scenario_path: str,
    *,
    swarm: str,
    host: str = "127.0.0.1",
    port: int = 8080,
    clock: str = "unknown",
    draw_hz: float = DRAW_HZ,
    plant_silence_s: Optional[float] = None,
    token: Optional[str] = None,
) -> int:
    """``plant_silence_s``: started by hand, stop at the plant's end of run or after this
    long without it (exit 1); None: a child of ``corral up``, which stops it. ``token``:
    the page's token (None: no token)."""
    url_out = os.fdopen(os.dup(sys.stdout.fileno()), "w")  # the URL line goes here ...
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # ... and whatever libraries print, to stderr
    scenario = load(scenario_path)
    if (warning := exposure_warning(host, token=token is not None)) is not None:
        print(warning, file=sys.stderr, flush=True)
    model = DashboardModel(scenario)
    counts = Counts()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with open_session(conf) as session:
        subscriptions = subscribe_model(session, swarm, model, counts)
        watch = None
        if plant_silence_s is not None:
            watch = PlantWatch(
                session,
                swarm,
                period_s=scenario.control_period_s,
                silence_s=plant_silence_s,
                on_leave=lambda _: stop.set(),
                who="dashboard",
                counts=counts,
            )
        watched = watch.rejected if watch is not None else dict
        with gated(token):
            server = viser.ViserServer(host=host, port=port, label=f"corral · {scenario.name}", verbose=False)
        try:
            app = DashboardApp(
                server,
                scenario,
                send_edit=lambda edit: request_edit(session, swarm, edit),
                send_fault=lambda fault: request_fault(session, swarm, fault),
                send_link=lambda fault: request_link_fault(session, swarm, fault),
                presets=load_presets(Path(scenario_path).parent, scenario.ids),
                clock=clock,
                swarm=swarm,
            )
            alive = session.liveliness().declare_token(keys.alive(swarm, "dashboard", 0))
            status_pub = session.declare_publisher(keys.status(swarm, "dashboard", 0))
            url = url_with_token(f"http://{host}:{server.get_port()}", token)
            print(f"dashboard: {url}", file=url_out, flush=True)
            poll = StatePoller(session, swarm, scenario.ids, model, counts)

            def publish_status() -> None:
                status_pub.put(
                    encode(
                        Status(
                            "dashboard",
                            0,
                            counts.sent,
                            counts.received,
                            counts.malformed,
                            model.latest_t_s(),
                            model.latest_version(),
                            rejected=combined(counts.rejections.by_key, model.rejected_by_key(), watched()),
                        )
                    )
                )

            _draw_loop(server, app, model, stop, draw_hz, poll, publish_status)
            alive.undeclare()
        finally:
            # viser's stop() waits for its connections to close (seconds with a browser
            # attached, more under load); give it a bounded moment, its threads are daemons.
            stopper = threading.Thread(target=server.stop, daemon=True)
            stopper.start()
            stopper.join(SERVER_STOP_WAIT_S)
        del subscriptions
    url_out.close()
    return watch.exit_code() if watch is not None else 0


class StatePoller:
    """One ``plant/states`` query a call: every UAV's current state into the model (nothing
    if the plant is not up, does not answer within ``STATES_QUERY_S``, or is paused on a
    tick already taken). The states fed are counted as received in ``counts``, a
    malformed answer as malformed."""

    def __init__(
        self, session: zenoh.Session, swarm: str, ids: list[int], model: DashboardModel, counts: Counts
    ) -> None:
        self.session, self.swarm, self.ids, self.model, self.counts = session, swarm, list(ids), model, counts
        self.last_tick = -1

    def __call__(self) -> None:
        states = ask_states(self.session, self.swarm, timeout_s=STATES_QUERY_S, counts=self.counts)
        if not states or states[0].tick == self.last_tick:
            return
        self.last_tick = states[0].tick
        self.counts.received += len(states)
        now = time.monotonic()
        for uid, state in zip(self.ids, states):
            self.model.on_state(uid, state, now)


def _draw_loop(
    server: viser.ViserServer,
    app: DashboardApp,
    model: DashboardModel,
    stop: threading.Event,
    draw_hz: float,
    poll: Callable[[], None],
    publish_status: Callable[[], None],
) -> None:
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

"""What the dashboard knows about a running swarm: a pure, thread-safe model fed by callbacks.

The process (:mod:`corral.dashboard.process`) calls the ``on_*`` methods with decoded messages
(from Zenoh's callback threads, and from its main thread for the states); the draw thread
takes a :class:`Snapshot` at its own rate. No zenoh, no viser: the tests drive it with
hand-made messages. Decoding, and counting what arrives and what is malformed, is the
process's business (:mod:`corral.net.receive`), not the model's.

Fed with (see :mod:`corral.keys`): the states of every UAV (:class:`corral.messages.State`),
which the process takes from the plant's ``plant/states`` queryable once a frame (it does
not subscribe to ``uav/<i>/state``) and hands to :meth:`DashboardModel.on_state` one by
one; ``config`` (:class:`corral.messages.Config`); ``status/<role>/<id>``
(:class:`corral.messages.Status`); liveliness ``alive/<role>/<id>`` and ``wire/<j>/<i>``
(token names relative to ``corral/<swarm>/``).

beta_i = p_i - Delta_i(t) is :meth:`corral.swarm.SwarmView.beta`: the offsets of the
configuration version the state carries (``State.config_version``), started at the
simulation time the dashboard first saw that version in a state, as the plant does. Plots
and trails are sampled in simulation time, at most every ``sample_dt_s``, once every UAV's
newest state has reached the sample time (states of one tick when all arrive; the states
the process polls may be a few ticks apart), so they do not depend on how fast the plant
runs.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from corral import keys
from corral.config import initial_config
from corral.messages import Config, GroundContact, State, Status
from corral.metrics import margin, spread
from corral.scenario import Scenario
from corral.scene import EdgeState, Trail, edge_state
from corral.swarm import SwarmView
from corral.theory.prediction import predicted_consensus_beta
from corral.validate import Rejections, check_config, check_state, check_status, limits_of

Vec3 = tuple[float, float, float]
STALLED_S = 1.0  # no state for this long (wall clock): real-time factor 0 (paused or stalled)


@dataclass(frozen=True)
class ProcessRow:
    role: str
    ident: str
    alive: bool
    status: Optional[Status]  # the newest status message, if any
    status_age_s: Optional[float]  # wall seconds since it arrived


@dataclass(frozen=True)
class Snapshot:
    """A consistent copy of the model at one instant (wall time ``wall_s``)."""

    wall_s: float
    t_s: Optional[float]  # simulation time of the newest state, s
    real_time_factor: Optional[float]  # sim s per wall s over the last few seconds
    adopted_version: Optional[int]  # config version the newest states carry
    positions_m: dict[int, Vec3]
    quats_wxyz: dict[int, tuple[float, float, float, float]]
    betas_m: dict[int, Vec3]
    mean_beta_m: Optional[Vec3]
    spread_m: Optional[float]
    margin_m: Optional[float]
    config: Config  # newest version from the supervisor
    edges: dict[tuple[int, int], EdgeState]  # what to draw, from the liveliness tokens
    wires: frozenset[tuple[int, int]]
    alive: frozenset[str]  # "agent/1", "plant/0", ...
    predicted_beta_m: Optional[list[float]]  # the scenario's prediction
    predicted_valid: bool  # False once the graph differs from the scenario's (or is unknown)
    history_revision: int  # grows with every plot sample
    trails: Optional[dict[int, np.ndarray]] = None  # id -> (M, 3), oldest first, m (if asked)
    processes: Optional[tuple[ProcessRow, ...]] = None  # (if asked: with_text)
    history: Optional[np.ndarray] = None  # (M, 3 + 2N): t, spread, margin, beta_x.., beta_y.. (with_text)
    watchdog: Optional[dict[int, str]] = None  # realtime: UAV id -> its watchdog step (the plant's status)
    flipped_at_s: Optional[dict[int, float]] = None  # UAV id -> when it flipped (the plant's status)
    ground_contact: Optional[dict[int, GroundContact]] = None  # UAV id -> its ground contact (the same)


class DashboardModel:
    """Latest states, tokens, statuses and configuration of one swarm, plus plot history."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        trail_s: float = 4.0,
        history_s: float = 60.0,
        sample_dt_s: float = 0.05,
        rtf_window_s: float = 2.0,
    ) -> None:
        self.ids = list(scenario.ids)
        self.bounds = scenario.box.bounds
        self.scenario_edges = {(e.from_, e.to): e.weight for e in scenario.edge}
        self.predicted_beta_m = predicted_consensus_beta(scenario)
        self.sample_dt_s = sample_dt_s
        self.rtf_window_s = rtf_window_s
        self._lock = threading.Lock()
        self._latest: dict[int, State] = {}
        self._last_state_wall_s: Optional[float] = None
        self._graph_changed = False
        self._view = SwarmView(self.ids, initial_config(scenario))
        self._add_config(self._view.newest)
        self._alive: set[tuple[str, str]] = set()  # (role, id) of the alive/<role>/<id> tokens present
        self._wires: set[tuple[int, int]] = set()  # (j, i) of the wire/<j>/<i> tokens present
        self._seen: set[tuple[str, str]] = {("supervisor", "0"), ("plant", "0")} | {("agent", str(i)) for i in self.ids}
        self._statuses: dict[tuple[str, str], tuple[Status, float]] = {}
        self.rejected = Rejections()  # messages that decoded but are not valid (corral.validate)
        self.limits = limits_of(scenario)
        self._trails = {i: Trail(trail_s) for i in self.ids}
        self._history: deque[tuple[float, ...]] = deque(maxlen=max(2, round(history_s / sample_dt_s)))
        self._history_revision = 0
        self._next_sample_t_s = -np.inf
        self._rtf: deque[tuple[float, float]] = deque()

    # -- feeding (Zenoh callback threads, the poller) ----------------------------------
    def on_state(self, uav_id: int, state: State, wall_s: float) -> None:
        with self._lock:
            if uav_id not in self._trails:
                return
            if (reason := check_state(state, self.limits)) is not None:
                self.rejected.add(keys.uav(uav_id, "state"), reason)
                return
            if self._latest and state.t_s < max(s.t_s for s in self._latest.values()) - 1.0:
                self._restart()  # a new run on the same key (time went back)
            self._latest[uav_id] = state
            self._last_state_wall_s = wall_s
            self._view.adopt(state.config_version, state.t_s)  # the first state carrying it
            if state.t_s >= self._next_sample_t_s and len(self._latest) == len(self.ids):
                oldest_s = min(s.t_s for s in self._latest.values())
                if oldest_s >= self._next_sample_t_s:  # every UAV has reached the sample time
                    self._sample(oldest_s, wall_s)

    def on_config(self, config: Config) -> None:
        with self._lock:
            if self._view.configs.get(config.version) == config:
                return
            if (reason := check_config(config, tuple(self.ids), self._view.newest.version)) is not None:
                self.rejected.add(keys.CONFIG, reason)
                return
            self._add_config(config)

    def on_token(self, name: str, present: bool) -> None:
        """``name`` relative to the swarm prefix: ``alive/<role>/<id>`` or ``wire/<j>/<i>``
        (any other name is ignored)."""
        with self._lock:
            if (process := keys.parse_alive(name)) is not None:
                if present:
                    self._alive.add(process)
                    self._seen.add(process)
                else:
                    self._alive.discard(process)
            elif (wire := keys.parse_wire(name)) is not None and wire[0] in self._trails and wire[1] in self._trails:
                (self._wires.add if present else self._wires.discard)(wire)  # (UAVs of this scenario only)

    def on_status(self, status: Status, wall_s: float) -> None:
        with self._lock:
            if (reason := check_status(status)) is not None:
                self.rejected.add(keys.status_name(status.role, status.ident), reason)
                return
            key = (status.role, str(status.ident))
            self._seen.add(key)
            self._statuses[key] = (status, wall_s)

    # -- inside the lock -----------------------------------------------------------------
    def _add_config(self, config: Config) -> None:
        self._view.add_config(config)
        edges = {(e.from_id, e.to_id): e.weight for e in config.edges}
        if edges != self.scenario_edges:
            self._graph_changed = True

    def _restart(self) -> None:
        self._latest.clear()
        self._view.forget_adoptions()
        self._trails = {i: Trail(t.length_s) for i, t in self._trails.items()}
        self._history.clear()
        self._history_revision += 1
        self._next_sample_t_s = -np.inf
        self._rtf.clear()

    def _sample(self, t_s: float, wall_s: float) -> None:
        betas = [self._view.beta(i, self._latest[i]) for i in self.ids]
        m = margin(betas, self.bounds)  # type: ignore[arg-type]
        row = (t_s, spread(betas), np.nan if m is None else m, *(b[0] for b in betas), *(b[1] for b in betas))
        self._history.append(row)
        self._history_revision += 1
        for i in self.ids:
            self._trails[i].append(t_s, self._latest[i].pos_world_m)
        self._next_sample_t_s = t_s + self.sample_dt_s
        self._rtf.append((wall_s, t_s))
        while len(self._rtf) > 2 and self._rtf[1][0] < wall_s - self.rtf_window_s:
            self._rtf.popleft()

    def _real_time_factor(self, wall_s: float) -> Optional[float]:
        if self._last_state_wall_s is not None and wall_s - self._last_state_wall_s > STALLED_S:
            return 0.0
        if len(self._rtf) < 2 or self._rtf[-1][0] - self._rtf[0][0] < 0.25:
            return None
        (w0, t0), (w1, t1) = self._rtf[0], self._rtf[-1]
        return (t1 - t0) / (w1 - w0)

    def _processes(self, wall_s: float) -> tuple[ProcessRow, ...]:
        order = {"router": 0, "supervisor": 1, "plant": 2, "agent": 3, "recorder": 4, "dashboard": 5}

        def key(rid: tuple[str, str]):
            role, ident = rid
            return (order.get(role, 9), role, int(ident) if ident.isdigit() else 0, ident)

        rows = []
        for role, ident in sorted(self._seen, key=key):
            status = self._statuses.get((role, ident))
            rows.append(
                ProcessRow(
                    role,
                    ident,
                    (role, ident) in self._alive,
                    status[0] if status else None,
                    wall_s - status[1] if status else None,
                )
            )
        return tuple(rows)

    # -- reading (draw thread) -----------------------------------------------------------
    def rejected_by_key(self) -> dict[str, dict[str, int]]:
        """A copy of the model's rejection counts (key -> reason -> count)."""
        with self._lock:
            return {k: dict(v) for k, v in self.rejected.by_key.items()}

    def latest_version(self) -> int:
        """The newest configuration version received."""
        with self._lock:
            return self._view.newest.version

    def latest_t_s(self) -> float:
        """Simulation time of the newest state, s (0 before any)."""
        with self._lock:
            return max((s.t_s for s in self._latest.values()), default=0.0)

    def snapshot(self, wall_s: float, *, with_trails: bool = True, with_text: bool = True) -> Snapshot:
        """A copy of what the model knows; trails, the process table and the plot history
        (the costly parts) only when asked."""
        with self._lock:
            latest = dict(self._latest)
            positions = {i: s.pos_world_m for i, s in latest.items()}
            betas = {i: self._view.beta(i, s) for i, s in latest.items()}
            t_s = max((s.t_s for s in latest.values()), default=None)
            adopted = max((s.config_version for s in latest.values()), default=None)
            config = self._view.newest
            configured = {(e.from_id, e.to_id) for e in config.edges}
            wires = set(self._wires)
            alive = {f"{role}/{ident}" for role, ident in self._alive}
            alive_agents = {int(ident) for role, ident in self._alive if role == "agent" and ident.isdigit()}
            edges = {}
            for j, i in configured | wires:
                st = edge_state(j, i, configured=(j, i) in configured, wires=wires, alive_agents=alive_agents)
                if st is not None:
                    edges[(j, i)] = st
            versions = sorted(self._view.configs)
            contiguous = versions == list(range(versions[-1] + 1))
            complete = len(betas) == len(self.ids)
            beta_list = list(betas.values())
            mean = tuple(float(np.mean([b[k] for b in beta_list])) for k in range(3)) if complete else None
            m = margin(beta_list, self.bounds) if complete else None  # type: ignore[arg-type]
            return Snapshot(
                wall_s=wall_s,
                t_s=t_s,
                real_time_factor=self._real_time_factor(wall_s),
                adopted_version=adopted,
                positions_m=positions,
                quats_wxyz={i: s.quat_wxyz for i, s in latest.items()},
                betas_m=betas,
                mean_beta_m=mean,
                spread_m=spread(beta_list) if complete else None,
                margin_m=m,
                config=config,
                edges=edges,
                wires=frozenset(wires),
                alive=frozenset(alive),
                predicted_beta_m=self.predicted_beta_m,
                predicted_valid=self.predicted_beta_m is not None and not self._graph_changed and contiguous,
                history_revision=self._history_revision,
                trails={i: t.points() for i, t in self._trails.items()} if with_trails else None,
                processes=self._processes(wall_s) if with_text else None,
                history=np.array(self._history, dtype=float) if with_text and self._history else None,
                watchdog=dict(plant[0].watchdog) if (plant := self._statuses.get(("plant", "0"))) else None,
                flipped_at_s={i: t for i, t in plant[0].flipped_at_s.items() if i in self._trails} if plant else None,
                ground_contact={i: c for i, c in plant[0].ground_contact.items() if i in self._trails}
                if plant
                else None,
            )

"""``corral sim``: every UAV's protocol and the plant's in one process, in lockstep.

It drives the same state machines as the processes of ``corral up``
(:class:`corral.agents.lockstep.AgentProtocol` per UAV, :class:`corral.plant.clock.PlantClock`), with
the wire replaced by direct calls. Per tick k (the lockstep rule, docs/design.md):

  1. the plant's states of tick k, stamped with the configuration version in force;
  2. each agent takes its state and sends its share of tick k (it depends on its own
     state only);
  3. every share goes to the agent's out-neighbours; an agent sends its command as soon
     as every in-neighbour's share of tick k is in;
  4. the plant clock takes the commands answering tick k, and the plant holds them over
     one control period.

The messages are the same Structs that go on the wire; with ``record`` they are written
to MCAP under their keys, in simulation time. Returns the run's :class:`RunSummary`.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import NamedTuple, Optional

import msgspec

from corral import keys
from corral.agents.lockstep import AgentProtocol
from corral.codec import encode
from corral.config import initial_config
from corral.faults.edge import describe
from corral.law_interface import Law, share_bounds
from corral.laws.load import make_law
from corral.messages import Command, Share, State
from corral.metrics import SwarmMetrics
from corral.offsets import offset_at
from corral.plant.clock import PlantClock
from corral.plant.plants import make_plant
from corral.rotation import euler_from_quat
from corral.scenario import Scenario
from corral.sim.progress import Progress
from corral.summary import Outcome, RunSummary, UavResult, normal_indices, normals_of, with_outcome
from corral.swarm import SwarmView
from corral.theory.prediction import as_flown, has_theory, predicted_consensus_beta, scenario_graph, why_no_consensus
from corral.validate import combined, limits_of
from corral.verdict import judged


class _Recording:
    """The run's messages into MCAP under their keys, stamped with simulation time."""

    def __init__(self, path: Path, scenario: Scenario, *, plant: str, swarm: str, scenario_text: str) -> None:
        from corral.recording.mcap_file import McapRecorder

        metadata = {"scenario": scenario_text, "runner": "sim", "plant": plant, "swarm": swarm}
        self.path, self.mcap = path, McapRecorder(path, metadata=metadata)
        self.topics = [(keys.state(swarm, i), keys.share(swarm, i), keys.cmd(swarm, i)) for i in scenario.ids]

    def write(self, states: list, shares: dict[int, Share], commands: dict[int, Command], ids: list[int]) -> None:
        for (state_key, share_key, cmd_key), s, uid in zip(self.topics, states, ids):
            t_ns = round(s.t_s * 1e9)
            self.mcap.write(state_key, encode(s), log_time_ns=t_ns)
            self.mcap.write(share_key, encode(shares[uid]), log_time_ns=t_ns)
            self.mcap.write(cmd_key, encode(commands[uid]), log_time_ns=t_ns)


class LockstepSim:
    """Every UAV's protocol and the plant's in this process, the wire replaced by direct
    calls (the module docstring's four steps): set up here, one :meth:`tick` at a time,
    then :meth:`summary`."""

    def __init__(self, scenario: Scenario, *, plant: str = "mujoco") -> None:
        self.scenario, self.plant_kind = scenario, plant
        self.plant = make_plant(scenario, plant)
        self.ids = ids = scenario.ids
        config = initial_config(scenario)
        limits = limits_of(scenario)
        self.trackers = trackers_of(scenario, rigid_body=plant != "ideal")  # (tracking "onboard": the vehicles' loops)
        self.clock = PlantClock(
            ids,
            SwarmView(ids, config),
            limits=limits,
            lockstep=True,
            stale_ticks=1,
            bounds=scenario.box.bounds,
            trackers=self.trackers,
        )
        self.sent_shares: list[tuple[int, Share]] = []  # this tick's, in sending order
        self.commands: dict[int, Command] = {}  # this tick's, by UAV id
        self.agents = [self._agent(k, config, limits) for k in range(len(ids))]
        self.controllers = [a.controller for a in self.agents]
        # whose p-bar_d is each UAV's reference: its vehicle's where it tracks onboard, else its agent's
        self.references = [self.trackers.get(uid, c) for uid, c in zip(ids, self.controllers)]
        self.hears = {uid: [a for a in self.agents if uid in a.controller.neighbours] for uid in ids}  # out-neighbours
        self.metrics = SwarmMetrics(
            scenario.box.bounds, len(ids), predicted_consensus_beta(scenario), normals=normal_indices(scenario)
        )
        self.hover_n = self.plant.params.hover_thrust_n
        # per tick, for corral.theory.delay (the paper's and the linear law's theory)
        self.history: Optional[list] = [] if scenario.fault and has_theory(scenario) else None

    def _agent(self, index: int, config, limits) -> AgentProtocol:
        uid = self.ids[index]

        def send_command(command: Command) -> None:
            self.commands[uid] = command
            self.clock.on_command(uid, command, 0)

        return AgentProtocol(
            make_law(self.scenario, index, rigid_body=self.plant_kind != "ideal"),
            SwarmView(self.ids, config),
            limits=limits,
            lockstep=True,
            send_share=lambda share: self.sent_shares.append((uid, share)),
            send_command=send_command,
            bounds=share_bounds(self.scenario),  # (where a lying agent's lies stay, as corral agent flies it)
            share_delay_ticks=self.scenario.clock.share_delay_ticks,
        )

    def observe(self) -> list:
        """The plant's states now, into the metrics; returns them."""
        states = self.plant.states()
        self.obs = [observed(c, s) for c, s in zip(self.controllers, states)]
        self.metrics.observe(states[0].t_s, [o.beta for o in self.obs], [o.euler[2] for o in self.obs])
        self.metrics.observe_attitude(states)
        return states

    def tick(self, tick: int, states: list) -> None:
        """Tick ``tick`` on ``states`` (from :meth:`observe`): shares, commands, the plant's
        commands applied (it steps in :meth:`step`)."""
        clock = self.clock
        clock.adopt_newest(states[0].t_s)  # version 0 throughout: corral sim takes no edits
        clock.published(tick, 0)
        self.sent_shares.clear()
        self.commands.clear()
        for a, s in zip(self.agents, states):
            a.on_state(s)
        for uid, share in self.sent_shares:
            for a in self.hears[uid]:
                a.on_share(uid, share)
        for k, command in enumerate(clock.fly(states, clock.take(tick), self.hover_n)):
            self.plant.apply(k, command)
        if self.history is not None:
            cs = self.references
            self.history.append(
                (
                    [o.pbar for o in self.obs],
                    [c.pbar_d for c in cs],
                    [o.euler[2] for o in self.obs],
                    [c.yaw_d for c in cs],
                    sum(c.reference_shaped_ticks for c in cs),
                )
            )

    def step(self) -> None:
        self.plant.step()

    def summary(self, *, n_ticks: int, wall_s: float) -> RunSummary:
        """The run's summary after ``n_ticks`` in ``wall_s`` of wall time (no recording)."""
        scenario, ids, metrics = self.scenario, self.ids, self.metrics
        final_states = self.plant.states()
        sim_s = n_ticks * scenario.control_period_s
        summary = RunSummary(
            scenario=scenario.name,
            runner="sim",
            plant=self.plant_kind,
            clock="lockstep",
            n_uav=len(ids),
            predicted_consensus_beta_m=predicted_consensus_beta(scenario),
            sim_time_s=sim_s,
            wall_time_s=wall_s,
            real_time_factor=sim_s / wall_s if wall_s > 0 else None,
            control_rate_hz=1.0 / scenario.control_period_s,
            physics_dt_s=scenario.clock.physics_dt_s,
            no_consensus_because=why_no_consensus(scenario_graph(scenario)) or msgspec.UNSET,
            uav={
                str(i): uav_result(
                    s,
                    observed(c, s).beta,
                    observed(c, s).euler[2],
                    metrics,
                    k,
                    c,
                    scenario.control_period_s,
                    vehicle=self.trackers.get(i, c),
                    law_fault=self.clock.law_fault_figures(i, scenario.control_period_s),
                )
                for k, (i, c, s) in enumerate(zip(ids, self.controllers, final_states))
            },
        )
        normals = normals_of(scenario, metrics, trimmed_values(self.agents, metrics.normals))
        if normals is not None:
            summary = msgspec.structs.replace(
                summary,
                resilience=normals,
                uav={uid: resilient_result(u, a) for (uid, u), a in zip(summary.uav.items(), self.agents)},
            )
        rejected = combined(self.clock.rejected.by_key, *(a.rejected.by_key for a in self.agents))
        out_of_sync = combined(*(a.out_of_sync.by_key for a in self.agents))
        summary = msgspec.structs.replace(summary, rejected=rejected, out_of_sync=out_of_sync)
        if scenario.fault:
            no_theory = {"applies": False, "why_not": f"the law {scenario.control.law!r} has no delay theory here"}
            summary = msgspec.structs.replace(
                summary,
                faults=[describe(f) for f in scenario.fault],
                fault_theory=no_theory if self.history is None else theory_of(as_flown(scenario), self.history),
                lost_shares=sum(a.lost_shares() for a in self.agents),
            )
        return judged(with_outcome(summary, Outcome.of(metrics)), scenario.control_period_s)


class _Interruptible:
    """While inside, SIGINT asks the run to stop at the next tick (``asked``) instead of
    raising KeyboardInterrupt wherever the main thread is (inside an MCAP write, say); a
    second SIGINT raises as before. Outside the main thread nothing changes."""

    def __init__(self, enabled: bool) -> None:
        self.enabled, self.asked = enabled, False
        self._previous = None

    def _on_sigint(self, signum, frame) -> None:
        if self.asked:
            raise KeyboardInterrupt
        self.asked = True

    def __enter__(self) -> _Interruptible:
        if self.enabled and threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def run(
    scenario: Scenario,
    *,
    plant: str = "mujoco",
    duration_s: Optional[float] = None,
    record: Optional[Path] = None,
    swarm: Optional[str] = None,
    scenario_text: str = "",
    progress: bool = False,
    spread_series: Optional[list[tuple[float, float]]] = None,
    interruptible: bool = False,
) -> RunSummary:
    """Fly the scenario in one process; return the summary (docs/commands.md#the-summary). ``spread_series``:
    a list to append (t_s, spread of beta in m) to at every tick (for ``corral faults``' figure).
    ``interruptible``: Ctrl-C ends the run at the next tick and the summary says so
    (``interrupted``), as ``corral sim`` wants; otherwise it raises KeyboardInterrupt, as a
    sweep of many runs wants."""
    sim = LockstepSim(scenario, plant=plant)
    duration_s = scenario.duration_s if duration_s is None else duration_s
    n_ticks = round(duration_s / scenario.control_period_s)
    recording = None
    if record is not None:
        recording = _Recording(record, scenario, plant=plant, swarm=swarm or scenario.name, scenario_text=scenario_text)
    bar = Progress(n_ticks * scenario.control_period_s, label=f"sim {scenario.name}") if progress else None
    wall0 = time.perf_counter()
    flown = 0
    with _Interruptible(interruptible) as stop:  # Ctrl-C ends the run at a tick: judged, a recording whole
        for tick in range(n_ticks + 1):
            states = sim.observe()
            if spread_series is not None:
                spread_series.append((states[0].t_s, sim.metrics.final_spread_m))
            if tick == n_ticks or stop.asked:
                break
            sim.tick(tick, states)
            if recording is not None:
                recording.write(states, dict(sim.sent_shares), sim.commands, sim.ids)
            sim.step()
            flown = tick + 1
            if bar is not None:
                bar.update(sim.plant.t_s)
    interrupted = stop.asked
    wall_s = time.perf_counter() - wall0
    if bar is not None:
        bar.close()
    summary = sim.summary(n_ticks=flown, wall_s=wall_s)
    if interrupted:
        summary = msgspec.structs.replace(summary, interrupted="SIGINT")
    if recording is not None:
        recording.mcap.close()
        summary = msgspec.structs.replace(summary, recording=str(record), recorded_messages=recording.mcap.count)
    return summary


def theory_of(scenario: Scenario, history: list) -> dict:
    """corral.theory.delay.fault_theory of the run's per-tick history."""
    import numpy as np

    from corral.theory.delay import fault_theory

    pbar, pbar_d, yaw, yaw_d, shaped = (np.asarray(x, dtype=float) for x in zip(*history))
    grew = np.flatnonzero(np.diff(shaped, prepend=0.0))  # ticks where some reference was scaled
    return fault_theory(scenario, pbar, pbar_d, yaw, yaw_d, int(grew[-1]) if grew.size else -1)


def trackers_of(scenario: Scenario, *, rigid_body: bool = True) -> dict[int, Law]:
    """With ``[control] tracking = "onboard"``: UAV id -> the vehicle's own half of its law,
    which flies its agent's references (:meth:`corral.law_interface.OnboardLaw.track`); empty
    otherwise. ``rigid_body``: the plant is a rigid body (not the ideal plant)."""
    if scenario.control.tracking != "onboard":
        return {}
    out = {u.id: make_law(scenario, k, rigid_body=rigid_body) for k, u in enumerate(scenario.uav)}
    bound = reference_bound(as_flown(scenario))
    for tracker in out.values():
        if hasattr(tracker, "reference_bound"):  # (the paper's loops keep the reference off the walls)
            tracker.reference_bound = bound
    return out


class Observed(NamedTuple):
    """What the metrics need of a state: beta (m) and the Euler angles (rad)."""

    beta: tuple[float, float, float]
    euler: tuple[float, float, float]


def observed(law, state: State):
    """``state`` as the metrics take it: the law's own observation where it has one (the
    paper's, the linear law's: the same floats as its share), else beta = p - Delta under
    its offset and the Euler angles of the state's attitude."""
    if hasattr(law, "observe"):
        return law.observe(state)
    delta = offset_at(law.offset, state.t_s).value
    p = state.pos_world_m
    return Observed((p[0] - delta[0], p[1] - delta[1], p[2] - delta[2]), euler_from_quat(state.quat_wxyz))


REFERENCE_WALL_FRACTION = 0.05  # a vehicle tracking onboard keeps its reference this fraction of the width off a wall


def reference_bound(scenario: Scenario) -> tuple[float, float, float]:
    """|p-bar_d| per axis at ``REFERENCE_WALL_FRACTION`` of the width off each wall (the
    transform (2): p-bar = ln((beta - L) / (U - beta))); no bound on an axis without walls.
    Under a link's delay the consensus (3a) can drift towards a wall, and a reference close to
    it leaves the vehicle's tracking errors no room: tracking onboard, the vehicle goes no
    closer."""
    f = REFERENCE_WALL_FRACTION
    edge = math.log((1.0 - f) / f)
    return tuple(math.inf if b is None else edge for b in scenario.box.bounds)  # type: ignore[return-value]


def uav_result(
    state, beta, yaw, metrics: SwarmMetrics, index: int, controller, period_s: float, *, vehicle=None, law_fault=None
) -> UavResult:
    """One UAV's part of the summary: where it ended, and what its vehicle went through (the
    thrust, saturation and governor's figures from ``vehicle``'s loops where it tracks
    onboard, else from the agent's ``controller``)."""
    vehicle = controller if vehicle is None else vehicle
    return UavResult(
        state.pos_world_m,
        beta,
        yaw,
        missing_shares=controller.missing_shares,
        max_tilt_deg=metrics.max_tilt_deg(index),
        flipped=metrics.flipped(index),
        max_body_rate_rad_s=metrics.max_body_rate_rad_s(index),
        max_thrust_fraction=vehicle.max_thrust_fraction,
        saturated_ticks=vehicle.saturated_ticks,
        governor_active_s=vehicle.governor_ticks * period_s,
        **metrics.events(index),
        **(law_fault or {}),
    )


def trimmed_values(agents: list[AgentProtocol], normals: Optional[list[int]]) -> int:
    """The values the normals' agents (indices ``normals``) left out of (3), summed."""
    return sum(sum(agents[k].controller.trimmed.values()) for k in normals or [])


def resilient_result(result: UavResult, agent: AgentProtocol) -> UavResult:
    """``result`` with the agent's W-MSR trimming per in-neighbour and, for a liar, its lies."""
    return msgspec.structs.replace(
        result,
        trimmed_from={str(j): n for j, n in sorted(agent.controller.trimmed.items())},
        lies=agent.lies if agent.ever_lied else msgspec.UNSET,
    )


def write_summary(summary: RunSummary, path: Optional[Path]) -> None:
    """Write the summary as JSON to ``path`` ("-" or None: stdout)."""
    text = msgspec.json.format(msgspec.json.encode(summary), indent=2).decode()
    if path is None or str(path) == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(path).write_text(text + "\n")

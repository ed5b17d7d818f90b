"""UAV i's side of the per-tick protocol, as a state machine without I/O.

The same object runs inside ``corral sim`` (:mod:`corral.sim.runner`) and inside the agent
process (:mod:`corral.agents.process`, which only wires Zenoh to it); both feed it the same events
and it calls the same two ``send`` functions, so the two runners compute the same floats.

Events, in the order the wire delivers them:

- :meth:`AgentProtocol.on_state` (state of tick k): the share of tick k goes out at once
  (it depends on the own state only), then the command as soon as it can;
- :meth:`AgentProtocol.on_share` (an in-neighbour's share): kept by tick; it may complete
  the command waiting for tick k;
- :meth:`AgentProtocol.on_config` (a configuration version from the supervisor);
- :meth:`AgentProtocol.overdue` (the caller's clock): a neighbour that stays silent.

The rule (lockstep): the command answering tick k uses exactly the in-neighbours' shares
of tick k - D (D the scenario's ``[clock] share_delay_ticks``, 0 by default; none for k < D),
and waits for all of them (bounded by the caller's ``overdue``). With D = 1 those shares are
usually in before the state of tick k: the command goes out at once, one wake-up a tick.
Realtime: the command uses the newest share of each neighbour, at once.

Edge faults (:mod:`corral.faults.edge`, in the configuration): on a faulted edge j -> i the
share of tick m *arrives* at tick m + D + d(m), or never (:class:`corral.faults.edge_line.EdgeLine`),
and the command of tick k uses the newest share of j that has arrived by tick k (lockstep:
it waits for that tick's share to be here; realtime: the newest received one of those).
A neighbour none of whose shares has arrived yet is left out of the sum (3), as a
missing share is; with every neighbour left out, the reference holds still.

A state seen a second time
(the plant re-sends while commands are late) gets the same share and command again. A
newer state overtakes one still waiting: that one is answered with the shares it has.

Configuration: the plant stamps each state with the version it adopted at that tick. A
state whose version is not the one in force is *parked*; :meth:`AgentProtocol.unpark`
(called by the process's main thread, because re-wiring declares Zenoh subscribers,
which is not done inside a callback) takes parked states in order and, before the first
state of a new version, returns that version's in-neighbours for the caller to wire, then
:meth:`AgentProtocol.adopt` switches graph and offset at exactly that tick. So every agent
switches at the same tick. Nothing here locks: the caller serialises the calls.

Validation (:mod:`corral.validate`): every event's message is checked before it is
taken; a rejected one changes nothing and is counted in ``rejected`` (key -> reason ->
count). States: valid values, ticks in order, a re-sent tick equal to the first, at most
``STATE_AHEAD_TICKS`` ahead of the newest unless the next tick confirms the jump. Shares:
valid and plausible values, ticks in order per neighbour and within
``SHARE_AHEAD_TICKS`` (realtime: ``SHARE_AHEAD_S``) ahead and ``SHARE_BEHIND_S`` behind the
own newest state.

A future tick is not always foreign: it is what an agent sees while its *own* clock is
behind the swarm's, before its first state (restarted, or started late, its
in-neighbours' shares come before the plant's first state for it) or after it heard no
state for longer than ``SHARE_AHEAD_S`` (stopped by SIGSTOP, its link stalled), by as
much as the swarm flew on meanwhile. Such a message is dropped all the same, but counted
in ``out_of_sync``, not ``rejected``: a future tick while the agent has no state, or,
realtime, one ahead of its newest state by no more than the wall time since it took it
(the ``now_s`` the caller passes) plus ``SHARE_AHEAD_S``, once that time passed
``SHARE_AHEAD_S``; and, for as long after such a silence ended as it lasted, one ahead of
the state before the silence by no more than the wall time since that state plus
``SHARE_AHEAD_S`` (the state that ended the silence may be as old as the silence was long:
held in a queue, or in the agent itself under SIGSTOP). Anything farther ahead is
rejected as before, and so is every future tick to an agent that has a state in
lockstep, where the plant waits for every agent.

A lying agent (an adversary of the configuration in force: the scenario's ``[[adversary]]``
or a live ``corral fault lie``, :mod:`corral.agents.adversary`) sends its
:class:`~corral.agents.adversary.Liar`'s share in place of the honest one (and the same one
again to a re-sent state); its commands come from its true state as any agent's. A version
that changes this UAV's adversary switches its lie at the version's tick, like the graph.

What goes to the plant is, with ``[control] tracking = "onboard"`` (the default), the
in-neighbours' sums of (3) for the tick's state
(:meth:`corral.agents.controller.Controller.reference`), whose own terms the vehicle takes
from its own newest state; with ``"agent"`` the thrust and torque (or attitude set-point), in
realtime computed for the state predicted over the plant's measured command delay
(:mod:`corral.agents.predictor`; lockstep has none to predict over).
Configurations: newer versions only, well formed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Optional

import msgspec

from corral import keys
from corral.agents.adversary import Liar
from corral.agents.controller import Controller
from corral.agents.predictor import Predictor
from corral.config import neighbours_of
from corral.faults.edge_line import EdgeLine
from corral.messages import (
    LAW_FAULT_REASON_MAX,
    AttitudeCommand,
    Command,
    Config,
    LawFault,
    ReferenceCommand,
    Share,
    State,
    TorqueCommand,
)
from corral.offsets import offset_at
from corral.scenario import Adversary
from corral.swarm import SwarmView
from corral.transform import Bounds
from corral.validate import (
    CONFLICT,
    FUTURE,
    SHARE_AHEAD_S,
    SHARE_AHEAD_TICKS,
    SHARE_BEHIND_S,
    Limits,
    Rejections,
    TickGate,
    check_command,
    check_config,
    check_share,
    check_state,
)

COMMANDS = (TorqueCommand, AttitudeCommand, ReferenceCommand)  # what a law may answer with


def _one_line(exc: BaseException) -> str:
    """An exception as one line: ``ValueError: what it said`` (its name alone where saying
    raises too)."""
    try:
        text = str(exc).strip().splitlines()
    except Exception:  # (a user's exception whose __str__ fails)
        text = []
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


KEEP_TICKS = 64  # lockstep: shares kept per neighbour, and answers kept for re-sent states
STATE_AHEAD_TICKS = 2  # a state this far ahead of the newest is taken at once (the plant steps by 1)


class AgentProtocol:
    """The protocol of UAV ``controller.uav_id``; ``send_share`` and ``send_command``
    put one message on the wire (or, in ``corral sim``, hand it to the other UAVs)."""

    def __init__(
        self,
        controller: Controller,
        view: SwarmView,
        *,
        limits: Limits,
        lockstep: bool,
        send_share: Callable[[Share], None],
        send_command: Callable[[Command], None],
        bounds: Optional[tuple[Bounds, Bounds, Bounds]] = None,
        share_delay_ticks: int = 0,
    ) -> None:
        self.controller = controller
        # lockstep: the command of tick k uses the in-neighbours' shares of tick k - this (the
        # scenario's [clock] share_delay_ticks; realtime: the newest, whatever this is)
        self.share_delay_ticks = share_delay_ticks if lockstep else 0
        self.by_need = False  # lockstep: the shares each command uses are chosen per edge (self.need)
        # an adversary of the configuration (agents.adversary): its shares lie from start_s on; its
        # commands do not. ``bounds``: the box's, where a lie stays (None: unbounded)
        self.bounds = bounds if bounds is not None else (None, None, None)
        self.liar: Optional[Liar] = None
        self.adversary: Optional[Adversary] = None
        self.past_lies = 0  # lies of the liars before this one (a lie changed or stopped live)
        self.ever_lied = False  # whether any configuration made this agent a liar
        self.true_share: Optional[Share] = None  # the honest share of the newest tick taken
        # the law's failures (corral.messages.LawFault): how many ticks, the first (tick, what)
        self.law_faults = 0
        self.first_law_fault: Optional[tuple[int, str]] = None
        self.good_share: Optional[Share] = None  # the law's newest share that the wire takes
        self.share_fault: Optional[LawFault] = None  # the newest tick whose share failed
        self.uav_id = controller.uav_id
        self.view = view
        self.limits = limits
        self.ids = tuple(view.ids)
        self.rejected = Rejections()
        self.out_of_sync = Rejections()  # future ticks dropped while the own clock was behind (docstring)
        self.state_key = keys.uav(self.uav_id, "state")
        self.state_gate = TickGate(resync=True)
        self.newest_state: Optional[State] = None
        self.newest_state_at_s = 0.0  # the caller's clock when the newest state was taken
        # realtime: the newest silence of the own clock (no state for over SHARE_AHEAD_S): the
        # tick and the caller's clock of the state before it, and when the next state ended it
        self.silence: Optional[tuple[int, float, float]] = None
        self.share_gates: dict[int, TickGate] = {}  # j -> its ticks
        self.last_share: dict[int, Share] = {}  # j -> the newest share taken
        self.share_behind_ticks = max(KEEP_TICKS, round(SHARE_BEHIND_S / controller.control_period_s))
        self.lockstep = lockstep
        # realtime: shares may run ahead of the own state by SHARE_AHEAD_S (lockstep: 2 ticks)
        self.share_ahead_ticks = (
            SHARE_AHEAD_TICKS
            if lockstep
            else max(SHARE_AHEAD_TICKS, round(SHARE_AHEAD_S / controller.control_period_s))
        )
        # realtime: the command is for the state predicted over the plant's measured delay
        # "onboard": the vehicle takes the own terms of (3) from its own newest state, nothing to predict
        self.onboard = controller.control.tracking == "onboard"
        predict = not lockstep and controller.control.delay_prediction == "on"
        self.predictor = (
            Predictor(mass_kg=controller.vehicle.mass_kg, period_s=controller.control_period_s)
            if predict and not self.onboard
            else None
        )
        self.send_share, self.send_command = send_share, send_command
        self.version = min(view.configs)
        self.shares: dict[int, dict[int, Share]] = {}  # j -> tick -> share (lockstep)
        self.latest: dict[int, Share] = {}  # j -> newest share (realtime)
        self.shares_from: dict[int, list[int]] = {}  # j -> [shares received, newest tick]
        self.parked: list[State] = []  # states waiting for a configuration to be adopted
        self.current: Optional[State] = None  # the state whose command waits for shares
        self.current_since_s = 0.0
        self.missing: set[int] = set()  # lockstep: in-neighbours whose share of the current tick is not in
        self.newest_share_tick = -1  # of any neighbour (no share of a later tick: all of this one are missing)
        self.answered: dict[int, tuple[Share, Optional[Command]]] = {}  # tick -> what went out
        self.period_s = controller.control_period_s
        self.lines: dict[int, EdgeLine] = {}  # j -> the faults on edge j -> i (faulted edges only)
        self.need: dict[int, int] = {}  # with faults: j -> the share tick the waiting command uses
        self.held: dict[int, Share] = {}  # with faults: j -> the share last used (kept past the buffer)
        self.wired_at: dict[int, int] = {}  # j -> the first own tick after j was wired: its shares from there are sure
        self.first_tick: Optional[int] = None  # of the first state taken (0, unless the agent joined late)
        self.keep_ticks = KEEP_TICKS
        self.used: tuple[int, dict[int, Share]] = (-1, {})  # the last command's tick and shares
        self._set_lines(view.configs[self.version], first_tick=0)
        self._set_liar(view.configs[self.version])

    @property
    def lies(self) -> int:
        """Shares this agent sent that were not the honest one, over the run."""
        return self.past_lies + (self.liar.lies if self.liar is not None else 0)

    def _set_liar(self, config: Config) -> None:
        """The lie of ``config`` for this UAV, from the version's tick on (its ``start_s``,
        which the supervisor set to the edit's time, counts the ramp; a restarted agent
        ramps on from there as the scenario's liar does); the same adversary as before goes
        on as it was (a frozen share stays frozen)."""
        adversary = next((a for a in config.adversaries if a.id == self.uav_id), None)
        if adversary == self.adversary:
            return
        self.past_lies = self.lies
        self.adversary = adversary
        if adversary is None:
            self.liar = None
            return
        self.ever_lied = True
        self.liar = Liar(adversary, self.bounds)

    # -- events -------------------------------------------------------------------------
    def on_state(self, state: State, now_s: float = 0.0) -> bool:
        """Take the state of a tick; False if it is parked (call :meth:`unpark`). A state
        that is not valid is counted and dropped (True: nothing to do)."""
        reason = check_state(state, self.limits)
        if reason is None:
            newest = self.newest_state
            if newest is not None and state.tick == newest.tick:
                reason = None if state == newest else CONFLICT
            else:
                high = None if newest is None else newest.tick + STATE_AHEAD_TICKS
                reason = self.state_gate.admit(state.tick, 0, high)
        if reason is not None:
            behind = reason == FUTURE and self._behind(state.tick, now_s)
            (self.out_of_sync if behind else self.rejected).add(self.state_key, reason)
            return True
        if newest is not None and now_s - self.newest_state_at_s > SHARE_AHEAD_S:
            self.silence = (newest.tick, self.newest_state_at_s, now_s)
        self.newest_state, self.newest_state_at_s = state, now_s
        if state.config_version != self.version or self.parked:
            self.parked.append(state)
            return False
        self._take(state, now_s)
        return True

    def on_share(self, j: int, share: Share, now_s: float = 0.0) -> None:
        """Take in-neighbour ``j``'s share (if valid; else count and drop it; ``now_s``: the
        caller's clock, as :meth:`on_state`'s, to tell a share ahead of an agent that fell
        behind from a foreign one)."""
        tick = share.tick
        reason = check_share(share, self.limits)
        if reason is None:
            last = self.last_share.get(j)
            if last is not None and tick == last.tick:
                if share != last:
                    reason = CONFLICT
                else:
                    return  # the same share again (its state was re-sent): nothing new
            else:
                gate = self.share_gates.get(j)
                if gate is None:
                    gate = self.share_gates[j] = TickGate()
                own = -1 if self.newest_state is None else self.newest_state.tick
                reason = gate.admit(tick, own - self.share_behind_ticks, own + self.share_ahead_ticks)
        if reason is not None:
            behind = reason == FUTURE and self._behind(tick, now_s)
            (self.out_of_sync if behind else self.rejected).add(keys.uav(j, "share"), reason)
            return
        self.last_share[j] = share
        if tick > self.newest_share_tick:
            self.newest_share_tick = tick
        seen = self.shares_from.get(j)
        if seen is None:
            seen = self.shares_from[j] = [0, -1]
        seen[0] += 1
        if tick > seen[1]:
            seen[1] = tick
        if not self.lockstep:
            self.latest[j] = share  # realtime: the newest is all that counts
            if j not in self.lines:
                return  # (a faulted edge keeps its shares until they arrive)
        ticks = self.shares.get(j)
        if ticks is None:
            ticks = self.shares[j] = {}
        ticks[tick] = share
        if len(ticks) > self.keep_ticks:
            del ticks[next(iter(ticks))]  # the oldest (a neighbour's shares come in tick order)
        if not self.lockstep:
            return
        missing = self.missing  # empty unless a state waits
        if j in missing and (self.need[j] if self.by_need else self.current.tick) == tick:
            missing.discard(j)
            if not missing:
                self._command(self._available(tick))

    def _behind(self, tick: int, now_s: float) -> bool:
        """Whether a future ``tick`` is one the swarm reached while this agent's own clock
        was behind (the module docstring), not a foreign one."""
        newest = self.newest_state
        if newest is None:
            return True  # no clock of its own yet
        if self.lockstep:
            return False  # the plant waits for every agent: the swarm never flies on without one
        if now_s - self.newest_state_at_s > SHARE_AHEAD_S:  # silent now
            anchor_tick, anchor_s = newest.tick, self.newest_state_at_s
        elif self.silence is not None and now_s - self.silence[2] <= self.silence[2] - self.silence[1]:
            # a silence ended lately, and the state that ended it may be as old as the silence
            # was long (held in a queue, or in a process under SIGSTOP, while the swarm flew on)
            anchor_tick, anchor_s, _ = self.silence
        else:
            return False
        return (tick - anchor_tick) * self.period_s <= now_s - anchor_s + SHARE_AHEAD_S

    def on_config(self, config: Config) -> bool:
        """Keep a configuration version (a newer, well-formed one; the one already kept
        again is ignored); True if parked states may now go on."""
        known = self.view.configs.get(config.version)
        if known is not None and known == config:
            return False
        reason = check_config(config, self.ids, max(self.view.configs))
        if reason is not None:
            self.rejected.add(keys.CONFIG, reason)
            return False
        self.view.add_config(config)
        return bool(self.parked)

    def overdue_at(self, wait_s: float) -> Optional[float]:
        """When the waiting state becomes overdue (:meth:`overdue`), on its clock; None: none waits."""
        return None if self.current is None else self.current_since_s + wait_s

    def overdue(self, now_s: float, wait_s: float) -> bool:
        """Answer the waiting state with the shares there are, if it waited over ``wait_s``."""
        if self.current is not None and now_s - self.current_since_s > wait_s:
            self._command(self._available(self.current.tick))
            return True
        return False

    # -- configuration ------------------------------------------------------------------
    def unpark(self, now_s: float = 0.0) -> Optional[tuple[int, dict[int, float]]]:
        """Take parked states in order. Returns (version, in-neighbours) when the next one
        needs a version whose configuration is here: wire those, then :meth:`adopt` it and
        call again. None when nothing is left, or the configuration has not come yet."""
        while self.parked:
            state = self.parked[0]
            if state.config_version == self.version:
                self.parked.pop(0)
                self._take(state, now_s)
                continue
            config = self.view.configs.get(state.config_version)
            if config is None:
                return None  # not here yet: on_config will say when
            return config.version, neighbours_of(config, self.uav_id)
        return None

    def adopt(self, version: int, neighbours: dict[int, float]) -> None:
        """Switch to ``version`` at the tick of the first parked state that carries it."""
        for j in list(self.shares):
            if j not in neighbours:
                del self.shares[j]
                self.latest.pop(j, None)
        for j in list(self.wired_at):
            if j not in neighbours:
                del self.wired_at[j]
                self.held.pop(j, None)
        if self.first_tick is not None:  # an edge this version adds: heard from the version's first tick
            for j in neighbours:
                self.wired_at.setdefault(j, self.parked[0].tick)
        self.controller.neighbours = dict(neighbours)
        self.view.adopt(version, self.parked[0].t_s)
        self.controller.offset = self.view.offset(self.uav_id, version)
        self.version = version
        self._set_lines(self.view.configs[version], first_tick=self.parked[0].tick)
        self._set_liar(self.view.configs[version])
        current = self.current
        if current is not None and self.lockstep:  # the state still waiting: for its new neighbours
            shares = self.shares
            if self.by_need:
                need = self.need = self._needed(current.tick)
                self.missing = {j for j, m in need.items() if self._awaited(j, m)}
            else:
                self.missing = {j for j in neighbours if current.tick not in shares.get(j, ())}
            if not self.missing:
                self._command(self._available(current.tick))

    def _set_lines(self, config: Config, first_tick: int) -> None:
        """The delay lines of ``config``'s faults on this UAV's in-edges; a line whose faults
        did not change goes on as it was (its shares in flight, its burst chains)."""
        lines: dict[int, EdgeLine] = {}
        i = self.uav_id
        for j in self.controller.neighbours:
            indices = [k for k, f in enumerate(config.faults) if f.applies_to(j, i)]
            if not indices:
                continue
            faults = [config.faults[k] for k in indices]
            line = self.lines.get(j)
            if line is None or line.seed != config.fault_seed:
                line = EdgeLine(
                    j, i, faults, indices, seed=config.fault_seed, period_s=self.period_s, first_tick=first_tick
                )
            elif line.faults != tuple(faults) or line.indices != tuple(indices):
                line.set_faults(faults, indices)
            lines[j] = line
        self.lines = lines
        self.by_need = bool(lines) or self.share_delay_ticks > 0
        # (j's shares may run SHARE_AHEAD_TICKS ahead of the own state; one more for the tick itself)
        self.keep_ticks = max([KEEP_TICKS] + [line.max_delay_ticks + SHARE_AHEAD_TICKS + 2 for line in lines.values()])

    def share_age_s(self) -> dict[int, float]:
        """Per in-neighbour, how old the share the last command used was, s (its state's
        time minus the share's); a neighbour it had no share of is absent."""
        tick, shares = self.used
        return {j: (tick - s.tick) * self.period_s for j, s in shares.items()}

    def lost_shares(self) -> int:
        """Shares the edge faults lost so far (summed over the in-edges)."""
        return sum(line.lost for line in self.lines.values())

    # -- the law, contained ------------------------------------------------------------
    def _law_failed(self, tick: int, why: str) -> LawFault:
        """Count one failure of the law, at ``tick``; the LawFault that answers the tick."""
        why = why[:LAW_FAULT_REASON_MAX]
        self.law_faults += 1
        if self.first_law_fault is None:
            self.first_law_fault = (tick, why)
        return LawFault(tick, why)

    def _law_share(self, state: State) -> Share:
        """The law's share of ``state``. One that raises, is not a Share of the tick or is
        one the wire refuses counts as a failure of the tick (its command is then a
        LawFault); the neighbours get the law's last good share again, stamped with the
        tick (else beta itself), so that lockstep flies on."""
        try:
            share = self.controller.share(state)
            if not isinstance(share, Share) or share.tick != state.tick:
                why = f"share() returned {repr(share)[:40]}, not the Share of tick {state.tick}"
            else:
                refused = check_share(share, self.limits)
                why = None if refused is None else f"its share is refused by the wire ({refused})"
        except Exception as exc:  # (a law of the user's: anything may go wrong)
            why = _one_line(exc)
        if why is None:
            self.good_share = share
            return share
        self.share_fault = self._law_failed(state.tick, f"in share(): {why}")
        last = self.good_share
        if last is not None:
            return msgspec.structs.replace(last, tick=state.tick, t_s=state.t_s)
        delta = offset_at(self.controller.offset, state.t_s)
        p, v = state.pos_world_m, state.vel_world_m_s
        beta = tuple(p[k] - delta.value[k] for k in range(3))
        rate = tuple(v[k] - delta.rate[k] for k in range(3))
        return Share(state.tick, state.t_s, beta, rate, 0.0, 0.0)  # type: ignore[arg-type]

    def _law_command(self, state: State, shares: dict[int, Share]) -> Command:
        """The law's command answering ``state`` (tracking onboard: its reference; realtime on
        the agent: for the state predicted over the delay). One that raises, is none or is
        refused by the wire (:func:`corral.validate.check_command`) is a :class:`LawFault`."""
        fault = self.share_fault
        if fault is not None and fault.tick == state.tick:
            return fault
        predictor = self.predictor
        try:
            if self.onboard:  # the sums of (3), for the vehicle to fly (its loops count the governor's ticks)
                command = self.controller.reference(state, shares)
            elif predictor is None:
                command = self.controller.command(state, shares)
            else:  # realtime: for the state when the command will act (agents.predictor)
                command = self.controller.command(predictor.ahead(state), shares)
            refused = check_command(command, self.limits) if isinstance(command, COMMANDS) else "no command"
            if refused is None and command.tick != state.tick:
                refused = f"it answers tick {command.tick}"
        except Exception as exc:  # (a law of the user's)
            return self._law_failed(state.tick, f"in command(): {_one_line(exc)}")
        if refused is not None:
            what = type(command).__name__ if isinstance(command, COMMANDS) else repr(command)[:40]
            return self._law_failed(state.tick, f"its command ({what}) is refused by the wire ({refused})")
        if predictor is not None:
            predictor.command_sent(command)
        return command

    # -- the rule -----------------------------------------------------------------------
    def _take(self, state: State, now_s: float) -> None:
        answered = self.answered.get(state.tick)
        if answered is not None:  # the plant re-sent: answer the same again
            share, command = answered
            self.send_share(share)
            if command is not None:
                self.send_command(command)
            return
        if self.first_tick is None:
            self.first_tick = state.tick
            self.wired_at = dict.fromkeys(self.controller.neighbours, state.tick)
        if self.current is not None:  # a newer state overtakes one still waiting
            self._command(self._available(self.current.tick))
        share = self.true_share = self._law_share(state)
        if self.liar is not None:
            share = self.liar.lie(share)
        self.send_share(share)
        answered = self.answered
        answered[state.tick] = (share, None)
        answered.pop(state.tick - KEEP_TICKS, None)
        self.current, self.current_since_s = state, now_s
        if not self.lockstep:
            self._command(self._arrived(state.tick) if self.lines else dict(self.latest))
            return
        tick, shares = state.tick, self.shares  # wait for the in-neighbours' shares of this tick
        if self.by_need:  # delayed, or with faults: of the tick each edge's newest arrival has (none: -1)
            need = self.need = self._needed(tick)
            self.missing = {j for j, m in need.items() if self._awaited(j, m)}
        elif tick > self.newest_share_tick:  # none of them is here yet (the usual case in corral sim)
            self.missing = set(self.controller.neighbours)
        else:
            self.missing = {j for j in self.controller.neighbours if tick not in shares.get(j, ())}
        if not self.missing:
            self._command(self._available(tick))

    def _available(self, tick: int) -> dict[int, Share]:
        shares = self.shares
        if self.by_need:
            out = {}
            for j, m in self.need.items():
                if j not in self.lines and m < self.wired_at.get(j, 0):
                    continue  # (delayed, from before this agent heard j: whether it came is a race, so none is used)
                share = self._share(j, m) if m >= 0 else None
                if share is None and 0 <= m < self.wired_at.get(j, 0):
                    share = self._newest_up_to(j, m)  # sent before this agent heard j: never coming
                if share is not None:
                    out[j] = self.held[j] = share
            return out
        return {j: shares[j][tick] for j in self.controller.neighbours if tick in shares.get(j, ())}

    def _share(self, j: int, tick: int) -> Optional[Share]:
        """j's share of ``tick`` if it is here: in the buffer, or the one last used (a burst
        of loss can keep the newest arrived share in use longer than the buffer keeps it)."""
        share = self.shares.get(j, {}).get(tick)
        if share is None and (held := self.held.get(j)) is not None and held.tick == tick:
            return held
        return share

    def _awaited(self, j: int, m: int) -> bool:
        """Lockstep with faults: wait for j's share of tick ``m``? Not for none (-1), one that
        is here, or one j sent before this agent heard it (a restarted agent, an edge added
        by an edit: that share never comes; the newest received before it is used, if any)."""
        return m >= self.wired_at.get(j, 0) and self._share(j, m) is None

    def _newest_up_to(self, j: int, m: int) -> Optional[Share]:
        """The newest share of j received at or before tick ``m`` (the buffer, or the one last used)."""
        ticks = self.shares.get(j, {})
        share = next((ticks[t] for t in reversed(ticks) if t <= m), None)
        held = self.held.get(j)
        if held is not None and held.tick <= m and (share is None or held.tick > share.tick):
            return held
        return share

    def _needed(self, tick: int) -> dict[int, int]:
        """Delayed or with faults: per in-neighbour, the tick of its newest share arrived by
        ``tick`` (a share of tick m arrives at m + share_delay_ticks + the faults' delay)."""
        lines, heard = self.lines, tick - self.share_delay_ticks
        if heard < 0:
            return dict.fromkeys(self.controller.neighbours, -1)
        return {j: (lines[j].newest_at(heard) if j in lines else heard) for j in self.controller.neighbours}

    def _arrived(self, tick: int) -> dict[int, Share]:
        """Realtime with faults: the newest share of each neighbour, of those that have
        arrived by ``tick`` on a faulted edge (the newest received at or before the newest
        arrival: one the wire lost is not waited for)."""
        out = dict(self.latest)
        for j, line in self.lines.items():
            newest = line.newest_at(tick)
            share = self._share(j, newest)
            if share is None:
                share = self._newest_up_to(j, newest)
            if share is None:
                out.pop(j, None)
            else:
                out[j] = self.held[j] = share
        return out

    def _command(self, shares: dict[int, Share]) -> None:
        state = self.current
        self.current = None
        self.missing = set()
        command = self._law_command(state, shares)
        self.used = (state.tick, shares)
        self.answered[state.tick] = (self.answered[state.tick][0], command)
        self.send_command(command)

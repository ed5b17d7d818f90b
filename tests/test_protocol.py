"""The per-tick protocol as pure state machines, without processes: the agent's
(:mod:`corral.agents.lockstep`) and the plant's (:mod:`corral.plant.clock`). ``corral sim`` and the
processes of ``corral up`` both drive these objects; here a test drives them by hand."""

from __future__ import annotations

import math

import msgspec
import pytest

from corral.agents.controller import from_scenario
from corral.agents.lockstep import KEEP_TICKS, AgentProtocol
from corral.config import initial_config
from corral.messages import AttitudeCommand, Config, EdgeWeight, OffsetTransition, State, TorqueCommand
from corral.offsets import ConstantOffset, offset_at
from corral.plant.clock import PlantClock, failsafe, hold_point
from corral.plant.ideal import IdealPlant
from corral.plant.mujoco_plant import MujocoPlant
from corral.scenario import Failsafe, load
from corral.swarm import SwarmView
from corral.validate import limits_of

from conftest import TOPOLOGIES, agent_tracking

# directed ring 1 -> 2 -> 3 -> 4 -> 1, tracking on the agent: the protocol of commands that
# carry thrust and torque (tests/test_onboard.py has the references' part)
PAPER = agent_tracking(load(TOPOLOGIES / "paper-sim.toml"))
IDS = PAPER.ids


class Agent:
    """An AgentProtocol of the paper's UAV ``uid`` and what it sent."""

    def __init__(self, uid: int, *, lockstep: bool = True) -> None:
        self.shares, self.commands = [], []
        self.p = AgentProtocol(
            from_scenario(PAPER, IDS.index(uid)),
            SwarmView(IDS, initial_config(PAPER)),
            limits=limits_of(PAPER),
            lockstep=lockstep,
            send_share=self.shares.append,
            send_command=self.commands.append,
        )


def states(tick: int = 0, version: int = 0) -> list[State]:
    plant = IdealPlant(PAPER)
    plant.tick, plant.t_s = tick, tick * PAPER.control_period_s
    return [msgspec.structs.replace(s, config_version=version) for s in plant.states()]


def share_of(uid: int, tick: int = 0):
    """The share UAV ``uid`` sends for tick ``tick`` (from a protocol of its own)."""
    a = Agent(uid)
    a.p.on_state(states(tick)[IDS.index(uid)])
    return a.shares[0]


def test_lockstep_sends_the_share_at_once_and_the_command_once_every_in_neighbour_s_share_of_the_tick_is_in():
    a = Agent(2)  # hears 1 only
    assert a.p.on_state(states()[1])
    assert len(a.shares) == 1 and a.shares[0].tick == 0 and a.commands == []
    a.p.on_share(1, share_of(1))
    assert len(a.commands) == 1 and a.commands[0].tick == 0
    a.p.on_share(1, share_of(1, tick=1))  # a share ahead of the own state waits for it
    assert len(a.commands) == 1
    a.p.on_state(states(tick=1)[1])
    assert [c.tick for c in a.commands] == [0, 1]
    reference = from_scenario(PAPER, 1)  # the controller alone, given exactly that share
    reference.share(states()[1])
    assert a.commands[0] == reference.command(states()[1], {1: share_of(1)})
    assert a.p.controller.missing_shares == 0


def test_a_re_sent_state_gets_the_same_answer_again_without_computing_anew():
    a = Agent(2)
    a.p.on_state(states()[1])
    a.p.on_share(1, share_of(1))
    t_last = a.p.controller.t_last_s
    a.p.on_state(states()[1])
    assert a.shares == [a.shares[0]] * 2 and a.commands == [a.commands[0]] * 2
    assert a.p.controller.t_last_s == t_last


def test_a_newer_state_overtakes_one_still_waiting_and_a_silent_neighbour_is_overdue():
    a = Agent(2)
    a.p.on_state(states(0)[1], now_s=0.0)
    a.p.on_state(states(1)[1], now_s=0.1)  # tick 0 is answered with the shares it has (none)
    assert [c.tick for c in a.commands] == [0] and a.p.controller.missing_shares == 1
    assert a.p.overdue_at(wait_s=10.0) == 10.1  # (the agent's main thread sleeps until then)
    assert not a.p.overdue(now_s=5.0, wait_s=10.0)
    assert a.p.overdue(now_s=10.2, wait_s=10.0)
    assert [c.tick for c in a.commands] == [0, 1] and a.p.controller.missing_shares == 2
    assert a.p.overdue_at(wait_s=10.0) is None  # nothing waits: no deadline


def test_realtime_commands_at_once_with_the_newest_share_of_each_neighbour():
    a = Agent(2, lockstep=False)
    a.p.on_state(states(0)[1])
    assert [c.tick for c in a.commands] == [0]  # no share yet: at once, without it
    a.p.on_share(1, share_of(1, tick=0))
    a.p.on_state(states(1)[1])
    assert [c.tick for c in a.commands] == [0, 1]


def test_future_ticks_while_the_own_clock_is_behind_are_out_of_sync_not_rejected():
    """A restarted agent hears its neighbours before its first state; a stopped one, its
    clock silent, sees the swarm's ticks ahead by the time it was away. Those are counted
    apart from what validation rejects; a tick farther ahead than that is rejected."""
    future = {"future-tick": 1}
    fresh = Agent(2, lockstep=False)  # restarted at tick 700: no state of its own yet
    fresh.p.on_share(1, share_of(1, tick=700), now_s=50.0)
    assert fresh.p.out_of_sync.by_key == {"uav/1/share": future} and fresh.p.rejected.by_key == {}
    fresh.p.on_state(states(700)[1], now_s=50.01)
    fresh.p.on_share(1, share_of(1, tick=701), now_s=50.02)  # in sync now: taken
    assert fresh.p.latest[1].tick == 701 and fresh.p.rejected.by_key == {}

    stopped = Agent(2, lockstep=False)
    stopped.p.on_state(states(100)[1], now_s=1.0)
    stopped.p.on_share(1, share_of(1, tick=400), now_s=1.02)  # its clock is current: 3 s ahead is foreign
    assert stopped.p.rejected.by_key == {"uav/1/share": future}
    stopped.p.on_share(1, share_of(1, tick=401), now_s=4.0)  # 3 s later, 3 s ahead: the swarm flew on
    stopped.p.on_share(1, share_of(1, tick=10_000), now_s=4.0)  # 99 s ahead: more than it was away
    assert stopped.p.out_of_sync.by_key == {"uav/1/share": future}
    assert stopped.p.rejected.by_key == {"uav/1/share": {"future-tick": 2}}
    stopped.p.on_state(states(402)[1], now_s=4.0)  # the plant's jump: out of sync, then confirmed
    stopped.p.on_state(states(403)[1], now_s=4.01)
    assert stopped.p.newest_state.tick == 403
    assert stopped.p.out_of_sync.by_key == {"uav/1/share": future, "uav/2/state": future}

    # woken from SIGSTOP, the first state it takes is one queued before the stop: its clock
    # is still 3 s behind, although it has just taken a state
    woken = Agent(2, lockstep=False)
    woken.p.on_state(states(100)[1], now_s=1.0)
    woken.p.on_state(states(101)[1], now_s=4.0)  # of before the stop
    woken.p.on_share(1, share_of(1, tick=400), now_s=4.01)
    woken.p.on_share(1, share_of(1, tick=10_000), now_s=4.01)  # more than it was away: foreign
    woken.p.on_state(states(402)[1], now_s=4.02)  # the plant's present: out of sync, then confirmed
    woken.p.on_state(states(403)[1], now_s=4.03)
    assert woken.p.newest_state.tick == 403
    assert woken.p.out_of_sync.by_key == {"uav/1/share": future, "uav/2/state": future}
    assert woken.p.rejected.by_key == {"uav/1/share": future}
    for k in range(1, 400):  # in step again for as long as it was away: 3 s ahead is foreign again
        woken.p.on_state(states(403 + k)[1], now_s=4.03 + 0.01 * k)
    woken.p.on_share(1, share_of(1, tick=802 + 300), now_s=8.03)
    assert woken.p.rejected.by_key == {"uav/1/share": {"future-tick": 2}}

    lockstep = Agent(2)  # the plant waits for every agent: a silent clock is no excuse
    lockstep.p.on_state(states(100)[1], now_s=1.0)
    lockstep.p.on_share(1, share_of(1, tick=401), now_s=4.0)
    assert lockstep.p.rejected.by_key == {"uav/1/share": future} and lockstep.p.out_of_sync.by_key == {}


def test_shares_kept_per_neighbour_are_bounded():
    a = Agent(2)
    own, share = states(0)[1], share_of(1)
    for tick in range(3 * KEEP_TICKS):
        t_s = tick * PAPER.control_period_s
        a.p.on_state(msgspec.structs.replace(own, tick=tick, t_s=t_s))  # shares are taken near the own tick
        a.p.on_share(1, msgspec.structs.replace(share, tick=tick, t_s=t_s))
    assert len(a.p.shares[1]) == KEEP_TICKS and min(a.p.shares[1]) == 2 * KEEP_TICKS
    assert a.p.shares_from[1] == [3 * KEEP_TICKS, 3 * KEEP_TICKS - 1]


def test_a_new_version_is_adopted_at_the_tick_the_plant_stamps():
    a = Agent(2)
    a.p.on_state(states(0)[1])
    a.p.on_share(1, share_of(1))
    offset = ConstantOffset(value=(0.0, 0.0, 0.5))
    v0 = initial_config(PAPER)  # the ring 1 -> 2 -> 3 -> 4 -> 1; v1: 2 hears 3 instead of 1
    edges = tuple(e for e in v0.edges if e.to_id != 2) + (EdgeWeight(3, 2, 2.0),)
    v1 = Config(version=1, edges=edges, offsets={**v0.offsets, 2: OffsetTransition(None, offset, 1.0)})
    stamped = states(1, version=1)[1]
    assert not a.p.on_state(stamped)  # parked: version 1 is not known yet
    assert a.p.unpark() is None and len(a.shares) == 1
    assert a.p.on_config(v1)  # parked states may go on
    assert a.p.unpark() == (1, {3: 2.0})  # wire these first
    a.p.adopt(1, {3: 2.0})
    assert a.p.unpark() is None
    assert [s.tick for s in a.shares] == [0, 1] and a.p.version == 1
    assert a.p.controller.neighbours == {3: 2.0}
    # the transition starts at the stamped tick's time: halfway after 0.5 s
    delta = offset_at(a.p.controller.offset, stamped.t_s + 0.5).value
    assert delta[2] == pytest.approx(0.25)
    assert offset_at(a.p.controller.offset, stamped.t_s).value == (0.0, 0.0, 0.0)
    a.p.on_share(3, share_of(3, tick=1))
    assert [c.tick for c in a.commands] == [0, 1]


# -- the plant ------------------------------------------------------------------------------


def clock(*, lockstep: bool = True, stale_ticks: int = 10) -> PlantClock:
    return PlantClock(
        IDS, SwarmView(IDS, initial_config(PAPER)), limits=limits_of(PAPER), lockstep=lockstep, stale_ticks=stale_ticks
    )


def cmd(tick: int) -> TorqueCommand:
    return TorqueCommand(tick, 0.3, (0.0, 0.0, 0.0))


def test_lockstep_clock_wakes_once_on_the_last_command_of_a_tick_and_takes_them_in_id_order():
    c = clock()
    c.published(0, 0)
    wakes = [c.on_command(uid, cmd(0), 0) for uid in (4, 2, 2, 1)]  # 2 twice: counted once
    assert wakes == [False, False, False, False] and not c.complete(0)
    assert c.on_command(3, cmd(0), 0) and c.complete(0)
    assert c.take(0) == [cmd(0)] * 4 and c.late_ticks == 0


def test_lockstep_clock_gives_none_for_a_missing_command_counts_the_late_tick_and_forgets_older_ticks():
    c = clock()
    c.published(0, 0)
    c.on_command(1, cmd(0), 0)
    c.published(1, 0)
    for uid in (1, 2, 3):
        c.on_command(uid, cmd(1), 0)
    answers = c.take(1)
    assert answers == [cmd(1), cmd(1), cmd(1), None] and c.late_ticks == 1
    assert all(not by_tick for by_tick in c.commands.values()) and not c.answered


MS = 1_000_000  # ns


def aimed(tick: int) -> TorqueCommand:
    """A torque command carrying its attitude set-point, as the controller sends them."""
    return TorqueCommand(tick, 0.3, (0.0, 0.0, 0.0), 0.1, -0.05, 0.2)


def realtime_clock(failsafe: Failsafe | None = None) -> PlantClock:
    return PlantClock(
        IDS,
        SwarmView(IDS, initial_config(PAPER)),
        limits=limits_of(PAPER),
        lockstep=False,
        stale_ticks=1000,
        bounds=PAPER.box.bounds,
        failsafe=failsafe or PAPER.failsafe,
        period_s=PAPER.control_period_s,
    )


def test_the_watchdog_counts_silence_from_arrival_not_the_age_of_the_answered_state():
    """A command answering a state 80 ms old that arrived just now is flown (onboard: a late
    torque is flown as its set-point); the same command silent for 0.15 s holds its set-point,
    for 0.6 s the position; a fresh command answers again at once."""
    c = realtime_clock()
    c.published(20, 0)
    c.on_command(1, aimed(12), 100 * MS)
    c.on_command(1, aimed(11), 100 * MS)  # older: does not replace the newest
    assert c.step_ticks[2]["waiting"] == 0
    flown = c.held(states(20), 101 * MS)
    assert flown[0] == AttitudeCommand(12, 0.3, 0.1, -0.05, 0.2) and flown[1:] == [None, None, None]
    assert c.step == {1: "onboard", 2: "waiting", 3: "waiting", 4: "waiting"}
    c.on_command(1, aimed(20), 102 * MS)
    assert c.held(states(21), 103 * MS)[0] == aimed(20) and c.step[1] == "fly"  # one tick old: the torque
    assert c.held(states(30), 252 * MS)[0] == AttitudeCommand(20, 0.3, 0.1, -0.05, 0.2)  # silent 0.15 s
    assert c.step[1] == "hold-setpoint"
    assert c.held(states(70), 602 * MS + 1)[0] is None and c.step[1] == "hold-position"
    c.published(70, 0)
    c.on_command(1, aimed(70), 610 * MS)
    assert c.held(states(71), 611 * MS)[0] == aimed(70) and c.step[1] == "fly"
    assert c.step_ticks[1] == {"waiting": 0, "fly": 2, "onboard": 1, "hold-setpoint": 1, "hold-position": 1, "land": 0}
    assert c.failsafe_ticks_by_uav[1] == 2 and c.failsafe_ticks_by_uav[2] == 5 and c.failsafe_ticks == 5


def test_a_command_answering_a_state_older_than_max_age_is_never_flown_and_one_without_a_setpoint_is_not_held():
    c = realtime_clock()
    c.published(100, 0)
    c.on_command(1, aimed(40), 0)  # 0.6 s old on arrival
    c.on_command(2, cmd(95), 0)  # a torque without its set-point, 50 ms old
    flown = c.held(states(100), 1 * MS)
    assert flown[:2] == [None, None] and c.step[1] == "hold-position" and c.step[2] == "hold-position"
    c.on_command(2, cmd(100), 2 * MS)
    assert c.held(states(101), 3 * MS)[1] == cmd(100) and c.step[2] == "fly"
    assert c.held(states(120), 200 * MS)[1] is None and c.step[2] == "hold-position"  # silent, nothing to hold


def test_after_long_silence_a_uav_lands_to_the_floor_if_the_scenario_asks():
    c = realtime_clock(Failsafe(land_s=1.0, land_speed_m_s=0.5))
    c.published(0, 0)
    c.on_command(1, aimed(0), 0)
    hover = 0.027 * 9.81
    z0 = states(0)[0].pos_world_m[2]
    c.fly(states(1), c.held(states(1), 900 * MS), hover)  # holding position
    assert c.step[1] == "hold-position" and c.holds[1][2] == pytest.approx(max(z0, 0.2))
    for k in range(2, 400):
        c.fly(states(k), c.held(states(k), 1000 * MS + k * 10 * MS), hover)
    floor = PAPER.box.bounds[2][0] + 0.05 * (PAPER.box.bounds[2][1] - PAPER.box.bounds[2][0])
    assert c.step[1] == "land" and c.holds[1][2] == pytest.approx(floor)  # lowered to the floor, not below
    assert c.step_ticks[1]["land"] == 398


def test_the_delay_stamped_for_the_agent_is_the_median_age_of_new_commands_when_flown():
    c = realtime_clock()
    c.published(60, 0)
    c.on_command(1, aimed(40), 0)
    c.held(states(50), 1 * MS)  # 0.1 s old
    assert c.delay_s[1] == pytest.approx(0.1)
    c.held(states(51), 2 * MS)  # the same command again: no new sample
    assert c.delay_s[1] == pytest.approx(0.1)
    for tick in (49, 50):
        c.on_command(1, aimed(tick), 3 * MS)
        c.held(states(52), 4 * MS)  # 30 and 20 ms old
    assert c.delay_s[1] == pytest.approx(0.03) and c.delay_s[2] == 0.0  # the median of 0.1, 0.03, 0.02


def test_a_pause_is_no_silence_to_the_watchdog_nor_part_of_a_latency():
    """Paused for 5 s (the plant held its clock, published nothing), a UAV whose command came
    10 ms before the pause flies on at resume, as it would 10 ms after that command; one whose
    command came during the pause is as fresh as the resume. Without the shift both would be
    5 s silent: a position hold (then a landing where the scenario asks)."""
    c = realtime_clock()
    c.published(20, 0)
    c.on_command(1, aimed(20), 2 * MS)
    c.held(states(20), 3 * MS)
    pause_ns, resume_ns = 12 * MS, 5012 * MS
    c.on_command(2, aimed(20), 2000 * MS)  # came while paused
    c.resumed(pause_ns, resume_ns)
    flown = c.held(states(21), resume_ns + 1 * MS)
    assert flown[:2] == [aimed(20), aimed(20)] and c.step[1] == "fly" and c.step[2] == "fly"
    assert c.arrived_ns == {1: 5002 * MS, 2: resume_ns}
    c.on_command(3, aimed(20), resume_ns + 4 * MS)  # its tick went out 12 ms before the pause
    assert c.latency_us_by_uav[3][-1] == pytest.approx(16000.0)
    assert c.held(states(40), resume_ns + 160 * MS)[0] is not None and c.step[1] == "hold-setpoint"


def test_latency_is_from_publication_to_the_first_answer_of_the_tick():
    c = clock(lockstep=False)
    c.published(7, 1_000_000)
    c.on_command(1, cmd(7), 1_250_000)
    c.on_command(1, cmd(7), 9_000_000)  # a second answer to the same tick: not counted
    assert list(c.latency_us) == [250.0]


def test_the_clock_adopts_the_newest_version_at_the_tick_it_is_asked_and_stamps_it():
    c = clock()
    assert c.adopt_newest(0.0) == 0
    v0 = initial_config(PAPER)
    c.on_config(msgspec.structs.replace(v0, version=1))
    c.on_config(
        msgspec.structs.replace(v0, version=2, offsets={**v0.offsets, 1: ConstantOffset(value=(0.0, 0.0, 1.0))})
    )
    assert c.adopt_newest(0.5) == 2 and c.view.adopted_at_s[2] == 0.5
    s = msgspec.structs.replace(states()[0], config_version=2, t_s=0.6)
    assert c.view.beta(1, s) == pytest.approx((s.pos_world_m[0], s.pos_world_m[1], s.pos_world_m[2] - 1.0))


def test_failsafe_at_rest_at_its_hold_point_is_level_hover_thrust_at_the_current_yaw():
    s = states()[0]
    f = failsafe(s, hover_thrust_n=0.26)
    assert (f.tick, f.thrust_n, f.roll_d_rad, f.pitch_d_rad) == (0, pytest.approx(0.26), 0.0, 0.0)
    assert f.yaw_d_rad == pytest.approx(PAPER.uav[0].attitude[2])


def test_failsafe_pushes_back_towards_its_hold_point_and_the_hold_point_stays_inside_the_box():
    s = msgspec.structs.replace(states()[0], vel_world_m_s=(1.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0))  # +x, yaw 0
    f = failsafe(s, hover_thrust_n=0.26, hold_m=s.pos_world_m)
    assert f.pitch_d_rad < 0.0 and abs(f.roll_d_rad) < 1e-12  # tilts the thrust towards -x (8)
    assert abs(f.pitch_d_rad) <= math.radians(20.0) + 1e-12
    lower, upper = PAPER.box.x
    held = hold_point((upper + 1.0, 0.0, 1.0), PAPER.box.bounds)
    assert held[0] == pytest.approx(upper - 0.05 * (upper - lower)) and held[1:] == (0.0, 1.0)


def test_a_uav_whose_commands_stop_holds_its_position_on_mujoco():
    """Paper-sim flies 1 s with every command, then UAV 2's commands stop for 12 s (its agent
    is dead): it stays inside the box, near the point where they stopped, while the others fly on."""
    plant = MujocoPlant(PAPER)
    controllers = [from_scenario(PAPER, k) for k in range(len(IDS))]
    c = clock()
    hover = plant.params.hover_thrust_n
    period = PAPER.control_period_s
    stopped_at = None
    bounds = PAPER.box.bounds
    worst_margin = math.inf
    for tick in range(round(13.0 / period)):
        now = plant.states()
        shares = {i: ctl.share(st) for i, ctl, st in zip(IDS, controllers, now)}
        commands = [ctl.command(st, shares) for ctl, st in zip(controllers, now)]
        if tick * period >= 1.0:
            if stopped_at is None:
                stopped_at = now[1].pos_world_m
            commands[1] = None
        for k, command in enumerate(c.fly(now, commands, hover)):
            plant.apply(k, command)
        plant.step()
        p = plant.states()[1].pos_world_m
        worst_margin = min(worst_margin, *(min(p[k] - b[0], b[1] - p[k]) for k, b in enumerate(bounds) if b))
    assert worst_margin > 0.0
    assert math.dist(plant.states()[1].pos_world_m, stopped_at) < 0.5
    assert math.dist(plant.states()[1].pos_world_m, c.holds[2]) < 0.02  # settled at its hold point

"""W-MSR (corral/agents/msr.py): the trimming rule, and the controller's F >= 1 path."""

from __future__ import annotations

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from corral.agents import controller as controller_module
from corral.agents import msr
from corral.agents.controller import from_scenario
from corral.messages import Share
from corral.plant.ideal import IdealPlant
from corral.scenario import load

from conftest import PAPER


def test_up_to_f_larger_and_f_smaller_values_are_left_out():
    diffs = [(1, 0.5), (2, -0.2), (3, 2.0), (4, -1.0), (5, 0.1)]
    assert sorted(msr.left_out(diffs, 1)) == [3, 4]  # the largest above, the smallest below
    assert sorted(msr.left_out(diffs, 2)) == [1, 2, 3, 4]
    assert msr.left_out(diffs, 0) == []


def test_with_fewer_than_f_larger_all_larger_go_and_equal_values_stay():
    diffs = [(1, 0.0), (2, 0.3), (3, -0.4), (4, -0.5), (5, -0.6), (6, 0.0)]
    out = msr.left_out(diffs, 2)
    assert sorted(out) == [2, 4, 5]  # the one above (fewer than 2), the two smallest below
    assert 1 not in out and 6 not in out  # equal to its own: kept


def test_f_larger_than_the_neighbour_count_leaves_out_every_unequal_value():
    diffs = [(1, 0.2), (2, -0.3), (3, 0.0)]
    assert sorted(msr.left_out(diffs, 5)) == [1, 2]
    assert msr.left_out([], 3) == []


def test_ties_at_the_cut_are_broken_by_id():
    # above: the larger id of two equal largest goes; below: the smaller id of two equal smallest
    assert msr.left_out([(4, 1.0), (2, 1.0), (7, 0.5)], 1) == [4]
    assert msr.left_out([(4, -1.0), (2, -1.0), (7, -0.5)], 1) == [2]
    # the order the neighbours come in does not matter
    assert msr.left_out([(2, 1.0), (4, 1.0)], 1) == msr.left_out([(4, 1.0), (2, 1.0)], 1)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0, 2.0])), max_size=7))
def test_the_one_pass_rule_for_f_1_is_the_sorted_rule(pairs):
    diffs = list({j: d for j, d in pairs}.items())  # (one value per id)
    assert sorted(j for j in msr.left_out_one(diffs) if j is not None) == sorted(msr.left_out(diffs, 1))


def test_kept_is_the_rule_on_values():
    neighbours = [(1, 1.0, 5.0), (2, 0.5, 1.1), (3, 2.0, 0.9), (4, 1.0, -3.0)]
    assert msr.kept(1.0, neighbours, 1) == [(2, 0.5, 1.1), (3, 2.0, 0.9)]
    assert msr.kept(1.0, neighbours, 0) == neighbours


def _share(pbar, pbar_dot=(0.0, 0.0, 0.0), yaw=0.0, yaw_rate=0.0) -> Share:
    return Share(0, 0.0, pbar, pbar_dot, yaw, yaw_rate)


def test_the_same_neighbours_leave_both_sums_of_an_axis():
    shares = {
        1: _share((5.0, 0.1, 0.0), (7.0, 1.0, 0.0)),
        2: _share((0.2, 0.2, 0.0), (0.5, 2.0, 0.0)),
        3: _share((-0.1, -9.0, 0.0), (0.25, 3.0, 0.0)),
    }
    weights = {1: 1.0, 2: 1.0, 3: 1.0, 9: 1.0}
    sums, missing, trimmed, _ = msr.resilient_sums(weights, shares, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, 1)
    rx, ry, rz, ax, ay, az, sx, sy, sz, yr, ya = sums
    # x: 1 (above) and 3 (below) go from the position and the velocity sum alike
    assert (rx, ax, sx) == (0.2, 0.5, 0.2)
    # y: 2 above (0.2 > 0.1 > 0), 3 below go: 1 is left
    assert (ry, ay) == (0.1, 1.0)
    assert missing == 1  # 9 sent nothing: missing, not trimmed
    assert trimmed == {1: 1, 3: 2, 2: 1}  # per axis: x (1, 3), y (2, 3); z and yaw equal: none


def test_yaw_is_trimmed_on_wrapped_differences():
    """Seen from -3.0 rad, a neighbour at 3.0 rad is 0.28 rad *below* (the short way round),
    not 6 rad above: F = 1 leaves it out as the smallest, and 2 (0.1 above) as the largest,
    keeping 3 (0.05 above). Unwrapped, 1 would be the largest and 2 would stay."""
    shares = {
        1: _share((0.0,) * 3, yaw=3.0, yaw_rate=1.0),
        2: _share((0.0,) * 3, yaw=-2.9, yaw_rate=2.0),
        3: _share((0.0,) * 3, yaw=-2.95, yaw_rate=3.0),
    }
    sums, _, trimmed, _ = msr.resilient_sums({1: 1.0, 2: 1.0, 3: 1.0}, shares, (0.0,) * 3, (0.0,) * 3, -3.0, 0.0, 1)
    assert trimmed == {1: 1, 2: 1}
    assert sums[9] == pytest.approx(0.05) and sums[10] == 3.0  # psi and psi-dot of 3 alone


def test_the_resilient_path_trimming_nothing_flies_the_papers_law_bit_for_bit(monkeypatch):
    """The F >= 1 path of Controller.command with its trimming switched off (F = 0 inside
    resilient_sums) computes every command of paper-sim's climb exactly as the inlined loop."""

    def fly(resilient: bool) -> list:
        s = load(PAPER)
        plant = IdealPlant(s)
        cs = [from_scenario(s, k, rigid_body=False) for k in range(len(s.uav))]
        for c in cs:
            c.resilience_f = 1 if resilient else 0
        out = []
        for _ in range(300):
            states = plant.states()
            shares = {c.uav_id: c.share(st) for c, st in zip(cs, states)}
            commands = [c.command(st, shares) for c, st in zip(cs, states)]
            out.append(commands)
            for k, cmd in enumerate(commands):
                plant.apply(k, cmd)
            plant.step()
        return out

    paper = fly(False)
    real = msr.resilient_sums
    monkeypatch.setattr(controller_module, "resilient_sums", lambda *a: real(*a[:-1], 0))
    assert fly(True) == paper


def test_f_zero_in_the_scenario_is_the_inlined_law():
    s = load(PAPER)
    assert s.resilience.f == 0 and from_scenario(s, 0).resilience_f == 0
    r = msgspec.structs.replace(s, resilience=msgspec.structs.replace(s.resilience, f=1))
    assert from_scenario(r, 0).resilience_f == 1


def _controller(f: int, dead_band_m: float = 0.0):
    s = load(PAPER)
    s = msgspec.structs.replace(
        s,
        resilience=msgspec.structs.replace(s.resilience, f=f),
        control=msgspec.structs.replace(s.control, dead_band_m=dead_band_m),
    )
    c = from_scenario(s, 0)
    c.neighbours = {2: 1.0, 3: 1.0, 4: 1.0}
    return c, IdealPlant(s).states()[0]


@pytest.mark.parametrize("f", [0, 1])
def test_a_liar_cannot_hold_the_dead_band_open(f):
    """Two neighbours within the band and one far out: with F = 1 the far one is trimmed, the
    sum of the kept differences is inside the band and the axes freeze (the reference holds
    still); with F = 0 the liar's difference keeps every axis moving."""
    c, state = _controller(f, dead_band_m=0.1)
    own = c.share(state)
    near = Share(own.tick, own.t_s, tuple(p + 0.01 for p in own.pbar), own.pbar_dot, own.yaw_rad, 0.0)
    near2 = Share(own.tick, own.t_s, tuple(p - 0.02 for p in own.pbar), own.pbar_dot, own.yaw_rad, 0.0)
    far = Share(own.tick, own.t_s, tuple(p + 3.0 for p in own.pbar), own.pbar_dot, own.yaw_rad, 0.0)
    c.command(state, {2: near, 3: near2, 4: far})
    if f:
        assert c.pbar_d_rate == [0.0, 0.0, 0.0] and c.trimmed == {4: 3, 3: 3}
    else:
        assert all(r > 0.5 for r in c.pbar_d_rate) and c.trimmed == {}


def test_missing_shares_are_counted_and_not_trimmed():
    c, state = _controller(1)
    own = c.share(state)
    up = Share(own.tick, own.t_s, tuple(p + 0.5 for p in own.pbar), own.pbar_dot, own.yaw_rad, 0.0)
    c.command(state, {2: up})
    assert c.missing_shares == 2
    assert c.trimmed == {2: 3}  # the only one, above on x, y, z: left out (yaw equal: kept)
    assert c.pbar_d_rate == [0.0, 0.0, 0.0]


def test_the_reference_rate_under_w_msr_moves_at_most_a_step_in_beta_space():
    """agents.msr.slew_limited: within the step the rate is (3a)'s own; beyond it, it
    moves from the last tick's towards (3a)'s by exactly the step, measured in beta space
    (each axis' p-bar-dot over its c)."""
    from corral.agents.msr import slew_limited

    last, c = (0.1, -0.2, 0.0), (2.0, 1.0, 4.0)
    near = (0.1 + 2.0 * 0.003, -0.2 - 0.004, 0.0)  # 0.005 in beta space
    assert slew_limited(near, last, c, 0.01) == near
    far = (0.1 + 2.0 * 0.3, -0.2, 4.0 * 0.4)  # 0.5 in beta space, along (0.6, 0, 0.8)
    got = slew_limited(far, last, c, 0.01)
    moved = [(g - x) / k for g, x, k in zip(got, last, c)]
    assert moved == pytest.approx([0.006, 0.0, 0.008], abs=1e-12)


def _first_two_rates(f: int, jump_m: float):
    """UAV 1 of resilient-7 (hearing 4, 5, 6, 7) with ``[resilience] f``: at tick 0 every
    neighbour shares UAV 1's own p-bar (the rate (3a) is 0); at tick 1 UAVs 5 and 6 share it
    ``jump_m`` higher on x (W-MSR with f = 1 leaves out one of them and keeps the other).
    Returns (the reference rate after tick 1, the raw rate (3a) of tick 1, beta-space c)."""
    from conftest import TOPOLOGIES

    scenario = load(TOPOLOGIES / "resilient-7.toml")
    scenario = msgspec.structs.replace(scenario, resilience=msgspec.structs.replace(scenario.resilience, f=f))
    c = from_scenario(scenario, scenario.ids.index(1))
    plant = IdealPlant(scenario)
    period = scenario.control_period_s
    raw = None
    for tick in range(2):
        plant.tick, plant.t_s = tick, tick * period
        state = plant.states()[0]
        own = c.share(state)
        shares = {}
        for j in c.neighbours:
            up = jump_m if tick == 1 and j in (5, 6) else 0.0
            shares[j] = Share(tick, state.t_s, (own.pbar[0] + up, *own.pbar[1:]), own.pbar_dot, own.yaw_rad, 0.0)
        if tick == 1:
            sums, _, _, _ = msr.resilient_sums(
                c.neighbours, shares, own.pbar, own.pbar_dot, own.yaw_rad, 0.0, max(f, 1)
            )
            raw = scenario.gains.k1 * sums[0] if f else scenario.gains.k1 * 2 * jump_m
        c.command(state, shares)
    return c.pbar_d_rate, raw, c.governor.accel_m_s2 * period, c._obs.c


def test_w_msr_s_reference_rate_is_slew_limited_and_the_papers_law_s_is_not():
    """A 0.2 m jump of a kept neighbour: (3a) asks 0.1 m/s at once; with f = 1 the rate moves
    by the governor's acceleration times the step (in beta space), with f = 0 it is (3a)'s
    own, 0.2 m/s from both (the paper's law, which the limit never touches; below the
    governor's cruise speed, so (1.) leaves it alone too)."""
    rate, raw, step, c = _first_two_rates(1, 0.2)
    assert raw == pytest.approx(0.5 * 0.2)  # one of the two kept: k1 a (p-bar_j - p-bar_i)
    assert abs(rate[0] / c[0]) == pytest.approx(step, rel=1e-9) and step < abs(raw / c[0])
    rate, raw, _, _ = _first_two_rates(0, 0.2)
    assert rate[0] == pytest.approx(raw, rel=1e-12) and raw == pytest.approx(0.5 * 0.2 * 2)

"""Edge faults in simulation time: the specs, the seeded delay line, the scenario entries
and flags, and paper-sim held to the delayed invariant J (corral.theory.delay).

The theory runs are the product as shipped (paper-sim, its vehicle, rates and governor),
40 s so that the 1000 ms level has time to converge."""

from __future__ import annotations

import json
import math

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from corral.config import Refused, apply_edit, initial_config
from corral.faults.edge import (
    BurstFault,
    DelayFault,
    JitterFault,
    LossFault,
    TraceFault,
    parse_trace_csv,
    problem,
    trace_delay_ms,
)
from corral.faults.edge_line import EdgeLine, delay_ticks, fault_key, uniform
from corral.messages import SetFaults
from corral.scenario import ScenarioError, decode, load, to_toml, with_faults
from corral.sim.runner import run
from corral.theory.prediction import predicted_consensus_beta
from tests.conftest import PAPER

H = 0.01  # paper-sim's control period, s


def line(*faults, seed=0, first_tick=0):
    return EdgeLine(1, 2, faults, range(len(faults)), seed=seed, period_s=H, first_tick=first_tick)


def newest(edge_line, ticks):
    return [edge_line.newest_at(k) for k in range(ticks)]


# -- the delay line -----------------------------------------------------------------------


def test_a_constant_delay_shifts_every_share_by_whole_ticks():
    got = newest(line(DelayFault(delay_ms=50)), 20)
    assert got == [-1] * 5 + list(range(15))  # 50 ms = 5 ticks: nothing has arrived before tick 5


def test_delays_round_to_the_nearest_tick_half_up():
    assert [delay_ticks(ms, H) for ms in (0, 4.9, 5.0, 14.9, 15.0, 1000)] == [0, 0, 1, 1, 2, 100]
    assert delay_ticks(-3.0, H) == 0  # (jitter below zero is clipped)


def test_a_window_delays_only_the_shares_sent_inside_it():
    got = newest(line(DelayFault(delay_ms=30, start_s=0.1, end_s=0.2)), 30)
    assert got[:10] == list(range(10))  # before the window: at once
    assert got[10:13] == [9, 9, 9]  # the shares of ticks 10.. arrive 3 ticks late: 9 stays the newest
    assert got[13:20] == list(range(10, 17))
    assert got[20:] == list(range(20, 30))  # a share sent after the window arrives at once: the newest again


def test_loss_loses_the_given_fraction_and_the_agent_keeps_the_newest_arrived():
    lost = line(LossFault(probability=0.5))
    got = newest(lost, 20_000)
    assert abs(lost.lost / 20_000 - 0.5) < 0.015
    assert all(b <= k for k, b in enumerate(got)) and got == sorted(got)
    assert got[-1] >= 20_000 - 10  # (and it is never far behind)


def test_jitter_never_lets_an_overtaken_share_back_in():
    jittery = line(DelayFault(delay_ms=100), JitterFault(jitter_ms=80))
    got = newest(jittery, 5000)
    assert got == sorted(got)  # the newest arrived never goes back
    ages = [k - b for k, b in enumerate(got) if b >= 0]
    assert min(ages) >= 2 and max(ages) <= 18  # 100 +- 80 ms: 2 .. 18 ticks
    assert len(set(ages)) > 5  # and it does vary


def test_a_burst_lasts_one_over_p_bad_good_ticks_on_average():
    p_bg = 0.02  # 0.5 s at 100 Hz
    burst = line(BurstFault(p_good_bad=0.01, p_bad_good=p_bg))
    arrived = []
    for k in range(200_000):
        before = burst.lost
        burst.newest_at(k)
        arrived.append(burst.lost == before)
    runs, n = [], 0
    for ok in arrived:
        if not ok:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    mean = sum(runs) / len(runs)
    assert abs(mean - 1 / p_bg) < 0.1 / p_bg, mean
    assert abs(burst.lost / len(arrived) - 0.01 / (0.01 + p_bg)) < 0.04  # stationary share of the bad state


def test_a_trace_replays_its_delays_sample_and_hold():
    points = ((0.0, 0.0), (0.1, 50.0), (0.3, 0.0))
    assert [trace_delay_ms(points, t) for t in (-1.0, 0.05, 0.1, 0.29, 0.3, 9.0)] == [0, 0, 50, 50, 0, 0]
    got = newest(line(TraceFault(points_ms=points)), 40)
    assert got[:10] == list(range(10)) and got[10:15] == [9] * 5 and got[15] == 10


def test_the_draws_are_a_pure_function_of_the_seed_the_edge_and_the_tick():
    a = newest(line(LossFault(probability=0.3), JitterFault(jitter_ms=40), seed=7), 3000)
    b = newest(line(LossFault(probability=0.3), JitterFault(jitter_ms=40), seed=7), 3000)
    c = newest(line(LossFault(probability=0.3), JitterFault(jitter_ms=40), seed=8), 3000)
    assert a == b and a != c
    assert fault_key(0, 1, 2, 0) != fault_key(0, 2, 1, 0)  # each edge its own draws
    assert uniform(5, 10) == uniform(5, 10) and 0.0 <= uniform(5, 10) < 1.0


def test_a_line_that_starts_later_passes_earlier_shares_at_once():
    late = line(DelayFault(delay_ms=50), first_tick=100)
    assert [late.newest_at(k) for k in (98, 99, 100, 104, 105)] == [98, 99, 99, 99, 100]


@settings(max_examples=60, deadline=None)
@given(delay=st.floats(0, 300), jitter=st.floats(0, 300), loss=st.floats(0, 0.9), seed=st.integers(0, 2**40))
def test_the_newest_arrived_is_monotone_and_never_from_the_future(delay, jitter, loss, seed):
    got = newest(
        line(DelayFault(delay_ms=delay), JitterFault(jitter_ms=jitter), LossFault(probability=loss), seed=seed), 400
    )
    assert got == sorted(got)
    assert all(-1 <= b <= k for k, b in enumerate(got))


# -- specs, scenario entries, flags --------------------------------------------------------


def test_bad_fault_parameters_are_named():
    assert problem(DelayFault(delay_ms=-1)) == ("delay_ms", "must be in [0, 10000], got -1")
    assert problem(LossFault(probability=1.5))[0] == "probability"
    assert problem(DelayFault(delay_ms=5, start_s=3, end_s=2))[0] == "end_s"
    assert problem(DelayFault(delay_ms=5, edge=(1, 3)), {(1, 2)}) == ("edge", "no edge 1 -> 3 in the graph")
    assert problem(BurstFault(p_good_bad=0.1, p_bad_good=0.0))[0] == "p_bad_good"
    assert problem(TraceFault(points_ms=((1.0, 5.0), (0.5, 5.0))))[0] == "points_ms[1]"
    assert problem(DelayFault(delay_ms=math.nan))[1] == "every number must be finite"


def paper_text():
    return PAPER.read_text()


def test_scenario_fault_entries_load_and_a_bad_one_names_the_file_and_field(tmp_path):
    (tmp_path / "wifi.csv").write_text("t_s,delay_ms\n0,10\n1.5,200\n")
    good = tmp_path / "good.toml"
    good.write_text(
        paper_text()
        + '\n[[fault]]\nedge = [1, 2]\nkind = "delay"\ndelay_ms = 200\nstart_s = 5.0\n'
        + '\n[[fault]]\nkind = "trace"\nfile = "wifi.csv"\n'
    )
    s = load(good)
    assert s.fault[0] == DelayFault(edge=(1, 2), delay_ms=200, start_s=5.0)
    assert s.fault[1] == TraceFault(points_ms=((0.0, 10.0), (1.5, 200.0)))  # read relative to the scenario
    assert decode(to_toml(s)) == s  # the run dir's copy flies the same
    for entry, field in (
        ('kind = "delay"\ndelay_ms = -5', "$.fault[0].delay_ms"),
        ('kind = "delay"\nedge = [1, 3]\ndelay_ms = 5', "$.fault[0].edge"),
        ('kind = "loss"\nprobabilty = 0.5', "$.fault[0]"),
        ('kind = "wormhole"', "$.fault[0]"),
        ('kind = "trace"\nfile = "missing.csv"', "$.fault[0].file"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(paper_text() + f"\n[[fault]]\n{entry}\n")
        with pytest.raises(ScenarioError) as err:
            load(bad)
        assert str(bad) in str(err.value) and err.value.field.startswith(field), (entry, str(err.value))


def test_parse_trace_csv():
    assert parse_trace_csv("# a comment\n0 1\n2, 3 # late\n\n") == ((0.0, 1.0), (2.0, 3.0))
    with pytest.raises(ValueError, match="line 3"):
        parse_trace_csv("t,d\n0,1\nx,y\n")


def test_a_fault_edit_is_validated_like_every_edit():
    scenario = load(PAPER)
    config = initial_config(scenario)
    new = apply_edit(
        config, SetFaults(faults=(DelayFault(edge=(1, 2), delay_ms=100),)), scenario=scenario, positions_m={}, t_s=0
    )
    assert new.version == 1 and new.faults == (DelayFault(edge=(1, 2), delay_ms=100),) and new.edges == config.edges
    with pytest.raises(Refused, match="no edge 1 -> 3"):
        apply_edit(
            config, SetFaults(faults=(DelayFault(edge=(1, 3), delay_ms=100),)), scenario=scenario, positions_m={}, t_s=0
        )
    with pytest.raises(Refused, match="probability: must be in"):
        apply_edit(config, SetFaults(faults=(LossFault(probability=2.0),)), scenario=scenario, positions_m={}, t_s=0)


# -- paper-sim against the theory ------------------------------------------------------------

LEVELS_MS = (0, 50, 200, 500, 1000)


@pytest.mark.parametrize("plant,tolerance_m", [("ideal", 1e-3), ("mujoco", 1e-2)])
@pytest.mark.slow
def test_paper_sim_under_constant_delay_lands_on_the_delayed_invariants_point(plant, tolerance_m):
    scenario = load(PAPER)
    shifts = []
    no_fault = predicted_consensus_beta(scenario)
    for ms in LEVELS_MS:
        s = run(with_faults(scenario, [DelayFault(delay_ms=ms)]), plant=plant, duration_s=40.0)
        theory = s.fault_theory
        assert theory["applies"], theory
        assert theory["delay_ticks"] == round(ms / 10) and theory["j_drift"] < 1e-9
        assert s.final_spread_m < 0.05 and s.violations == 0, (ms, s.final_spread_m, s.violations)
        final = s.final_consensus_beta_m
        assert math.dist(final, theory["predicted_consensus_beta_m"]) < tolerance_m, (ms, final, theory)
        shifts.append(math.dist(final, no_fault))
    assert shifts == sorted(shifts) and shifts[-1] > 1.0  # the point moves more the longer the delay


def test_loss_and_bursty_loss_still_reach_consensus_inside_the_box():
    scenario = load(PAPER)
    for fault in (LossFault(probability=0.5), BurstFault(p_good_bad=0.02, p_bad_good=0.02)):  # burst: 0.5 s mean
        s = run(with_faults(scenario, [fault], seed=11), plant="mujoco")
        assert s.final_spread_m < 0.05 and s.violations == 0, (fault, s.final_spread_m, s.violations)
        assert s.fault_theory["applies"] is False and s.lost_shares > 1000


def test_lockstep_up_with_delay_and_loss_equals_sim(up_factory):
    flags = ("--edge-delay-ms", "200", "--edge-loss", "0.2", "--seed", "3")
    up = up_factory("--clock", "lockstep", "--duration", "5", *flags)
    code, err = up.finish()
    assert code == 0, err
    got = json.loads(up.summary.read_text())
    scenario = with_faults(load(PAPER), [DelayFault(delay_ms=200), LossFault(probability=0.2)], seed=3)
    want = run(scenario, plant="mujoco", duration_s=5.0)
    assert load(up.run_dir / "scenario.toml") == scenario  # what every process flew
    for uid, uav in want.uav.items():
        assert max(abs(a - b) for a, b in zip(got["uav"][uid]["final_position_m"], uav.final_position_m)) <= 1e-9
    assert got["rejected"] == {} and want.lost_shares > 100
    assert got["lost_shares"] == want.lost_shares and got["faults"] == want.faults  # the same draws
    assert got["fault_theory"]["applies"] is False and "corral sim" in got["fault_theory"]["why_not"]


def test_a_live_fault_edit_ages_the_receivers_share_and_is_refused_on_a_missing_edge(up_factory):
    import threading

    import zenoh

    from corral import keys
    from corral.codec import decoder
    from corral.commands.edit import send
    from corral.messages import Status
    from corral.net.session import client_config
    from corral.up.run_dir import read_run
    from tests.procs import wait_for

    up = up_factory("--clock", "realtime", "--duration", "12")
    run = read_run(up.run_dir)
    router, swarm = run.router, run.swarm
    ages: list[float] = []
    lock = threading.Lock()
    decode = decoder(Status)

    def on_status(sample) -> None:
        status = decode(sample.payload.to_bytes())
        with lock:
            ages.append(status.share_age_s.get(1, -1.0))

    with zenoh.open(client_config(router)) as session:
        session.declare_subscriber(keys.status(swarm, "agent", 2), on_status)
        wait_for(lambda: len(ages) >= 2, what="agent 2's statuses")
        assert max(ages) < 0.1  # no fault: the share of this tick, or the one before
        refused = send(router, swarm, SetFaults(faults=(DelayFault(edge=(1, 3), delay_ms=500),)))
        assert refused is not None and not refused.accepted and "no edge 1 -> 3" in refused.reason
        reply = send(router, swarm, SetFaults(faults=(DelayFault(edge=(1, 2), delay_ms=500),)))
        assert reply is not None and reply.accepted and reply.version == 1
        seen = len(ages)
        wait_for(
            lambda: any(0.45 <= a <= 0.6 for a in ages[seen:]), timeout_s=10, what="agent 2's share of 1 to age 0.5 s"
        )
    code, err = up.finish()
    assert code == 0, err
    summary = json.loads(up.summary.read_text())
    assert summary["violations"] == 0 and summary["config_version"] == 1


@pytest.mark.process
def test_corral_faults_sweeps_levels_against_the_theory_and_finds_the_tolerance(tmp_path):
    import subprocess
    import sys

    figure = tmp_path / "sweep.png"
    argv = ["faults", str(PAPER), "--plant", "ideal", "--sweep", "edge-delay-ms=0,200", "--sweep", "edge-loss=0,0.5"]
    done = subprocess.run(
        [sys.executable, "-m", "corral", *argv, "--plot", str(figure), "--json", "--tolerance"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    verdict = "ok: every level flew safely (no flip, no violation, no ground contact); consensus at every level"
    assert out["verdict"] == verdict and out["flight_failed"] is False
    assert done.stderr.strip().splitlines()[-1] == verdict  # the last line, after the tolerance's
    rows = {tuple(r["level"].values()): r for r in out["rows"]}
    assert list(rows) == [(0.0, 0.0), (0.0, 0.5), (200.0, 0.0), (200.0, 0.5)]
    for (_, loss), r in rows.items():
        assert r["violations"] == 0 and r["final_spread_m"] < 0.05
        assert r["flipped"] == {} and r["ground_contact"] == {} and r["flight_failed"] is False
        assert r["verdict"].startswith("ok: 0 violations, consensus at ")
        if loss == 0.0:  # constant delay alone: the theory applies and holds
            assert r["theory_distance_m"] < 1e-3
        else:
            assert r["theory_beta_m"] is None and "LossFault" in r["theory_why_not"] and r["lost_shares"] > 0
    assert rows[(200.0, 0.0)]["shift_m"] > rows[(0.0, 0.0)]["shift_m"] + 0.3
    t = out["tolerance"]
    assert t["tried_ms"]["0"] and t["tolerance_ms"] >= 500 and not t["tried_ms"][f"{t['first_failing_ms']:g}"]
    assert t["first_failing_ms"] - t["tolerance_ms"] == pytest.approx(10.0)  # bisected to one tick
    assert figure.stat().st_size > 10_000 and figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.process
def test_corral_faults_of_a_vehicle_that_cannot_hover_names_each_failed_level_and_exits_3(tmp_path):
    import subprocess
    import sys

    from corral.exit_codes import EXIT_FLIGHT_FAILED

    text = paper_text().replace('preset = "crazyflie2"', 'preset = "crazyflie2"\nmax_thrust_per_motor_n = 0.05', 1)
    weak = tmp_path / "weak.toml"  # motors too weak to hold the vehicle up: every UAV sinks to the floor
    weak.write_text(text)
    done = subprocess.run(
        [sys.executable, "-m", "corral", "faults", str(weak), "--sweep", "edge-loss=0,0.5", "--duration", "6"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == EXIT_FLIGHT_FAILED, done.stdout + done.stderr
    head, *lines, last = done.stdout.strip().splitlines()  # the table, then the verdict (stdout: the result)
    assert last.startswith("FAILED: at edge-loss=0: UAVs 1, 2, 3, 4 at the box's floor from "), last
    assert "; at edge-loss=0.5: UAVs 1, 2, 3, 4 at the box's floor from " in last, last
    assert last.endswith("; no consensus within 6.0 s at any level"), last
    assert head.split()[-3:] == ["flips", "contact", "flight"]
    assert len(lines) == 2 and all(row.split()[-1] == "FAILED" and "floor" in row for row in lines), lines


def _row(level: dict[str, float], shift_m: float):
    from corral.sweeps.edge import Row

    return Row(
        level, 0.001, 6.5, shift_m, None, None, "loss", 0.1, 0, 0, [0.0, 0.0, 1.0], 0.1, {}, {}, False, [], "ok: ..."
    )


def test_the_sweep_figure_of_a_loss_sweep_plots_the_shift_against_the_loss_beside_the_spread():
    import matplotlib.pyplot as plt

    from corral.sweeps.edge import figure

    rows = [_row({"edge-loss": p}, shift) for p, shift in ((0.0, 0.001), (0.5, 0.021), (0.8, 0.079))]
    series = [[(0.0, 1.0), (1.0, 0.01)] for _ in rows]
    fig = figure(rows, series, load(PAPER))
    try:
        spread, shift = fig.axes
        assert shift.get_title() and shift.get_xlabel() and shift.get_ylabel()  # titled and labelled
        (runs,) = shift.get_lines()
        assert list(runs.get_xdata()) == [0.0, 0.5, 0.8] and list(runs.get_ydata()) == [0.001, 0.021, 0.079]
        assert len(spread.get_lines()) == 3 + 1  # a curve per level and the 5 cm line
    finally:
        plt.close(fig)
    several = [_row({"edge-jitter-ms": j, "edge-loss": p}, 0.01) for j in (0.0, 50.0) for p in (0.0, 0.5)]
    fig = figure(several, [series[0]] * 4, load(PAPER))
    try:  # no shift against one value to draw: the spread alone, no empty panel
        (spread,) = fig.axes
        assert len(spread.get_lines()) == 4 + 1
    finally:
        plt.close(fig)


# -- the protocol's fault path: what it must never do -----------------------------------------


def _protocol(scenario, uav_index=1):
    from corral.agents.controller import from_scenario
    from corral.agents.lockstep import AgentProtocol
    from corral.swarm import SwarmView
    from corral.validate import limits_of

    sent: list = []
    config = initial_config(scenario)
    p = AgentProtocol(
        from_scenario(scenario, uav_index),
        SwarmView(scenario.ids, config),
        limits=limits_of(scenario),
        lockstep=True,
        send_share=lambda share: None,
        send_command=sent.append,
    )
    return p, sent


def _state(scenario, uav_index, tick):
    from corral.messages import State

    u = scenario.uav[uav_index]
    return State(tick, tick * H, tuple(u.position), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_a_config_with_a_bad_fault_is_refused_not_built():
    from corral.validate import BAD_CONFIG, check_config

    scenario = load(PAPER)
    good = initial_config(scenario)
    p, _ = _protocol(with_faults(scenario, [DelayFault(delay_ms=100)]))
    for fault in (JitterFault(jitter_ms=math.nan), TraceFault(points_ms=()), DelayFault(edge=(1, 3), delay_ms=5)):
        bad = msgspec.structs.replace(good, version=1, faults=(fault,))
        assert check_config(bad, tuple(scenario.ids), 0) == BAD_CONFIG
        assert p.on_config(bad) is False  # counted and dropped: no delay line is built of it
    assert p.rejected.by_key["config"][BAD_CONFIG] == 3


def test_lockstep_waits_for_a_delayed_share_from_the_start_but_not_for_one_sent_before_it_listened():
    scenario = with_faults(load(PAPER), [DelayFault(delay_ms=100)])  # 10 ticks
    fresh, sent = _protocol(scenario)  # UAV 2, which hears UAV 1
    for k in range(11):
        fresh.on_state(_state(scenario, 1, k))
    assert len(sent) == 10  # ticks 0-9 heard nobody yet; tick 10 waits for UAV 1's share of tick 0
    late, sent = _protocol(scenario)
    late.on_state(_state(scenario, 1, 500))  # a restarted agent: UAV 1's share of 490 went out before it listened
    assert len(sent) == 1 and late.missing == set()

"""Resilient consensus: a lying agent's shares (corral/agents/adversary.py), and W-MSR against
each kind of liar on resilient-7 (docs/theory.md#resilient-consensus)."""

from __future__ import annotations

import math

import msgspec
import pytest

from corral.agents.adversary import Liar, adversary_of
from corral.faults.edge import DelayFault
from corral.messages import Share
from corral.scenario import Adversary, load, with_faults
from corral.sim.runner import run
from corral.theory.prediction import predicted_consensus_beta
from corral.transform import CLAMP_FRACTION, beta_of, c_of, pbar_of
from corral.validate import check_share, limits_of

from conftest import TOPOLOGIES

RESILIENT = TOPOLOGIES / "resilient-7.toml"
ADVERSARY = TOPOLOGIES / "resilient-7-adversary.toml"
BOUNDS = ((-3.5, 3.5), (-3.5, 3.5), (0.0, 4.0))
PERIOD_S = 0.01


def _honest(tick: int, beta=(0.5, -0.5, 2.0), beta_dot=(0.1, 0.0, -0.2), yaw=0.3) -> Share:
    pbar = tuple(pbar_of(b, BOUNDS[k]) for k, b in enumerate(beta))
    pbar_dot = tuple(c_of(b, BOUNDS[k]) * v for k, (b, v) in enumerate(zip(beta, beta_dot)))
    return Share(tick, tick * PERIOD_S, pbar, pbar_dot, yaw, 0.05)


def _liar(**fields) -> Liar:
    return Liar(Adversary(id=7, **fields), BOUNDS)


def _betas(share: Share) -> list[float]:
    return [beta_of(share.pbar[k], BOUNDS[k]) for k in range(3)]


def test_before_start_the_liar_sends_the_honest_share():
    liar = _liar(kind="constant", start_s=1.0, value_m=(3.0, -3.0, 3.6))
    honest = _honest(99)
    assert liar.lie(honest) is honest and liar.lies == 0
    assert liar.lie(_honest(100)) != _honest(100) and liar.lies == 1  # t = 1.0 s: from start_s on


def test_constant_claims_the_pbar_of_its_beta_standing_still():
    lie = _liar(kind="constant", value_m=(3.0, -3.0, 3.6)).lie(_honest(5))
    assert _betas(lie) == pytest.approx([3.0, -3.0, 3.6], abs=1e-12)
    assert lie.pbar_dot == (0.0, 0.0, 0.0)
    assert (lie.tick, lie.t_s, lie.yaw_rad) == (5, 0.05, 0.3)  # the true tick, time and yaw


def test_ramp_moves_the_claim_at_its_rate_from_the_true_beta():
    liar = _liar(kind="ramp", start_s=1.0, rate_m_s=(0.2, 0.0, -0.1))
    lie = liar.lie(_honest(300))  # 2 s after start_s
    assert _betas(lie) == pytest.approx([0.5 + 0.4, -0.5, 2.0 - 0.2], abs=1e-12)
    # p-bar-dot: c at the claimed beta times (the true beta-dot + the rate)
    want = [c_of(b, BOUNDS[k]) * v for k, (b, v) in enumerate(zip(_betas(lie), (0.3, 0.0, -0.3)))]
    assert list(lie.pbar_dot) == pytest.approx(want, rel=1e-12)


def test_a_ramp_stops_inside_the_box_where_the_validator_still_takes_it():
    liar = _liar(kind="ramp", rate_m_s=(1.0, 0.0, 0.0))
    lie = liar.lie(_honest(10_000))  # 100 s: 100 m along x, far past the wall
    assert _betas(lie)[0] == pytest.approx(3.5 - CLAMP_FRACTION * 7.0, abs=1e-9) and lie.pbar_dot[0] == 0.0
    limits = limits_of(load(RESILIENT))  # (its control period is PERIOD_S)
    assert check_share(lie, limits) is None


def test_noise_is_drawn_from_seed_and_tick_alone():
    a, b = _liar(kind="noise", sigma_m=0.5, seed=3), _liar(kind="noise", sigma_m=0.5, seed=3)
    first = a.lie(_honest(40))
    for t in range(41, 60):
        a.lie(_honest(t))
    assert b.lie(_honest(40)) == first  # a fresh liar (a restarted agent) tells the same lie
    assert _liar(kind="noise", sigma_m=0.5, seed=4).lie(_honest(40)) != first
    assert first.pbar_dot == _honest(40).pbar_dot  # its true p-bar-dot
    draws = [x - y for t in range(200) for x, y in zip(_betas(a.lie(_honest(t))), (0.5, -0.5, 2.0))]
    assert 0.4 < math.sqrt(sum(d * d for d in draws) / len(draws)) < 0.6  # sigma 0.5 per axis


def test_frozen_repeats_the_share_of_start_s_with_the_tick_moving_on():
    liar = _liar(kind="frozen", start_s=0.5)
    first = liar.lie(_honest(50, beta=(1.0, 1.0, 1.0)))
    later = liar.lie(_honest(80, beta=(0.0, 0.0, 3.0), yaw=-1.0))
    assert (later.tick, later.t_s) == (80, 0.8)
    assert (later.pbar, later.pbar_dot, later.yaw_rad) == (first.pbar, first.pbar_dot, first.yaw_rad)


def test_the_shipped_twin_has_one_constant_liar_far_beyond_the_normals():
    s, twin = load(RESILIENT), load(ADVERSARY)
    assert s.resilience.f == twin.resilience.f == 1 and not s.adversary
    assert adversary_of(twin, 7) is not None and adversary_of(twin, 1) is None
    assert msgspec.structs.replace(twin, adversary=[], name=s.name, description=s.description) == s


# -- W-MSR against each kind of liar, on resilient-7 ------------------------------------------
LIARS = {  # UAV 7 (heard by 1 to 4), each far outside what an honest UAV would share
    "constant": Adversary(id=7, kind="constant", value_m=(3.0, -3.0, 3.6)),
    "ramp": Adversary(id=7, kind="ramp", start_s=2.0, rate_m_s=(0.25, 0.25, 0.1)),
    "noise": Adversary(id=7, kind="noise", sigma_m=2.0, seed=1),
    "frozen": Adversary(id=7, kind="frozen", start_s=0.0),  # a stubborn UAV at its beta(0), y = 1.6 m
}
FLIGHT_S = 12.0


def _with(f: int, kind: str):
    s = load(RESILIENT)
    return msgspec.structs.replace(s, resilience=msgspec.structs.replace(s.resilience, f=f), adversary=[LIARS[kind]])


def _flown(f: int, kind: str, plant: str = "ideal"):
    return run(_with(f, kind), plant=plant, duration_s=FLIGHT_S)


def _held(summary) -> None:
    """W-MSR's claim: the normals agree (< 5 cm), inside their initial range per axis, safely."""
    n = summary.resilience
    assert n.normal_ids == [1, 2, 3, 4, 5, 6]
    assert n.final_spread_m < 0.05 and n.time_to_consensus_s is not None
    assert n.inside_initial_range == [True, True, True], n.initial_range_margin_m
    assert summary.violations == 0 and not summary.flight_failed
    start_s = next(
        a.start_s for a in LIARS.values() if summary.resilience.adversaries[0].startswith(f"UAV 7: {a.kind}")
    )
    assert summary.uav["7"].lies == round((FLIGHT_S - start_s) / PERIOD_S)  # a lie a tick from start_s
    assert summary.uav["1"].trimmed_from["7"] > 0  # the liar is heard, and left out


def _normals_shift_m(summary, reference) -> float:
    return math.dist(summary.resilience.consensus_beta_m, reference)


@pytest.mark.parametrize("kind", list(LIARS))
def test_with_f_1_no_liar_moves_the_normals_out_of_their_initial_range(kind):
    _held(_flown(1, kind))


@pytest.mark.parametrize("kind", ["constant", "ramp"])
def test_with_f_0_a_constant_or_ramp_liar_drags_the_normals_more_than_a_metre(kind):
    honest = predicted_consensus_beta(load(RESILIENT))  # f = 0 without a liar: the omega point
    s = _flown(0, kind)
    assert s.resilience.final_spread_m < 0.05  # they agree ...
    assert _normals_shift_m(s, honest) > 1.0  # ... where the liar wants them
    assert s.resilience.inside_initial_range == [False, False, False]
    assert s.resilience.trimmed_values == 0  # (f = 0: the paper's law trims nothing)


def test_with_f_0_a_noisy_liar_keeps_the_normals_from_converging():
    paper, resilient = _flown(0, "noise"), _flown(1, "noise")
    assert paper.resilience.time_to_consensus_s is None and paper.resilience.final_spread_m >= 0.05
    assert paper.resilience.final_spread_m > 100 * resilient.resilience.final_spread_m
    assert "no consensus" in paper.verdict and "outside their initial range" in paper.verdict


def test_with_f_0_a_frozen_liar_leads_the_normals_to_where_it_stopped():
    s = _flown(0, "frozen")
    assert s.resilience.consensus_beta_m == pytest.approx((0.6, 1.6, 2.4), abs=0.05)  # its beta(0)
    assert s.resilience.inside_initial_range == [True, False, True]  # y 1.6 m: beyond the normals' 1.3


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(LIARS))
def test_on_mujoco_f_1_holds_and_f_0_does_not(kind):
    """On the rigid body with motor limits, the same liars as on model (1), the noisy one at
    2 m too: its values that fall inside the normals' range are kept (as W-MSR keeps them)
    and jump every tick; without the slew limit on W-MSR's reference rate
    (agents.msr.slew_limited) the rate's jumps tilted UAV 4 to 50 deg and into the x
    wall (35 violations, measured; docs/theory.md#what-is-only-measured)."""
    resilient = _flown(1, kind, plant="mujoco")
    _held(resilient)
    paper = _flown(0, kind, plant="mujoco")
    honest = predicted_consensus_beta(load(RESILIENT))
    if kind in ("constant", "ramp"):
        assert _normals_shift_m(paper, honest) > 1.0
    elif kind == "noise":
        assert paper.resilience.time_to_consensus_s is None and paper.violations > 0
        assert paper.resilience.final_spread_m > 100 * resilient.resilience.final_spread_m
    else:  # frozen: led out of their range on y, to the liar's beta(0)
        assert paper.resilience.inside_initial_range == [True, False, True]


def test_the_shipped_adversary_twin_holds_and_its_verdict_speaks_of_the_normals():
    s = run(load(ADVERSARY), plant="ideal", duration_s=FLIGHT_S)
    _held(s)
    assert s.verdict.startswith("ok: 0 violations, the normals (UAV 7 lying) at consensus at ")
    assert s.verdict.endswith("inside their initial range") and "predicted point" not in s.verdict
    honest = run(load(RESILIENT), plant="ideal", duration_s=FLIGHT_S)
    assert honest.resilience.normal_ids == list(range(1, 8)) and honest.resilience.adversaries == []
    assert "all UAVs (no adversary) at consensus" in honest.verdict
    assert all("lies" not in msgspec.to_builtins(u) for u in honest.uav.values())


def test_the_delayed_invariant_is_not_claimed_under_w_msr():
    """J (corral.theory.delay) is omega-weighted; trimming changes the graph every tick, so the
    summary says the theory does not apply instead of predicting a point (and still flies)."""
    s = run(with_faults(load(RESILIENT), [DelayFault(delay_ms=50)]), plant="ideal", duration_s=3.0)
    assert s.fault_theory["applies"] is False and "W-MSR" in s.fault_theory["why_not"]
    resilient = load(RESILIENT)
    paper = msgspec.structs.replace(resilient, resilience=msgspec.structs.replace(resilient.resilience, f=0))
    assert run(with_faults(paper, [DelayFault(delay_ms=50)]), plant="ideal", duration_s=3.0).fault_theory["applies"]


def test_a_200_ms_delay_on_every_edge_does_not_let_the_liar_through():
    """Measured, not proved: W-MSR compares the delayed neighbour values with the own current
    one; with 200 ms on every edge the normals still agree inside their initial range."""
    s = run(with_faults(load(ADVERSARY), [DelayFault(delay_ms=200)]), plant="ideal", duration_s=FLIGHT_S)
    assert s.resilience.final_spread_m < 0.05 and s.resilience.inside_initial_range == [True, True, True]
    assert s.violations == 0 and s.lost_shares == 0

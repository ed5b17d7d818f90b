"""Resilient consensus: a lying agent's shares (corral/agents/adversary.py), and W-MSR against
each kind of liar on resilient-7 (docs/theory.md#resilient-consensus)."""

from __future__ import annotations

import math

import msgspec
import pytest

from corral.agents.adversary import Liar, adversary_of
from corral.messages import Share
from corral.scenario import Adversary, load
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

"""``[control] law = "linear"``: the baseline the paper improves on, consensus of beta itself.

The same law as the paper's (:class:`corral.agents.controller.Controller`: the reference
consensus (3), the loops (6)-(10), the governor, W-MSR, tracking onboard) without its
barrier transform (2): every axis is flown as an unbounded one, so p-bar = beta, c = 1,
eta = 0, and the reference p-bar_d is beta_d. Then (3a) is the linear consensus
beta-dot_d,i = k1 sum_j a_ij (beta_j - beta_i), its rate the same of the beta-dots, tracked
by the same second-order position loop and attitude loop: the consensus of Ren and Beard
(the paper's reference [15]) through the paper's position-to-attitude loop. Nothing in the
law knows the box: the governor keeps the vehicle's envelope, not the walls. So a run of
both laws on one scenario shows what the transform alone does (``corral compare``).

Its consensus point is where omega^T beta_d(0) puts it
(:func:`corral.theory.prediction.predicted_consensus_beta` of a linear-law scenario).
"""

from __future__ import annotations

import msgspec

from corral.agents.controller import Controller, from_scenario
from corral.scenario import Box, Scenario
from corral.theory.prediction import law_reference
from corral.transform import beta_of


def unbounded(scenario: Scenario) -> Scenario:
    """The scenario as the linear law sees it: no walls on any axis, and a fixed reference
    (``[control.fixed_reference]``, given in the paper's p-bar) at the same point in beta."""
    bounds = scenario.box.bounds
    fixed = scenario.control.fixed_reference
    held = {name: beta_of(v, bounds[k]) for k, name in enumerate("xyz") if (v := fixed.axis(k)) is not None}
    control = msgspec.structs.replace(scenario.control, fixed_reference=msgspec.structs.replace(fixed, **held))
    return msgspec.structs.replace(scenario, box=Box(), control=control)


def make(scenario: Scenario, index: int, *, rigid_body: bool = True) -> Controller:
    """The linear law of ``scenario.uav[index]``, from the paper's reference point in beta
    (:func:`corral.theory.prediction.law_reference`: both laws start from one reference)."""
    start = law_reference(scenario, scenario.uav[index])
    return from_scenario(unbounded(scenario), index, rigid_body=rigid_body, pbar_d0=start)

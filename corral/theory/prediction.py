"""What the topology and the references predict before a run starts (no I/O).

With no delay, the Euler update of (3a) conserves omega^T p-bar_d exactly, where omega is
the left eigenvector of L-bar = diag(k1) L for eigenvalue 0 with sum 1 (:func:`corral.graph.omega`),
so every UAV's p-bar_d tends to omega^T p-bar_d(0) and beta to its inverse transform.
This module computes p-bar_d(0) as the scenario sets it up (the runner, the agents and
``corral check`` all take it from here) and that predicted point.

The theory is the paper's law's, and the linear law's (``[control] law = "linear"``, the
same law on beta itself: :func:`as_flown` drops the walls); a law of your own has none
here, and its predicted point is None.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Optional

import msgspec

from corral import graph as g
from corral.offsets import offset_at
from corral.scenario import Box, Scenario, Uav
from corral.transform import beta_of, pbar_of

Vec3 = tuple[float, float, float]


def has_theory(scenario: Scenario) -> bool:
    """Whether this module's theory is the law's: the paper's or the linear law."""
    return scenario.control.law in ("paper", "linear")


def as_flown(scenario: Scenario) -> Scenario:
    """The scenario as its law's transform sees it: the linear law's without walls (beta
    itself), any other's as it is."""
    return msgspec.structs.replace(scenario, box=Box()) if scenario.control.law == "linear" else scenario


def why_no_consensus(graph: g.Graph) -> Optional[str]:
    """Why no consensus can come on ``graph`` (no directed spanning tree); None: it can."""
    return None if g.has_spanning_tree(graph) else g.no_spanning_tree_reason(graph)


def scenario_graph(scenario: Scenario) -> g.Graph:
    """The scenario file's graph (edges j -> i with weight a_ij)."""
    return g.Graph.of(scenario.ids, [(e.from_, e.to, e.weight) for e in scenario.edge])


def initial_reference(scenario: Scenario, uav: Uav) -> Vec3:
    """p-bar_d(0) of ``uav``: its ``reference`` if given, else the transformed initial
    position p-bar(beta(0)); an axis of ``[control.fixed_reference]`` at its fixed value."""
    bounds = scenario.box.bounds
    reference = uav.reference
    if reference is None:
        delta = offset_at(uav.offset, 0.0).value
        reference = tuple(pbar_of(uav.position[k] - delta[k], bounds[k]) for k in range(3))
    fixed = scenario.control.fixed_reference
    return tuple(f if (f := fixed.axis(k)) is not None else reference[k] for k in range(3))  # type: ignore[return-value]


def law_reference(scenario: Scenario, uav: Uav) -> Vec3:
    """The reference the scenario's law starts ``uav`` from: the paper's p-bar_d(0)
    (:func:`initial_reference`); the linear law's the same point in beta, m (its inverse
    transform: both laws start from one reference)."""
    pbar = initial_reference(scenario, uav)
    if scenario.control.law != "linear":
        return pbar
    bounds = scenario.box.bounds
    return (beta_of(pbar[0], bounds[0]), beta_of(pbar[1], bounds[1]), beta_of(pbar[2], bounds[2]))


def predicted_consensus_beta(scenario: Scenario) -> Optional[list[float]]:
    """Inverse transform of omega^T p-bar_d(0) per axis, m; None without a spanning tree or
    for a law without this theory (:func:`has_theory`). With ``[clock] share_delay_ticks``
    (lockstep hears a share that many ticks after it is sent) the point of that delay
    (:func:`held_point`, exact for one tick)."""
    if not has_theory(scenario):
        return None
    if scenario.clock.share_delay_ticks:
        return held_point(scenario, scenario.clock.share_delay_ticks)
    return consensus_beta(scenario, [law_reference(scenario, u) for u in scenario.uav])


def held_point(scenario: Scenario, delay_ticks: int) -> Optional[list[float]]:
    """The consensus point (beta, m) with ``delay_ticks`` on every edge if the UAVs held still at
    their initial beta for the first ``delay_ticks`` ticks (J at onset,
    :mod:`corral.theory.delay`, when the references hold and the UAVs start at them); None
    without a spanning tree. Exact for one tick (only the positions of tick 0 enter J)."""
    import numpy as np

    k1 = [scenario.gains_of(u).k1 for u in scenario.uav]
    w = g.omega(scenario_graph(scenario), k1)
    if w is None:
        return None
    bounds = scenario.box.bounds
    index = {uid: k for k, uid in enumerate(scenario.ids)}
    ref = np.asarray([initial_reference(scenario, u) for u in scenario.uav])
    start = np.asarray(
        [
            [pbar_of(u.position[a] - offset_at(u.offset, 0.0).value[a], bounds[a]) for a in range(3)]
            for u in scenario.uav
        ]
    )
    h, d = scenario.control_period_s, delay_ticks
    j = w @ ref
    s = 0.0
    for e in scenario.edge:
        c = w[index[e.to]] * k1[index[e.to]] * e.weight
        j = j + h * d * c * start[index[e.from_]]
        s += c * d
    point = j / (1.0 + h * s)
    return [beta_of(float(point[a]), bounds[a]) for a in range(3)]


def consensus_beta(scenario: Scenario, pbar_d: Sequence[Sequence[float]]) -> Optional[list[float]]:
    """Inverse transform of omega^T p-bar_d per axis, m, for the references ``pbar_d`` (one
    per UAV, scenario order: p-bar_d(0) for the prediction, or a run's now); None without a
    spanning tree."""
    w = g.omega(scenario_graph(scenario), [scenario.gains_of(u).k1 for u in scenario.uav])
    if w is None:
        return None
    import numpy as np  # only here: an agent process, which needs none of this, does not load it

    pbar = w @ np.asarray(pbar_d)
    bounds = as_flown(scenario).box.bounds
    return [beta_of(float(pbar[k]), bounds[k]) for k in range(3)]


def predicted_consensus_yaw(scenario: Scenario) -> Optional[float]:
    """omega_2^T psi_d(0) (omega of diag(k2) L), rad; None without a spanning tree,
    without yaw consensus or for a law without this theory."""
    if not scenario.control.yaw_consensus or not has_theory(scenario):
        return None
    import numpy as np

    w = g.omega(scenario_graph(scenario), [scenario.gains_of(u).k2 for u in scenario.uav])
    return None if w is None else float(w @ np.asarray([u.yaw_reference for u in scenario.uav]))


def initial_range_beta(scenario: Scenario, ids: list[int]) -> list[tuple[float, float]]:
    """Per axis x, y, z, (min, max) over the UAVs ``ids`` of beta_d(0), the inverse transform
    of p-bar_d(0), m: the range W-MSR keeps the normals' consensus inside
    (docs/theory.md#resilient-consensus)."""
    bounds = scenario.box.bounds
    refs = [initial_reference(scenario, u) for u in scenario.uav if u.id in ids]
    return [
        (min(beta_of(r[k], bounds[k]) for r in refs), max(beta_of(r[k], bounds[k]) for r in refs)) for k in range(3)
    ]

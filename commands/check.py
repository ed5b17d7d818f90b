"""``corral check``: what the topology and the references predict before a run starts.

Reads a scenario; reports whether the graph has a directed spanning tree (and its root
component), omega, the predicted consensus point in beta-space (:mod:`corral.prediction`)
and the rate bound. A graph without a spanning tree is a warning (consensus is
impossible), not an error. Pure apart from :func:`load` in the caller.
"""

from __future__ import annotations

from typing import Any

from corral import graph as g
from corral.prediction import predicted_consensus_beta, predicted_consensus_yaw, scenario_graph
from corral.scenario import Scenario


def check(scenario: Scenario) -> dict[str, Any]:
    """The report ``corral check --json`` prints."""
    graph = scenario_graph(scenario)
    k1 = [scenario.gains_of(u).k1 for u in scenario.uav]
    w = g.omega(graph, k1)
    warnings: list[str] = []
    root_ids = g.roots(graph)
    if not root_ids:
        warnings.append("the graph has no directed spanning tree: consensus is impossible")
    if scenario.control.dead_band_m > 0.0:
        warnings.append(
            f"dead band of {scenario.control.dead_band_m} m: references freeze early, "
            "so the consensus point is only approximately the predicted one"
        )
    return {
        "scenario": scenario.name,
        "n_uav": len(scenario.uav),
        "n_edge": len(scenario.edge),
        "spanning_tree": bool(root_ids),
        "roots": root_ids,
        "omega": None if w is None else {str(uid): float(x) for uid, x in zip(scenario.ids, w)},
        "predicted_consensus_beta_m": predicted_consensus_beta(scenario),
        "predicted_consensus_yaw_rad": predicted_consensus_yaw(scenario),
        "rate_bound_per_s": g.rate_bound(graph, k1),
        "errors": [],
        "warnings": warnings,
    }


def error_report(message: str) -> dict[str, Any]:
    """The ``--json`` report of a scenario that failed to load."""
    return {
        "spanning_tree": None,
        "roots": [],
        "omega": None,
        "predicted_consensus_beta_m": None,
        "rate_bound_per_s": None,
        "errors": [message],
        "warnings": [],
    }

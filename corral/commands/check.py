"""``corral check``: what the topology and the references predict before a run starts.

Reads a scenario; reports whether the graph has a directed spanning tree (and its root
component), omega, the predicted consensus point in beta-space (:mod:`corral.prediction`)
and the rate bound; the vehicle's envelope (:mod:`corral.envelope`), each UAV's demand at
the start against it and a verdict (:mod:`corral.feasibility`). A graph without a spanning
tree, or a UAV that needs the governor, is a warning, not an error. Pure apart from
:func:`load` in the caller.
"""

from __future__ import annotations

from typing import Any

from corral import graph as g
from corral.delay_theory import delays_of, held_start_point
from corral.edge_faults import describe
from corral.feasibility import initial_demands, warnings_of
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
    env, demands = initial_demands(scenario)
    warnings += warnings_of(scenario, demands)
    needs = [d.uav_id for d in demands if d.needs_governor]
    acts = [d.uav_id for d in demands if d.governor_acts]
    if not needs:
        verdict = "feasible: every demand at the start is within what the vehicle can brake from"
    elif scenario.control.governor == "on":
        verdict = f"needs the governor (UAVs {needs}); it is on"
    else:
        verdict = f'infeasible with governor = "off": UAVs {needs} ask for more than they can brake from'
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
        "envelope": {
            "thrust_to_weight": env.thrust_to_weight,
            "tilt_limit_deg": env.tilt_limit_deg,
            "up_m_s2": env.up_m_s2,
            "down_m_s2": env.down_m_s2,
            "horizontal_m_s2": env.horizontal_m_s2,
            "planned_fraction": env.fraction,
            "cruise_speed_m_s": env.cruise_speed_m_s,
        },
        "governor": scenario.control.governor,
        "demands": [
            {
                "uav": d.uav_id,
                "reference_error_m": d.reference_error_m,
                "consensus_speed_m_s": d.consensus_speed_m_s,
                "axes": [a._asdict() for a in d.axes],
                "needs_governor": d.needs_governor,
                "governor_expected_to_act": d.governor_acts,
            }
            for d in demands
        ],
        "verdict": verdict,
        "governor_expected_to_act": bool(acts) and scenario.control.governor == "on",
        "errors": [],
        "warnings": warnings,
        "edge_faults": edge_faults(scenario),
    }


def edge_faults(scenario: Scenario) -> Any:
    """What the scenario's edge faults do to the prediction (None without faults): the
    zero-delay point, and under one constant delay on every edge an estimate of the delayed
    one, which depends on the first tau of flight (:mod:`corral.delay_theory`)."""
    if not scenario.fault:
        return None
    delays, why = delays_of(scenario)
    uniform = None if delays is None or len(set(delays.values())) != 1 else next(iter(delays.values()))
    tau_s = None if uniform is None else uniform * scenario.control_period_s
    out = {
        "faults": [describe(f) for f in scenario.fault],
        "zero_delay_consensus_beta_m": predicted_consensus_beta(scenario),
        "delay_ticks": uniform,
        "tau_s": tau_s,
        "estimate_consensus_beta_m": None if tau_s is None else held_start_point(scenario, tau_s * 1000.0),
    }
    if tau_s is not None:
        out["note"] = (
            f"the delayed consensus depends on the first tau = {tau_s:g} s of flight (J at onset sums p-bar over "
            "it): the estimate assumes the UAVs hold still at their start and the governor scales no reference; "
            "corral sim's summary (fault_theory) has the exact point"
        )
    else:
        out["note"] = (
            f"no delayed point is predicted ({why or 'the delays differ per edge'}): see corral sim's fault_theory"
        )
    return out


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

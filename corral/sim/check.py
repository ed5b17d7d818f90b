"""What ``corral check`` reports before a run starts: the topology and the references'
predictions as one dict (:func:`check`, what ``--json`` prints), with the short flights that
estimate the governor's shift (:mod:`corral.sim.governor_shift`) and, tracking onboard, the
point the swarm lands at under a constant link delay (:func:`link_delay_landing`,
:mod:`corral.sim.link_delay_point`). The command (:mod:`corral.commands.check`) parses,
calls these and prints."""

from __future__ import annotations

import math
from typing import Any

from corral import graph as g
from corral.faults.edge import describe
from corral.metrics import CONSENSUS_SPREAD_M
from corral.scenario import Scenario
from corral.theory import robustness as rb
from corral.theory.delay import delays_of, held_start_point
from corral.theory.feasibility import initial_demands, verdict_of, warnings_of
from corral.theory.prediction import (
    as_flown,
    has_theory,
    predicted_consensus_beta,
    predicted_consensus_yaw,
    scenario_graph,
)


def references_of(scenario: Scenario) -> dict[str, dict[str, list[float]]]:
    """Each reference a scenario sets, in both coordinates: ``pbar`` (as the paper writes it,
    ``reference``) and ``beta_m`` (the box's metres, ``reference_m``)."""
    from corral.transform import beta_of

    bounds = scenario.box.bounds
    return {
        str(u.id): {"pbar": list(u.reference), "beta_m": [beta_of(p, b) for p, b in zip(u.reference, bounds)]}
        for u in scenario.uav
        if u.reference is not None
    }


def check(scenario: Scenario, *, shift: bool = True) -> dict[str, Any]:
    """The report ``corral check --json`` prints; ``shift``: fly the ideal-plant run that
    says where the governor lands the consensus point (``--no-shift``: False)."""
    graph = scenario_graph(scenario)
    k1 = [scenario.gains_of(u).k1 for u in scenario.uav]
    w = g.omega(graph, k1)
    warnings: list[str] = []
    root_ids = g.roots(graph)
    no_tree = None if root_ids else g.no_spanning_tree_reason(graph)
    if scenario.control.dead_band_m > 0.0:
        warnings.append(
            f"dead band of {scenario.control.dead_band_m} m: references freeze early, "
            "so the consensus point is only approximately the predicted one"
        )
    theory, flown = has_theory(scenario), as_flown(scenario)
    env, demands = initial_demands(flown)
    if not theory:  # (the demands are the paper's loops'; the vehicle's envelope is every law's)
        demands = []
    warnings += warnings_of(flown, demands)
    delay = scenario.clock.share_delay_ticks
    if delay:
        late_ms = delay * scenario.control_period_s * 1e3
        warnings.append(
            f"[clock] share_delay_ticks = {delay}: lockstep uses every share {late_ms:g} ms"
            " late, a delay the law's margins must carry; the start's feasibility here is judged"
            " without it (fly it: corral sim, corral faults)"
        )
    acts = [d.uav_id for d in demands if d.governor_acts]
    landed = governor_shift(scenario, run=shift and theory, spanning_tree=bool(root_ids))
    if not theory:
        landed["reason"] = f"the law {law_name(scenario.control.law)} is not the paper's"
    warnings += landed.pop("warnings")
    tolerance = rb.tolerance(graph, scenario.resilience.f)
    warnings += rb.warnings_of(graph, tolerance)
    verdict = (
        verdict_of(flown, env, demands, landed["shift_m"] if landed["estimated"] else None)
        if theory
        else f"not judged: the start's feasibility is the paper's law's, and {law_name(scenario.control.law)} flies"
    )
    if no_tree is not None:  # (first: whatever the start's demands, no consensus can come)
        verdict = f"no consensus: {no_tree} (the start: {verdict})"
    return {
        "scenario": scenario.name,
        "law": scenario.control.law,
        "analyses": analyses_of(scenario),
        "n_uav": len(scenario.uav),
        "n_edge": len(scenario.edge),
        "spanning_tree": bool(root_ids),
        "no_spanning_tree_reason": no_tree,
        "references": references_of(scenario),
        "roots": root_ids,
        "omega": None if w is None else {str(uid): float(x) for uid, x in zip(scenario.ids, w)},
        "predicted_consensus_beta_m": predicted_consensus_beta(scenario),
        "predicted_consensus_yaw_rad": predicted_consensus_yaw(scenario),
        "rate_bound_per_s": g.rate_bound(graph, k1),
        **robustness_report(tolerance),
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
        "governor_shift": landed,
        "verdict": verdict,
        "governor_expected_to_act": bool(acts) and scenario.control.governor == "on",
        "errors": [],
        "warnings": warnings,
        "edge_faults": edge_faults(scenario),
    }


LAWS = {  # a built-in law -> what it is, for the report
    "paper": "the paper's law",
    "linear": "the paper's loops on beta itself, without the barrier transform",
}
ANALYSES = ("omega_point", "delay_theory", "delay_margin", "governor_shift")


def analyses_of(scenario: Scenario) -> dict[str, str]:
    """Which of the report's analyses apply to the scenario's law: "applies", or why not
    (the omega point, the delay theory, the position loop's delay margin, the governor's
    shift are the paper's law's; the linear law is the same law on beta, so they apply there
    too, without the transform; a law of your own has none of them)."""
    law = scenario.control.law
    if law == "paper":
        return dict.fromkeys(ANALYSES, "applies")
    if law == "linear":
        return dict.fromkeys(ANALYSES, "applies, to beta itself (no transform)")
    return dict.fromkeys(ANALYSES, "not computed: the paper's law's, and this law is your own")


def law_name(law: str) -> str:
    """``[control] law`` as a person wrote it: a law of the scenario's folder by its file's
    name (the decoder made its path absolute)."""
    if ":" in law and law.rpartition(":")[0].endswith(".py"):
        path, _, name = law.rpartition(":")
        return f"{path.rpartition('/')[2]}:{name}"
    return law


def law_line(report: dict[str, Any]) -> str:
    """The text report's line of the law."""
    law = law_name(report["law"])
    what = LAWS.get(law, "a law of your own")
    applies = sorted({v for v in report["analyses"].values()})
    return f"law: {law} ({what}); the omega point, delay theory, delay margin and governor shift: {'; '.join(applies)}"


def robustness_report(t: rb.Tolerance) -> dict[str, Any]:
    """The report's robustness fields: ``robustness`` (the largest r, None above
    :data:`corral.theory.robustness.EXACT_MAX_UAVS` UAVs) with ``robustness_witness``, two sets
    neither of which is (r+1)-reachable; ``robustness_bound``; ``robustness_rs``, the largest
    s for r = f+1; ``resilience_ok`` (the f-local model, (2f+1)-robust) and
    ``resilience_total_ok`` (the f-total model, (f+1, f+1)-robust), None where not computed."""
    robust, rs = t.robust, t.rs
    return {
        "robustness": None if robust is None else robust.r,
        "robustness_witness": None if robust is None or robust.witness is None else [list(s) for s in robust.witness],
        "robustness_bound": t.bound,
        "robustness_rs": None
        if rs is None
        else {"r": rs.r, "s": rs.s, "witness": None if rs.witness is None else [list(s) for s in rs.witness]},
        "resilience_f": t.f,
        "resilience_ok": t.local_ok,
        "resilience_total_ok": t.total_ok,
    }


def governor_shift(scenario: Scenario, *, run: bool, spanning_tree: bool) -> dict[str, Any]:
    """The report's ``governor_shift``: ``estimated`` and, if so, what the ideal-plant run
    found (:class:`corral.sim.governor_shift.Shift`'s fields), else the ``reason``;
    ``warnings`` (popped by :func:`check`) if that run left the box or flipped a UAV."""
    if not spanning_tree:
        return {"estimated": False, "reason": "no spanning tree, no consensus point", "warnings": []}
    if scenario.control.governor != "on":
        return {
            "estimated": False,
            "reason": "the governor is off: it scales no reference, so it moves no point",
            "warnings": [],
        }
    if not run:
        return {"estimated": False, "reason": "--no-shift", "warnings": []}
    from corral.sim.governor_shift import estimate

    found = estimate(scenario)
    assert found is not None  # (a spanning tree: there is a point)
    out: dict[str, Any] = {"estimated": True, **found._asdict()}
    # what keeps omega^T p-bar_d from being conserved, where the run took the mean beta
    out["not_conserved_by"] = (
        None if found.method == "invariant" else "edge faults" if scenario.fault else "a dead band"
    )
    warnings = []
    if found.violations:
        warnings.append(f"the ideal-plant run put a beta outside the box on {found.violations} ticks")
    if found.flipped:
        warnings.append(f"UAVs {found.flipped} flipped in the ideal-plant run")
    out["warnings"] = warnings
    return out


def edge_faults(scenario: Scenario) -> Any:
    """What the scenario's edge faults do to the prediction (None without faults): the
    zero-delay point, and under one constant delay on every edge an estimate of the delayed
    one, which depends on the first tau of flight (:mod:`corral.theory.delay`)."""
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
        "estimate_consensus_beta_m": None
        if tau_s is None or scenario.control.law != "paper"
        else held_start_point(scenario, tau_s * 1000.0),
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


def error_report(messages: list[str]) -> dict[str, Any]:
    """The ``--json`` report of a scenario that failed to load: ``errors``, one line per
    problem (:attr:`corral.scenario.ScenarioError.messages`)."""
    return {
        "spanning_tree": None,
        "roots": [],
        "omega": None,
        "predicted_consensus_beta_m": None,
        "rate_bound_per_s": None,
        "robustness": None,
        "resilience_ok": None,
        "governor_shift": None,
        "verdict": None,
        "errors": list(messages),
        "warnings": [],
    }


def strict_refusal(report: dict[str, Any]) -> Any:
    """Why ``--strict`` refuses the scenario (None: it does not): ``resilience_ok`` not true."""
    if report["resilience_ok"]:
        return None
    f = report["resilience_f"]
    if f == 0:
        return "--strict: the graph has no directed spanning tree (1-robustness), which f = 0 needs"
    if report["resilience_ok"] is None:
        return f"--strict: [resilience] f = {f} is not shown to be tolerated (robustness not computed)"
    return f"--strict: [resilience] f = {f} is not tolerated: the graph is {report['robustness']}-robust, below 2f+1"


LANDING_FLIGHT_S = 60.0  # the link-delay flight's least length (longer if the scenario is)


def link_delay_landing(scenario: Scenario, delay_ms: float) -> dict[str, Any]:
    """Tracking onboard: where the swarm lands with ``delay_ms`` each way on every agent's
    link (:mod:`corral.sim.link_delay_point`, a flight of ``LANDING_FLIGHT_S`` or the
    scenario's duration), and how far that is from the zero-delay point."""
    from corral.sim.link_delay_point import fly

    found = fly(scenario, dict.fromkeys(scenario.ids, delay_ms), max(LANDING_FLIGHT_S, scenario.duration_s))
    zero = predicted_consensus_beta(scenario)
    converged = found.spread_m < CONSENSUS_SPREAD_M
    return {
        "estimated": converged,
        "landed_beta_m": list(found.landed_beta_m) if converged else None,
        "spread_m": found.spread_m,
        "flown_s": found.flown_s,
        "delay_ticks": found.delay_ticks[scenario.ids[0]],
        "shift_m": None if zero is None or not converged else math.dist(found.landed_beta_m, zero),
    }

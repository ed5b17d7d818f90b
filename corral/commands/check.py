"""``corral check``: what the topology and the references predict before a run starts.

Reads a scenario; reports whether the graph has a directed spanning tree (and its root
component), omega, the predicted consensus point in beta-space (:mod:`corral.prediction`)
and the rate bound; the vehicle's envelope (:mod:`corral.envelope`), each UAV's demand at
the start against it, where the governor lands the consensus point (a short ideal-plant
run, :mod:`corral.commands.governor_shift`; ``--no-shift`` skips it) and a verdict
(:mod:`corral.feasibility`). A graph without a spanning tree, a UAV that needs the
governor or a point that will move is a warning, not an error (exit 0). The graph's
robustness and whether ``[resilience] f`` is tolerated (:mod:`corral.robustness`): a warning
naming the two sets at fault, and with ``--strict`` bad input (exit 2) unless tolerated is
shown (``resilience_ok`` true; f = 0: a spanning tree). :func:`check` is
pure; :func:`run`, the command, loads the scenario and prints the report as text or, with
``--json``, as JSON (``--link-delay-ms``: tracking on the agent, the position loop's delay
margin, :mod:`corral.delay_margin`; tracking onboard, where the swarm lands under that delay,
:mod:`corral.commands.link_delay_point`).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from corral import graph as g
from corral import robustness as rb
from corral.commands import link_fault_flags, options
from corral.commands.args import BadInput
from corral.delay_theory import delays_of, held_start_point
from corral.edge_faults import describe
from corral.feasibility import initial_demands, verdict_of, warnings_of
from corral.prediction import predicted_consensus_beta, predicted_consensus_yaw, scenario_graph
from corral.scenario import Scenario, ScenarioError, load


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--link-delay-ms",
        type=link_fault_flags.delay_ms,
        default=None,
        metavar="MS",
        help="the position loop's delay margin, and whether MS each way on every link is inside it",
    )
    parser.add_argument(
        "--no-shift",
        action="store_true",
        help="skip the ideal-plant run that measures where the governor lands the consensus point",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="refuse (exit 2) a scenario whose [resilience] f the graph is not shown to tolerate",
    )
    options.add_edge_faults(parser)


def run(args: argparse.Namespace) -> int:
    from corral.delay_margin import link_delay_report

    try:
        load(args.scenario)
    except ScenarioError as exc:
        if args.json:
            print(json.dumps(error_report(exc.messages)))
        raise BadInput("SCENARIO", str(exc)) from None
    scenario = options.load_scenario(args)
    report = check(scenario, shift=not args.no_shift)
    refused = _strict_refusal(report) if args.strict else None
    if refused is not None:
        report["errors"] = [refused]
    link = None
    if args.link_delay_ms is not None:
        link = link_delay_report(scenario, args.link_delay_ms)
        link["tracking"] = scenario.control.tracking
        if scenario.control.tracking == "onboard":
            link["landed"] = link_delay_landing(scenario, args.link_delay_ms)
    if args.json:
        if link is not None:
            report["link_delay"] = link
        print(json.dumps(report))
    else:
        _print_report(report)
        if link is not None:
            _print_link_delay(link, args.link_delay_ms)
    if refused is not None:
        raise BadInput("SCENARIO", f"{args.scenario}: {refused}")
    return 0


def _strict_refusal(report: dict[str, Any]) -> Any:
    """Why ``--strict`` refuses the scenario (None: it does not): ``resilience_ok`` not true."""
    if report["resilience_ok"]:
        return None
    f = report["resilience_f"]
    if f == 0:
        return "--strict: the graph has no directed spanning tree (1-robustness), which f = 0 needs"
    if report["resilience_ok"] is None:
        return f"--strict: [resilience] f = {f} is not shown to be tolerated (robustness not computed)"
    return f"--strict: [resilience] f = {f} is not tolerated: the graph is {report['robustness']}-robust, below 2f+1"


def _print_report(report: dict[str, Any]) -> None:
    print(f"scenario {report['scenario']}: {report['n_uav']} UAVs, {report['n_edge']} edges")
    if report["spanning_tree"]:
        print(f"  directed spanning tree: yes, root component {report['roots']}")
        omega = ", ".join(f"{k}: {v:.4g}" for k, v in report["omega"].items())
        print(f"  omega: {omega}")
        beta = ", ".join(f"{x:.4f}" for x in report["predicted_consensus_beta_m"])
        f = report["resilience_f"]
        law = f" (the paper's law; W-MSR with f = {f} lands elsewhere)" if f else ""
        print(f"  predicted consensus beta: [{beta}] m{law}")
        print(f"  {_landed_line(report['governor_shift'])}")
        if report["rate_bound_per_s"] is not None:
            print(f"  rate bound min Re(lambda != 0): {report['rate_bound_per_s']:.4g} 1/s")
    print(f"  {_robustness_line(report)}")
    env = report["envelope"]
    print(
        f"  vehicle: thrust/weight {env['thrust_to_weight']:.2f}, tilt up to {env['tilt_limit_deg']:.0f} deg: "
        f"up {env['up_m_s2']:.1f}, down {env['down_m_s2']:.1f}, horizontal {env['horizontal_m_s2']:.1f} m/s^2; "
        f"the governor plans with {env['planned_fraction']:.0%}, cruise {env['cruise_speed_m_s']:.1f} m/s"
    )
    for d in report["demands"]:
        fastest = max(d["axes"], key=lambda a: abs(a["speed_m_s"]))
        print(
            f"  UAV {d['uav']}: reference error {d['reference_error_m']:.2f} m, consensus asks "
            f"{d['consensus_speed_m_s']:.1f} m/s, the loop {abs(fastest['speed_m_s']):.1f} m/s along "
            f"{fastest['axis']}" + (": needs the governor" if d["needs_governor"] else "")
        )
    print(f"  verdict: {report['verdict']}")
    if report["governor"] == "on":
        acts = "yes" if report["governor_expected_to_act"] else "no"
        print(f"  governor: on; expected to act at the start: {acts}")
    else:
        print("  governor: off (the paper's law literally)")
    for warning in report["warnings"]:
        print(f"  warning: {warning}")
    faults = report["edge_faults"]
    if faults is not None:
        print(f"  edge faults: {'; '.join(faults['faults'])}")
        zero = ", ".join(f"{x:.4f}" for x in faults["zero_delay_consensus_beta_m"] or ())
        print(f"    without delay the consensus would be at [{zero}] m")
        if faults["estimate_consensus_beta_m"] is not None:
            est = ", ".join(f"{x:.4f}" for x in faults["estimate_consensus_beta_m"])
            print(f"    with {faults['tau_s']:g} s on every edge: about [{est}] m")
        print(f"    {faults['note']}")


def _robustness_line(report: dict[str, Any]) -> str:
    f, ok = report["resilience_f"], report["resilience_ok"]
    if report["robustness"] is None:
        r = f"not computed above {rb.EXACT_MAX_UAVS} UAVs (at most {report['robustness_bound']}-robust)"
    else:
        rs = report["robustness_rs"]
        r = f"{report['robustness']}-robust, " + (
            f"({rs['r']}, {rs['s']})-robust" if rs["s"] else f"not ({rs['r']}, 1)-robust"
        )
    if f == 0:
        told = f"f = 0, the paper's law: needs 1-robust (a spanning tree): {'yes' if ok else 'NO'}"
    else:
        total = report["resilience_total_ok"]
        told = (
            f"f = {f}: {'tolerated' if ok else 'NOT tolerated' if ok is False else 'not checked'} "
            f"with up to f liars among any UAV's in-neighbours (needs {2 * f + 1}-robust), "
            f"{'tolerated' if total else 'NOT tolerated' if total is False else 'not checked'} "
            f"with up to f in all (needs ({f + 1}, {f + 1})-robust)"
        )
    return f"robustness: {r}; {told}"


def _landed_line(shift: dict[str, Any]) -> str:
    if not shift["estimated"]:
        return f"landed consensus beta: not estimated ({shift['reason']})"
    beta = ", ".join(f"{x:.4f}" for x in shift["landed_beta_m"])
    if shift["method"] == "invariant":
        how = f"ideal-plant run, {shift['flown_s']:.2f} s of flight to consensus"
    else:
        how = (
            f"ideal-plant run of the whole {shift['flown_s']:g} s with {shift['not_conserved_by']}, the mean beta "
            f"at its end, spread {shift['spread_m'] * 100:.3f} cm"
        )
    until = shift["shaped_until_s"]
    scaled = "no reference scaled" if until is None else f"the governor scaled references until {until:.2f} s"
    return (
        f"landed consensus beta ({how}, {shift['wall_s']:.1f} s here): [{beta}] m, "
        f"{shift['shift_m']:.3f} m from the predicted point; {scaled}"
    )


LANDING_FLIGHT_S = 60.0  # the link-delay flight's least length (longer if the scenario is)


def link_delay_landing(scenario: Scenario, delay_ms: float) -> dict[str, Any]:
    """Tracking onboard: where the swarm lands with ``delay_ms`` each way on every agent's
    link (:mod:`corral.commands.link_delay_point`, a flight of ``LANDING_FLIGHT_S`` or the
    scenario's duration), and how far that is from the zero-delay point."""
    from corral.commands.link_delay_point import CONSENSUS_SPREAD_M, fly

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


def _print_link_delay(margin: dict[str, Any], delay_ms: float) -> None:
    if margin["tracking"] == "onboard":
        landed = margin["landed"]
        print(
            f"  link delay: tracking onboard, the vehicles take their own terms of (3) from their own state: no "
            f"loop carries the link's delay; the neighbours' terms are 4 x {delay_ms:g} ms late"
        )
        if landed["estimated"]:
            beta = ", ".join(f"{x:.4f}" for x in landed["landed_beta_m"])
            shift = "" if landed["shift_m"] is None else f", {landed['shift_m']:.3f} m from the zero-delay point"
            print(
                f"    {delay_ms:g} ms each way: lands at [{beta}] m{shift} (a flight of {landed['flown_s']:g} s with "
                "the link's delay, MuJoCo)"
            )
        else:
            print(
                f"    {delay_ms:g} ms each way: no consensus within {landed['flown_s']:g} s (spread "
                f"{landed['spread_m'] * 100:.1f} cm): no point predicted"
            )
        return
    each = margin["margin_each_way_ms"]
    loop = min(margin["uav"], key=lambda r: r["link_margin_s"])
    without, with_it = each["without_prediction"], each["with_prediction"]
    print(
        f"  link delay: the position loop (UAV {loop['uav_id']}) crosses over at "
        f"{loop['crossover_rad_s']:.1f} rad/s with {loop['phase_margin_deg']:.0f} deg of phase margin after its "
        f"own lags: a margin of {without:.0f} ms each way without prediction, {with_it:.0f} ms with "
        f"it (the watchdog's max_age_s); prediction {margin['prediction']}"
    )
    inside = margin["inside_with_prediction" if margin["prediction"] == "on" else "inside_without_prediction"]
    print(f"    {delay_ms:g} ms each way: {'inside' if inside else 'OUTSIDE'} the margin")


def check(scenario: Scenario, *, shift: bool = True) -> dict[str, Any]:
    """The report ``corral check --json`` prints; ``shift``: fly the ideal-plant run that
    says where the governor lands the consensus point (``--no-shift``: False)."""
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
    acts = [d.uav_id for d in demands if d.governor_acts]
    landed = governor_shift(scenario, run=shift, spanning_tree=bool(root_ids))
    warnings += landed.pop("warnings")
    tolerance = rb.tolerance(graph, scenario.resilience.f)
    warnings += rb.warnings_of(graph, tolerance)
    verdict = verdict_of(scenario, env, demands, landed["shift_m"] if landed["estimated"] else None)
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


def robustness_report(t: rb.Tolerance) -> dict[str, Any]:
    """The report's robustness fields: ``robustness`` (the largest r, None above
    :data:`corral.robustness.EXACT_MAX_UAVS` UAVs) with ``robustness_witness``, two sets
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
    found (:class:`corral.commands.governor_shift.Shift`'s fields), else the ``reason``;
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
    from corral.commands.governor_shift import estimate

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

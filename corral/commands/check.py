"""``corral check``: what the topology and the references predict before a run starts.

Reads a scenario; reports whether the graph has a directed spanning tree (and its root
component), omega, the predicted consensus point in beta-space (:mod:`corral.theory.prediction`)
and the rate bound; the vehicle's envelope (:mod:`corral.theory.envelope`), each UAV's demand at
the start against it, where the governor lands the consensus point (a short ideal-plant
run, :mod:`corral.sim.governor_shift`; ``--no-shift`` skips it) and a verdict
(:mod:`corral.theory.feasibility`). A graph without a spanning tree, a UAV that needs the
governor or a point that will move is a warning, not an error (exit 0). The graph's
robustness and whether ``[resilience] f`` is tolerated (:mod:`corral.theory.robustness`): a warning
naming the two sets at fault, and with ``--strict`` bad input (exit 2) unless tolerated is
shown (``resilience_ok`` true; f = 0: a spanning tree). :func:`corral.sim.check.check` is
pure; :func:`run`, the command, loads the scenario and prints the report as text or, with
``--json``, as JSON (``--link-delay-ms``: tracking on the agent, the position loop's delay
margin, :mod:`corral.theory.delay_margin`; tracking onboard, where the swarm lands under that delay,
:mod:`corral.sim.link_delay_point`).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from corral.flags import link_faults, options
from corral.flags.args import BadInput
from corral.scenario import ScenarioError, load
from corral.sim.check import check, error_report, law_line, law_name, link_delay_landing, strict_refusal
from corral.theory import robustness as rb
from corral.theory.prediction import has_theory


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_scenario(parser)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--link-delay-ms",
        type=link_faults.delay_ms,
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
    from corral.theory.delay_margin import link_delay_report

    try:
        load(args.scenario)
    except ScenarioError as exc:
        if args.json:
            print(json.dumps(error_report(exc.messages)))
        raise BadInput("SCENARIO", str(exc)) from None
    scenario = options.load_scenario(args)
    report = check(scenario, shift=not args.no_shift)
    refused = strict_refusal(report) if args.strict else None
    if refused is not None:
        report["errors"] = [refused]
    link = None
    if args.link_delay_ms is not None and not has_theory(scenario):
        print(
            "corral check: warning: --link-delay-ms: the delay margin is the paper's law's, "
            f"not {law_name(scenario.control.law)}'s",
            file=sys.stderr,
        )
    elif args.link_delay_ms is not None:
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


def _print_report(report: dict[str, Any]) -> None:
    print(f"scenario {report['scenario']}: {report['n_uav']} UAVs, {report['n_edge']} edges")
    if not report["spanning_tree"]:  # (first: no consensus can come, whatever follows)
        why = report["no_spanning_tree_reason"].removeprefix("the graph has no directed spanning tree: ")
        print(f"  directed spanning tree: NO: {why}: consensus is impossible")
    print(f"  {law_line(report)}")
    if report["spanning_tree"]:
        print(f"  directed spanning tree: yes, root component {report['roots']}")
        omega = ", ".join(f"{k}: {v:.4g}" for k, v in report["omega"].items())
        print(f"  omega: {omega}")
        if report["predicted_consensus_beta_m"] is not None:
            beta = ", ".join(f"{x:.4f}" for x in report["predicted_consensus_beta_m"])
            f = report["resilience_f"]
            law = f" (the paper's law; W-MSR with f = {f} lands elsewhere)" if f else ""
            print(f"  predicted consensus beta: [{beta}] m{law}")
        print(f"  {_landed_line(report['governor_shift'])}")
        if report["rate_bound_per_s"] is not None:
            print(f"  rate bound min Re(lambda != 0): {report['rate_bound_per_s']:.4g} 1/s")
    for uid, ref in report["references"].items():  # (the ones the file sets)
        pbar = ", ".join(f"{x:.4f}" for x in ref["pbar"])
        beta = ", ".join(f"{x:.4f}" for x in ref["beta_m"])
        print(f"  UAV {uid}: reference p-bar [{pbar}] = beta [{beta}] m")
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
    if report["analyses"]["governor_shift"] != "applies" and not report["demands"]:
        pass  # (a law of your own: the paper's governor is not in it)
    elif report["governor"] == "on":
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

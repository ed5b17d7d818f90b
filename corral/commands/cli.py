"""The ``corral`` command line: argparse lives here, each command is a ``main`` elsewhere.

    corral check SCENARIO [--json]
    corral sim SCENARIO [--plant mujoco|ideal] [--duration S] [--summary PATH] [--record PATH.mcap]
    corral faults SCENARIO --sweep edge-delay-ms=0,50,200 [--sweep edge-loss=0,0.2] [--plant ideal|mujoco]
              [--duration S] [--tolerance] [--plot PATH.png] [--json] [--edge-* ...] [--seed N]
    corral plot RECORDING.mcap [--out DIR]
    corral export RUN.mcap --foxglove OUT.mcap
    corral router [--listen tcp/127.0.0.1:7447] [--swarm ID] [--users FILE --acl FILE] [--tls-cert F --tls-key F]
    corral up SCENARIO [--headless] [--duration S] [--clock lockstep|realtime] [--summary PATH]
              [--record PATH] [--run-dir DIR] [--router ENDPOINT]
              [--dashboard-host 127.0.0.1] [--dashboard-port 8080] [--secure [--tls]]
              [--link-delay-ms|--link-jitter-ms|--link-loss|--link-stall TARGET=V ...]
    corral compose SCENARIO [--out FILE] [--swarm ID] [--clock realtime|lockstep] [--duration S] [--links ...]
    corral link RUN-DIR TARGET [--delay-ms MS] [--jitter-ms MS] [--loss P] [--stall-s S] [--clear] [--json]
    corral proxy --upstream EP [--listen EP] [--swarm ID --target T] [--delay-ms MS] ...   (started by up)
    corral certs --out DIR [--host H ...]
    corral credentials SCENARIO --swarm ID --out DIR
    corral dashboard SCENARIO --swarm ID [ZENOH] [--host 127.0.0.1] [--port 8080] [--plant-silence-s 10]
    corral foxglove SCENARIO --swarm ID [ZENOH] [--host 127.0.0.1] [--port 8765] [--rate-hz 30] [--plant-silence-s 10]
    corral edit --run-dir DIR [--force] add-edge|remove-edge|set-weight|offset|pause|resume|reset|fault ...
    corral fault RUN-DIR kill|stop|cont|restart TARGET [--for S]   (TARGET: agent/3, plant, router, ...)
    corral agent|plant|record ... --swarm ID [ZENOH]   (the processes corral up starts)
              agent, record: [--plant-silence-s 10]

A child of ``corral up`` ends with it, however it ends (:mod:`corral.commands.lifeline`, set up in
:func:`main`); an agent, recorder, dashboard or Foxglove bridge started by hand leaves with
the plant instead: at its end of run, or after ``--plant-silence-s`` without it
(:mod:`corral.plant_presence`).

ZENOH, the flags of every process on the swarm's Zenoh network (:mod:`corral.net.session`):
``--connect EP`` (repeatable; ``--router EP`` is the same), ``--listen EP`` (repeatable),
``--mode peer|client``, ``--zenoh-config FILE``; secure mode (docs/security.md):
``--credentials FILE`` (this process's user and password), ``--tls-ca FILE``.

Exit codes: 0 success (a graph without a spanning tree is a warning, not an error);
1 a failure while running (``corral up``: a process failed; ``corral edit``: the edit was
refused; any unexpected error, one line ``corral <cmd>: error: <Type>: <message>``, the
traceback with ``CORRAL_DEBUG=1``); 2 bad input: a flag or value that is not valid
(:mod:`corral.commands.args` checks every one), a scenario that does not load, a UAV id not in the
scenario, ``corral edit --run-dir DIR`` with no run in DIR or no supervisor answering;
130 interrupted (Ctrl-C). Bad input is one line on stderr naming the argument,
``corral sim: error: argument --duration: must be a finite number > 0, got 'nan'``, and
no usage text.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn, Optional

from corral.commands import args as valid
from corral.commands import link_flags, options
from corral.commands.args import BadInput
from corral.scenario import ScenarioError, load

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
DEBUG_ENV = "CORRAL_DEBUG"


class _Parser(argparse.ArgumentParser):
    """argparse whose every mistake is one line on stderr, ``corral sim: error: argument
    --duration: ...``, and exit 2 (no usage text: ``corral sim -h`` has it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _check(args: argparse.Namespace) -> int:
    from corral.commands.check import check, error_report
    from corral.delay_margin import link_delay_report

    try:
        load(args.scenario)
    except ScenarioError as exc:
        if args.json:
            print(json.dumps(error_report(str(exc))))
        raise BadInput("SCENARIO", str(exc)) from None
    scenario = options.load_scenario(args)
    report = check(scenario)
    if args.json:
        if args.link_delay_ms is not None:
            report["link_delay"] = link_delay_report(scenario, args.link_delay_ms)
        print(json.dumps(report))
        return 0
    print(f"scenario {report['scenario']}: {report['n_uav']} UAVs, {report['n_edge']} edges")
    if report["spanning_tree"]:
        print(f"  directed spanning tree: yes, root component {report['roots']}")
        omega = ", ".join(f"{k}: {v:.4g}" for k, v in report["omega"].items())
        print(f"  omega: {omega}")
        beta = ", ".join(f"{x:.4f}" for x in report["predicted_consensus_beta_m"])
        print(f"  predicted consensus beta: [{beta}] m")
        if report["rate_bound_per_s"] is not None:
            print(f"  rate bound min Re(lambda != 0): {report['rate_bound_per_s']:.4g} 1/s")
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
    if args.link_delay_ms is not None:
        margin = report["link_delay"] = link_delay_report(scenario, args.link_delay_ms)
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
        print(f"    {args.link_delay_ms:g} ms each way: {'inside' if inside else 'OUTSIDE'} the margin")
    return 0


def _sim(args: argparse.Namespace) -> int:
    from corral.commands.runner import run, write_summary

    scenario = options.load_scenario(args)
    summary = run(
        scenario,
        plant=args.plant,
        duration_s=args.duration,
        record=args.record,
        scenario_text=Path(args.scenario).read_text(),
        progress=not args.quiet,
    )
    if args.summary is not None:
        write_summary(summary, args.summary)
    if args.summary is None or str(args.summary) != "-":
        s = summary
        ttc = "never" if s.time_to_consensus_s is None else f"{s.time_to_consensus_s:.2f} s"
        margin = "unbounded" if s.min_margin_m is None else f"{s.min_margin_m:.4f} m"
        print(
            f"{s.scenario} on {s.plant}: {s.sim_time_s:.1f} s simulated in {s.wall_time_s:.2f} s "
            f"({s.real_time_factor:.1f}x real time); final spread {s.final_spread_m * 100:.3f} cm, "
            f"consensus at {ttc}, min margin {margin}, {s.violations} violations",
            file=sys.stderr,
        )
    return 0


def faults_sweep_spec(text: str):
    from corral.commands.faults_sweep import sweep_spec

    return sweep_spec(text)


def _faults(args: argparse.Namespace) -> int:
    from corral.commands import faults_realtime, faults_sweep

    scenario = options.load_scenario(args)
    if not args.sweep and not args.tolerance:
        raise BadInput("--sweep", "give at least one --sweep NAME=V1,V2,... or --tolerance")
    family = faults_realtime if args.realtime else faults_sweep
    wrong = [name for name, _ in args.sweep or [] if name not in family.PARAMETERS]
    if wrong:
        kind = "link faults (link-*) with --realtime" if args.realtime else "edge faults (edge-*) without --realtime"
        raise BadInput("--sweep", f"{wrong[0]}: sweeps {kind}")
    if args.realtime and args.plant != "mujoco":
        raise BadInput("--plant", "a realtime run flies the MuJoCo plant")
    try:
        family.levels_of(args.sweep or [])
    except ValueError as exc:
        raise BadInput("--sweep", str(exc)) from None
    return family.main(args, scenario)


def _plot(args: argparse.Namespace) -> int:
    from corral.commands.plot import plot

    try:
        paths = plot(args.recording, args.out)
    except (ScenarioError, OSError) as exc:
        at_out = isinstance(exc, OSError) and str(exc.filename or "").startswith(str(args.out))
        raise BadInput("--out" if at_out else "RECORDING.mcap", str(exc)) from None
    for path in paths:
        print(path)
    return 0


def _router(args: argparse.Namespace) -> int:
    from corral.commands.router import main as router_main

    def path(value: Optional[Path]) -> Optional[str]:
        return None if value is None else str(value)

    return router_main(
        listen=args.listen,
        swarm=args.swarm,
        users=path(args.users),
        acl=path(args.acl),
        tls_cert=path(args.tls_cert),
        tls_key=path(args.tls_key),
    )


def _certs(args: argparse.Namespace) -> int:
    from corral.commands.certs import make_certs

    for path in make_certs(args.out, args.host or (), days=args.days).values():
        print(path)
    return 0


def _credentials(args: argparse.Namespace) -> int:
    from corral.net.secure import write_secrets

    write_secrets(args.out, args.swarm, options.load_scenario(args).ids)
    print(args.out)
    return 0


def _compose(args: argparse.Namespace) -> int:
    from corral.commands.compose import main as compose_main

    scenario = options.load_scenario(args)
    swarm = args.swarm or valid.swarm_id_of(scenario.name, "compose")
    opts = {"swarm": swarm, "clock": args.clock, "duration_s": args.duration, "links": args.links}
    return compose_main(scenario, args.scenario, out=args.out, **opts)


def _agent(args: argparse.Namespace) -> int:
    from corral.agents.process import main

    scenario = options.load_scenario(args)
    if args.id not in scenario.ids:
        raise BadInput("--id", f"UAV {args.id} is not in {args.scenario} (its UAVs: {scenario.ids})")
    conf = options.zenoh_config_of(args, loop=True)
    return main(
        conf,
        str(args.scenario),
        uav_id=args.id,
        swarm=args.swarm,
        clock=args.clock,
        counts_out=args.counts_out,
        plant_silence_s=args.plant_silence_s,
    )


def _plant(args: argparse.Namespace) -> int:
    from corral.plant.process import main

    options.load_scenario(args)
    conf, out = options.zenoh_config_of(args, loop=True), args.summary_out
    return main(conf, str(args.scenario), swarm=args.swarm, clock=args.clock, duration_s=args.duration, summary_out=out)


def _record(args: argparse.Namespace) -> int:
    from corral.commands.recorder import main

    options.load_scenario(args)
    conf = options.zenoh_config_of(args, loop=False)
    return main(conf, str(args.scenario), swarm=args.swarm, out=str(args.out), plant_silence_s=args.plant_silence_s)


def _up(args: argparse.Namespace) -> int:
    import secrets  # (here: it loads OpenSSL, 4.5 MB that every agent, plant and tool would carry)

    from corral.commands.supervisor import main
    from corral.dashboard.exposure import exposure_warning

    scenario = options.load_scenario(args)
    if not args.headless and (warning := exposure_warning(args.dashboard_host, prog="corral up")) is not None:
        print(warning, file=sys.stderr, flush=True)
    swarm = args.swarm or valid.swarm_id_of(scenario.name, secrets.token_hex(3))  # one its children accept
    run = {"clock": args.clock, "duration_s": args.duration, "run_dir": args.run_dir, "summary": args.summary}
    run["restart"] = args.restart
    net = {"router": args.router, "swarm": swarm, "links": args.links, "record": args.record}
    if args.tls and not args.secure:
        raise BadInput("--tls", "needs --secure (TLS links carry the secure swarm's credentials)")
    if args.secure and args.router is not None:
        raise BadInput("--secure", "starts its own router (for a router of your own, see corral credentials)")
    net |= {"secure": args.secure, "tls": args.tls, "link_faults": _link_faults(args, scenario.ids)}
    if args.foxglove is not None and args.secure:
        raise BadInput("--foxglove", "is not built for --secure (the Foxglove bridge has no user in its ACL)")
    run["foxglove_port"] = args.foxglove
    dashboard = {
        "headless": args.headless,
        "dashboard_host": args.dashboard_host,
        "dashboard_port": args.dashboard_port,
    }
    changed = _has_edge_flags(args) or args.seed is not None  # then the processes fly the run dir's copy
    return main(args.scenario, **run, **net, **dashboard, scenario=scenario if changed else None)


def _has_edge_flags(args: argparse.Namespace) -> bool:
    from corral.commands.fault_flags import FLAGS

    return any(getattr(args, options.dest(f)) for f in FLAGS)


def _link_faults(args: argparse.Namespace, uav_ids: list[int]) -> dict:
    """``corral up``'s ``--link-*`` flags: faulted target -> its link's settings."""
    from corral.commands.link_flags import UP_FLAGS, settings_of

    faults = settings_of(args, uav_ids, headless=args.headless, record=args.record is not None)
    if faults and args.secure:
        flag = next(f for f in UP_FLAGS if getattr(args, options.dest(f)))
        raise BadInput(flag, "link faults are not built for --secure (the proxies have no user in its ACL)")
    return faults


def _proxy(args: argparse.Namespace) -> int:
    from corral.commands.proxy import main as proxy_main
    from corral.link_faults import LinkSettings

    if (args.swarm is None) != (args.target is None):
        raise BadInput("--target" if args.swarm is not None else "--swarm", "--swarm and --target go together")
    settings = LinkSettings(args.delay_ms, args.jitter_ms, args.loss, tuple(args.stall or ()))
    return proxy_main(
        listen=args.listen,
        upstream=args.upstream,
        settings=settings,
        swarm=args.swarm,
        target=args.target or "",
        seed=args.seed,
        counts_out=args.counts_out,
    )


def _link(args: argparse.Namespace) -> int:
    from corral.commands.link import main as link_main

    return link_main(args)


def _export(args: argparse.Namespace) -> int:
    from corral.commands.export import export

    if args.foxglove.resolve() == args.recording.resolve():
        raise BadInput("--foxglove", f"is the recording itself: {str(args.foxglove)!r}")
    try:
        result = export(args.recording, args.foxglove)
    except ScenarioError as exc:
        raise BadInput("RUN.mcap", str(exc)) from None
    rejected = f"; left out as invalid: {result.rejected}" if result.rejected else ""
    print(
        f"{args.foxglove}: {result.messages} messages on {len(result.by_topic)} channels "
        f"from {args.recording} in {result.wall_s:.2f} s{rejected}",
        file=sys.stderr,
    )
    return 0


def _foxglove(args: argparse.Namespace) -> int:
    from corral.commands.foxglove_live import main

    options.load_scenario(args)
    conf, a = options.zenoh_config_of(args, loop=False), args
    serve = {"host": a.host, "port": a.port, "rate_hz": a.rate_hz}
    return main(conf, str(a.scenario), swarm=a.swarm, **serve, plant_silence_s=a.plant_silence_s)


def _dashboard(args: argparse.Namespace) -> int:
    from corral.dashboard.process import main

    options.load_scenario(args)
    conf, a = options.zenoh_config_of(args, loop=False), args
    view = {"host": a.host, "port": a.port, "clock": a.clock, "draw_hz": a.draw_hz}
    return main(conf, str(a.scenario), swarm=a.swarm, **view, plant_silence_s=a.plant_silence_s)


def _edit(args: argparse.Namespace) -> int:
    from corral.commands.edit import main as edit_main

    return edit_main(args)


def _fault(args: argparse.Namespace) -> int:
    from corral.commands.fault import main as fault_main

    return fault_main(args)


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="corral", description="Distributed consensus of a quadrotor swarm in a box.")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="analyse a scenario's graph and predict its consensus point")
    options.add_scenario(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--link-delay-ms",
        type=link_flags.delay_ms,
        default=None,
        metavar="MS",
        help="the position loop's delay margin, and whether MS each way on every link is inside it",
    )
    options.add_edge_faults(p)
    p.set_defaults(func=_check)

    p = sub.add_parser("sim", help="fly a scenario in one process (lockstep)")
    options.add_scenario(p)
    options.add_plant(p)
    options.add_duration(p)
    options.add_summary(p)
    p.add_argument(
        "--record", type=valid.output_file, default=None, metavar="PATH.mcap", help="record every message to MCAP"
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    options.add_edge_faults(p)
    p.set_defaults(func=_sim)

    p = sub.add_parser(
        "faults", help="sweep edge-fault levels in lockstep (or link faults in realtime) and hold them to the theory"
    )
    options.add_scenario(p)
    p.add_argument(
        "--sweep",
        action="append",
        type=faults_sweep_spec,
        metavar="NAME=V1,V2,...",
        help="edge-delay-ms, edge-jitter-ms or edge-loss on every edge; with --realtime link-delay-ms, "
        "link-jitter-ms or link-loss on every agent's link (repeatable: every combination)",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="fly each level as a realtime corral up (headless) with link faults, against corral check's margins",
    )
    options.add_plant(p)
    options.add_duration(p, help="simulated s per level")
    p.add_argument("--tolerance", action="store_true", help="bisect the largest delay that still passes")
    p.add_argument("--plot", type=valid.output_file, default=None, metavar="PATH.png", help="the sweep's figure")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    options.add_edge_faults(p)
    p.set_defaults(func=_faults)

    p = sub.add_parser("plot", help="draw the paper's figures from a recording")
    p.add_argument("recording", type=valid.mcap_file, metavar="RECORDING.mcap")
    p.add_argument(
        "--out",
        type=valid.output_dir,
        default=Path("plots"),
        metavar="DIR",
        help="folder for the PNG files (default: plots)",
    )
    p.set_defaults(func=_plot)

    from corral.net.session import DEFAULT_ENDPOINT

    p = sub.add_parser("router", help="run a Zenoh router for the other corral processes")
    p.add_argument(
        "--listen",
        default=DEFAULT_ENDPOINT,
        type=valid.listen_endpoint,
        metavar="ENDPOINT",
        help=f"default {DEFAULT_ENDPOINT}",
    )
    p.add_argument(
        "--swarm", default=None, type=valid.swarm_id, help="hold the liveliness token alive/router/0 of this swarm"
    )
    s = p.add_argument_group("secure mode (docs/security.md)")
    s.add_argument(
        "--users",
        default=None,
        type=valid.existing_file,
        metavar="FILE",
        help="user:password lines; every link must log in",
    )
    s.add_argument("--acl", default=None, type=valid.existing_file, metavar="FILE", help="access_control JSON")
    s.add_argument(
        "--tls-cert", default=None, type=valid.existing_file, metavar="FILE", help="certificate, tls/ listen"
    )
    s.add_argument("--tls-key", default=None, type=valid.existing_file, metavar="FILE", help="its private key")
    p.set_defaults(func=_router)

    p = sub.add_parser("certs", help="make a CA and a router certificate for tls/ links")
    p.add_argument("--out", type=valid.output_dir, required=True, metavar="DIR")
    p.add_argument(
        "--host",
        action="append",
        type=valid.host,
        metavar="HOST",
        help="an address the clients reach the router at (repeatable; localhost and 127.0.0.1 always)",
    )
    p.add_argument("--days", type=valid.positive_number, default=30.0, metavar="D", help="validity (default 30)")
    p.set_defaults(func=_certs)

    p = sub.add_parser("credentials", help="credentials, router users and ACL of a secure swarm started by hand")
    options.add_scenario(p)
    p.add_argument("--swarm", required=True, type=valid.swarm_id)
    p.add_argument("--out", type=valid.output_dir, required=True, metavar="DIR")
    p.set_defaults(func=_credentials)

    p = sub.add_parser("compose", help="write a docker-compose file of a scenario's swarm, one container per process")
    options.add_scenario(p)
    p.add_argument("--out", type=valid.output_file, default=None, metavar="FILE", help="default: stdout")
    p.add_argument("--swarm", default=None, type=valid.swarm_id, help="swarm id (default: scenario name + -compose)")
    options.add_clock(p, "realtime")
    options.add_duration(p, help="the plant's (default: the scenario's)")
    p.add_argument(
        "--links", choices=("auto", "peer", "routed"), default="auto", help="as corral up's (auto: peers up to 16 UAVs)"
    )
    p.set_defaults(func=_compose)

    p = sub.add_parser("agent", help="run UAV I's controller as a process (started by corral up)")
    options.add_scenario(p)
    p.add_argument("--id", type=valid.uav_id, required=True, metavar="I")
    options.add_swarm_flags(p)
    options.add_clock(p)
    p.add_argument(
        "--counts-out", default=None, type=valid.output_file, metavar="PATH", help="write message counts here at exit"
    )
    options.add_plant_silence(p)
    p.set_defaults(func=_agent)

    p = sub.add_parser("plant", help="run the MuJoCo plant as a process (started by corral up)")
    options.add_scenario(p)
    options.add_swarm_flags(p)
    options.add_clock(p)
    options.add_duration(p, help=None)
    p.add_argument(
        "--summary-out",
        default=None,
        type=valid.output_file,
        metavar="PATH",
        help="write the plant's summary here at the end",
    )
    p.set_defaults(func=_plant)

    p = sub.add_parser("record", help="record every message of a swarm to MCAP")
    options.add_scenario(p)
    options.add_swarm_flags(p)
    p.add_argument("--out", type=valid.output_file, required=True, metavar="FILE.mcap")
    options.add_plant_silence(p)
    p.set_defaults(func=_record)

    p = sub.add_parser("up", help="start the whole swarm as processes: router, plant, agents, recorder")
    options.add_scenario(p)
    options.add_edge_faults(p)
    p.add_argument("--headless", action="store_true", help="no dashboard")
    options.add_duration(p)
    options.add_clock(p)
    options.add_summary(p)
    p.add_argument("--record", type=valid.output_file, default=None, metavar="PATH.mcap")
    p.add_argument(
        "--run-dir",
        type=valid.output_dir,
        default=None,
        metavar="DIR",
        help="run.json, logs and counts (default runs/up-<time>)",
    )
    p.add_argument(
        "--router",
        default=None,
        type=valid.endpoint,
        metavar="ENDPOINT",
        help="use this running router instead of starting one",
    )
    p.add_argument(
        "--swarm", default=None, type=valid.swarm_id, help="swarm id (default: scenario name + random suffix)"
    )
    options.add_bind(p, options.DASHBOARD_PORT, server="dashboard")
    p.add_argument(
        "--links",
        choices=("auto", "peer", "routed"),
        default="auto",
        help="plant and agents link directly as Zenoh peers, or all through the router (auto: peers up to 16 UAVs)",
    )
    p.add_argument(
        "--restart",
        choices=("on-failure", "never"),
        default="on-failure",
        help="start a child that dies again, after 0.5 s doubling to 8 s, at most 5 times (never the plant); "
        "default on-failure",
    )
    p.add_argument(
        "--secure",
        action="store_true",
        help="user/password on every link, an ACL from the scenario, every process a client of the router "
        "(credentials per run in DIR/credentials; docs/security.md)",
    )
    p.add_argument(
        "--tls", action="store_true", help="with --secure: tls/ links on loopback (a CA and certificate in DIR/certs)"
    )

    options.add_link_faults(p)
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=options.FOXGLOVE_PORT,
        default=None,
        type=valid.port,
        metavar="PORT",
        help="also stream the swarm to the Foxglove app over its WebSocket protocol, on 127.0.0.1:PORT "
        f"(default {options.FOXGLOVE_PORT}; the next free one if busy)",
    )
    p.set_defaults(func=_up)

    p = sub.add_parser("dashboard", help="serve the browser dashboard of a running swarm (started by corral up)")
    options.add_scenario(p)
    options.add_swarm_flags(p)
    options.add_bind(p, options.DASHBOARD_PORT)
    options.add_clock(p, "unknown", choices=(*options.CLOCKS, "unknown"), help="the run's clock, for display")
    p.add_argument(
        "--draw-hz",
        type=valid.positive_number,
        default=30.0,
        metavar="HZ",
        help="scene updates per second of wall time (default 30)",
    )
    options.add_plant_silence(p)
    p.set_defaults(func=_dashboard)

    p = sub.add_parser("foxglove", help="stream a running swarm to the Foxglove app (corral up --foxglove starts it)")
    options.add_scenario(p)
    options.add_swarm_flags(p)
    options.add_bind(p, options.FOXGLOVE_PORT)
    p.add_argument(
        "--rate-hz",
        type=valid.positive_number,
        default=30.0,
        metavar="HZ",
        help="plant/states queries per second of wall time (default 30)",
    )
    options.add_plant_silence(p)
    p.set_defaults(func=_foxglove)

    p = sub.add_parser("export", help="write a recording as Foxglove reads it (well-known encodings, named fields)")
    p.add_argument("recording", type=valid.mcap_file, metavar="RUN.mcap")
    p.add_argument(
        "--foxglove", type=valid.output_file, required=True, metavar="OUT.mcap", help="the MCAP file to write"
    )
    p.set_defaults(func=_export)

    p = sub.add_parser("proxy", help="a link-fault proxy in front of a router (corral up --link-* starts them)")
    p.add_argument(
        "--listen", default="tcp/127.0.0.1:0", type=link_flags.tcp_listen_endpoint, metavar="ENDPOINT", help="tcp/H:P"
    )
    p.add_argument("--upstream", required=True, type=link_flags.tcp_endpoint, metavar="ENDPOINT", help="the router")
    p.add_argument("--swarm", default=None, type=valid.swarm_id, help="with --target: live control and the run's clock")
    p.add_argument("--target", default=None, type=link_flags.target, metavar="TARGET", help="agent/<id>, plant, ...")
    p.add_argument("--delay-ms", type=link_flags.delay_ms, default=0.0, metavar="MS", help="each way (default 0)")
    p.add_argument("--jitter-ms", type=link_flags.delay_ms, default=0.0, metavar="MS", help="uniform +-MS (default 0)")
    p.add_argument("--loss", type=link_flags.loss, default=0.0, metavar="P", help="per chunk, as TCP retransmissions")
    p.add_argument(
        "--stall", action="append", type=link_flags.stall, metavar="AT:FOR", help="nothing passes for FOR s from AT s"
    )
    p.add_argument("--seed", type=link_flags.seed, default=None, metavar="N", help="the jitter's and losses' draws")
    p.add_argument("--counts-out", default=None, type=valid.output_file, metavar="PATH", help="counts at exit, JSON")
    p.set_defaults(func=_proxy)

    p = sub.add_parser("link", help="change a running link-fault proxy's settings, or show them")
    p.add_argument("run_dir", type=valid.existing_dir, metavar="RUN-DIR", help="the run dir of corral up")
    p.add_argument("target", type=link_flags.target, metavar="TARGET", help="agent/<id>, plant, recorder, dashboard")
    p.add_argument("--delay-ms", type=link_flags.delay_ms, default=None, metavar="MS", help="latency each way")
    p.add_argument("--jitter-ms", type=link_flags.delay_ms, default=None, metavar="MS", help="uniform +-MS")
    p.add_argument("--loss", type=link_flags.loss, default=None, metavar="P", help="per chunk (<= 0.5)")
    p.add_argument("--stall-s", type=link_flags.stall_s, default=None, metavar="S", help="stall for S s from now")
    p.add_argument("--clear", action="store_true", help="first back to a clean link (scheduled stalls too)")
    p.add_argument("--json", action="store_true", help="print the proxy's reply as JSON")
    p.set_defaults(func=_link)

    p = sub.add_parser("edit", help="send a configuration edit to a running swarm")
    p.add_argument("--run-dir", type=valid.existing_dir, required=True, metavar="DIR", help="the run dir of corral up")
    p.add_argument("--force", action="store_true", help="apply even if the graph loses its spanning tree")
    what = p.add_subparsers(dest="edit", required=True, metavar="EDIT")
    e = what.add_parser("add-edge", help="FROM TO [--weight W]: TO starts hearing FROM")
    e.add_argument("from_id", type=valid.uav_id, metavar="FROM")
    e.add_argument("to_id", type=valid.uav_id, metavar="TO")
    e.add_argument("--weight", type=valid.positive_number, default=1.0)
    e = what.add_parser("remove-edge", help="FROM TO")
    e.add_argument("from_id", type=valid.uav_id, metavar="FROM")
    e.add_argument("to_id", type=valid.uav_id, metavar="TO")
    e = what.add_parser("set-weight", help="FROM TO W")
    e.add_argument("from_id", type=valid.uav_id, metavar="FROM")
    e.add_argument("to_id", type=valid.uav_id, metavar="TO")
    e.add_argument("weight", type=valid.positive_number, metavar="W")
    e = what.add_parser("offset", help="ID (--constant X Y Z | --circle RADIUS RATE PHASE | --none)")
    e.add_argument("uav_id", type=valid.uav_id, metavar="ID")
    g = e.add_mutually_exclusive_group(required=True)
    g.add_argument("--constant", type=valid.finite_number, nargs=3, metavar=("X", "Y", "Z"))
    g.add_argument("--circle", type=valid.finite_number, nargs=3, metavar=("RADIUS", "RATE", "PHASE"))
    g.add_argument("--none", action="store_true")
    e.add_argument(
        "--transition", type=valid.positive_number, default=2.0, metavar="S", help="blend time (default 2 s)"
    )
    what.add_parser("pause", help="hold the lockstep clock")
    what.add_parser("resume", help="let the lockstep clock go again")
    e = what.add_parser("reset", help="back to the scenario file's graph and offsets")
    e.add_argument(
        "--transition",
        type=valid.positive_number,
        default=2.0,
        metavar="S",
        help="blend time of the offsets (default 2 s)",
    )
    e = what.add_parser(
        "fault", help="replace the edge faults in force: --edge-delay-ms [J-I=]MS ... (as corral up), or --clear"
    )
    options.add_edge_faults(e, with_seed=False)
    e.add_argument("--clear", action="store_true", help="remove every edge fault")
    p.set_defaults(func=_edit)

    p = sub.add_parser("fault", help="inject a process fault into a running swarm (kill, stop, cont, restart)")
    p.add_argument("run_dir", type=valid.existing_dir, metavar="RUN-DIR", help="the run dir of corral up")
    p.add_argument(
        "action", choices=("kill", "stop", "cont", "restart"), metavar="ACTION", help="kill|stop|cont|restart"
    )
    p.add_argument(
        "target",
        type=valid.process_target,
        metavar="TARGET",
        help="agent/<i> (or agent-<i>), plant, router, recorder or dashboard",
    )
    p.add_argument(
        "--for",
        dest="for_s",
        type=valid.positive_number,
        default=None,
        metavar="S",
        help="stop only: the supervisor continues the process after S seconds (needed to stop the router)",
    )
    p.set_defaults(func=_fault)
    return top


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command of ``argv``; its exit code (the module docstring lists them). The last
    resort: an unexpected exception is one line (its traceback with ``CORRAL_DEBUG=1``)."""
    args = parser().parse_args(argv)
    prog = f"corral {args.command}"
    from corral.commands import lifeline

    if lifeline.hold(prog) and hasattr(args, "plant_silence_s"):
        args.plant_silence_s = None  # a child of corral up leaves with its supervisor, not its plant
    try:
        return args.func(args)
    except BadInput as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
            raise
        print(f"{prog}: error: {_one_line(exc)} (set {DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())

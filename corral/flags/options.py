"""The flags that several subcommands share, each declared once here (each subcommand's
module adds its own in ``add_arguments``; :mod:`corral.commands.cli` lists the modules).

- ``SCENARIO`` and the scenario it loads, with the ``--edge-*`` flags' faults
  (:func:`add_scenario`, :func:`load_scenario`);
- ``--duration``, ``--clock``, ``--summary``, ``--plant``;
- a server's address, ``--host`` / ``--port`` (``corral up``: ``--dashboard-host`` /
  ``--dashboard-port``), and the default ports :data:`DASHBOARD_PORT` and :data:`FOXGLOVE_PORT`;
- ``--swarm`` and ZENOH, the flags of a process on the swarm's network
  (:mod:`corral.net.session`), and the ``zenoh.Config`` they make (:func:`zenoh_config_of`);
- the dashboard's token, ``--token`` / ``--no-token`` (``corral up``: ``--dashboard-token`` /
  ``--no-dashboard-token``) or ``CORRAL_DASHBOARD_TOKEN``, and the token they make
  (:func:`dashboard_token_of`);
- ``--plant-silence-s``;
- the edge-fault flags (:mod:`corral.flags.edge_faults`) and ``corral up``'s link-fault
  flags (:mod:`corral.flags.link_faults`);
- :func:`dest`, the attribute of a flag on the parsed namespace.

What a value may be is :mod:`corral.flags.args`'s (argparse ``type=`` callables).
Imports stay lazy: ``corral agent`` loads no more than it did (tests/test_runtime.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Optional

from corral.flags import args as valid
from corral.flags import edge_faults, link_faults
from corral.flags.args import BadInput
from corral.plant.plants import PLANTS

if TYPE_CHECKING:
    import zenoh

    from corral.scenario import Scenario

BIND_HOST = "127.0.0.1"  # a server binds loopback unless told otherwise (docs/security.md)
DASHBOARD_PORT = 8080
FOXGLOVE_PORT = 8765  # Foxglove's usual WebSocket port
CLOCKS = ("lockstep", "realtime")

DURATION_HELP = "simulated seconds (default: the scenario's)"


def add_scenario(parser: argparse.ArgumentParser) -> None:
    """The positional ``SCENARIO`` (loaded by :func:`load_scenario`)."""
    parser.add_argument(
        "scenario", type=Path, metavar="SCENARIO", help="the scenario, a TOML file (topologies/README.md)"
    )


def resilience_warnings(scenario: Scenario) -> list[str]:
    """What ``corral sim`` and ``corral up`` warn of before they fly, as ``corral check``
    does: a graph without a directed spanning tree (no consensus can come); a
    ``[resilience] f`` >= 1 the graph is not shown to tolerate (naming the two sets
    at fault, :func:`corral.theory.robustness.warnings_of`), and ``[[adversary]]`` liars the
    supervisor would refuse as a live lie (:func:`corral.config.untolerated_liars`: any
    under f = 0, whom the paper's law does not trim; more than f, or heard too often)."""
    from corral import graph as g
    from corral.config import initial_config, untolerated_liars
    from corral.theory import robustness as rb
    from corral.theory.prediction import scenario_graph, why_no_consensus

    f, liars = scenario.resilience.f, tuple(scenario.adversary)
    out, tolerance = [], None
    if (why := why_no_consensus(scenario_graph(scenario))) is not None:
        out.append(f"{why}: consensus is impossible")
    if f >= 1:
        graph = g.Graph.of(scenario.ids, [(e.from_, e.to, e.weight) for e in scenario.edge])
        tolerance = rb.tolerance(graph, f)  # (once: the liars' check below takes it)
        out += rb.warnings_of(graph, tolerance)
    why = untolerated_liars(scenario, initial_config(scenario).edges, liars, tolerance)
    if why is not None and not (f >= 1 and out and why.startswith("the graph is")):  # (said above already)
        ids = ", ".join(str(i) for i in sorted(a.id for a in liars))
        steer = "steer the swarm" if f == 0 else "are not tolerated"
        out.append(f"the liars (UAV {ids}) {steer}: {why}")
    return out


def load_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario of ``args``, with the faults of its ``--edge-*`` flags if it has them;
    one that does not load is bad input naming the file and every problem's field, one a
    line (:class:`corral.scenario.ScenarioError`)."""
    from corral.scenario import ScenarioError, load, with_faults

    try:
        scenario = load(args.scenario)
    except ScenarioError as exc:
        raise BadInput("SCENARIO", str(exc)) from None
    from corral.laws.load import problem

    if (why := problem(scenario)) is not None:  # (a law that cannot fly: before anything starts)
        raise BadInput("SCENARIO", str(ScenarioError(str(args.scenario), "$.control.law", why)))
    if not hasattr(args, "edge_delay_ms"):
        return scenario
    faults = edge_faults.faults_of(args, {(e.from_, e.to) for e in scenario.edge})
    return scenario if not faults and args.seed is None else with_faults(scenario, faults, args.seed)


def add_duration(parser: argparse.ArgumentParser, help: Optional[str] = DURATION_HELP) -> None:
    """``--duration S``: a run's length (default None: the scenario's)."""
    parser.add_argument("--duration", type=valid.positive_number, default=None, metavar="S", help=help)


def add_clock(
    parser: argparse.ArgumentParser,
    default: str = "lockstep",
    *,
    choices: tuple[str, ...] = CLOCKS,
    help: Optional[str] = None,
) -> None:
    """``--clock lockstep|realtime``."""
    if help is None:
        help = (
            f"lockstep: every tick waits for every message (reproducible); realtime: the wall clock (default {default})"
        )
    parser.add_argument("--clock", choices=choices, default=default, help=help)


def add_summary(parser: argparse.ArgumentParser) -> None:
    """``--summary PATH``: where the run's summary JSON goes ('-': stdout)."""
    parser.add_argument(
        "--summary",
        type=valid.summary_file,
        default=None,
        metavar="PATH",
        help="write the summary JSON here ('-': stdout)",
    )


def add_plant(parser: argparse.ArgumentParser) -> None:
    """``--plant mujoco|ideal``: the plant of a run in this process."""
    parser.add_argument(
        "--plant", choices=PLANTS, default="mujoco", help="MuJoCo physics, or the paper's model (1) (default mujoco)"
    )


def add_bind(parser: argparse.ArgumentParser, port: int, *, server: Optional[str] = None) -> None:
    """``--host HOST`` and ``--port PORT`` of a server, ``port`` the default (the next free
    one if busy); ``server`` names it in the flags: ``--dashboard-host``, ``--dashboard-port``."""
    prefix = f"--{server}-" if server else "--"
    parser.add_argument(
        f"{prefix}host",
        default=BIND_HOST,
        type=valid.host,
        metavar="HOST",
        help=f"address {f'the {server} binds' if server else 'to bind'} (default {BIND_HOST})",
    )
    parser.add_argument(
        f"{prefix}port",
        type=valid.port,
        default=port,
        metavar="PORT",
        help=f"{f'{server} port' if server else 'port'} (default {port}; the next free one if busy)",
    )


def add_swarm_flags(parser: argparse.ArgumentParser) -> None:
    """``--swarm`` (required) and ZENOH, the flags of a process on the swarm's network."""
    parser.add_argument("--swarm", required=True, type=valid.swarm_id, help="swarm id: the key prefix corral/<swarm>/")
    add_zenoh_flags(parser)


def add_zenoh_flags(parser: argparse.ArgumentParser) -> None:
    """ZENOH (:mod:`corral.net.session`): ``--connect EP`` (repeatable; ``--router EP`` is the
    same), ``--listen EP`` (repeatable), ``--mode peer|client``, ``--lease-ms MS``, ``--zenoh-config FILE``; secure
    mode (docs/security.md): ``--credentials FILE``, ``--tls-ca FILE``."""
    from corral.net.session import DEFAULT_ENDPOINT

    z = parser.add_argument_group("Zenoh")
    z.add_argument(
        "--connect",
        "--router",
        dest="connect",
        action="append",
        type=valid.endpoint,
        metavar="ENDPOINT",
        help=f"endpoint to connect to, the router first (repeatable; default {DEFAULT_ENDPOINT})",
    )
    z.add_argument(
        "--listen",
        action="append",
        type=valid.listen_endpoint,
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/192.168.1.5:0 to be reachable from other machines "
        "(repeatable; default: a peer listens on an ephemeral port of the router's host)",
    )
    z.add_argument(
        "--mode",
        choices=("peer", "client"),
        default=None,
        help="Zenoh mode (default: peer for the plant and agents, client for the other tools)",
    )
    z.add_argument(
        "--lease-ms",
        default=None,
        type=valid.lease_ms,
        metavar="MS",
        help="the link lease: a link silent this long is dropped (default 1000; over a slow link, at least "
        "4 times its one-way delay: corral up sets it on a target with --link-delay-ms)",
    )
    z.add_argument(
        "--zenoh-config",
        default=None,
        type=valid.existing_file,
        metavar="FILE",
        help="a Zenoh JSON5 config file to start from (the flags above override its fields)",
    )
    z.add_argument(
        "--credentials",
        default=None,
        type=valid.credential_file,
        metavar="FILE",
        help='secure mode: this process\'s credential file {"user": ..., "password": ...} (default mode: client)',
    )
    z.add_argument(
        "--tls-ca",
        default=None,
        type=valid.existing_file,
        metavar="FILE",
        help="with --credentials: the CA certificate (PEM) that signed the router's, for tls/ endpoints (corral certs)",
    )


Login = tuple[str, str | int]  # (role, id): the process's user in secure mode's ACL, corral.acl.user_name


def zenoh_config_of(args: argparse.Namespace, *, loop: bool, login: Optional[Login]) -> zenoh.Config:
    """The ``zenoh.Config`` of a process's Zenoh flags; ``loop``: a process of the control
    loop (a peer unless ``--mode client``, on the two-thread runtime); else a client.
    ``login``: the user this process is in secure mode's ACL (None: it has none), which its
    ``--credentials`` must be (:func:`check_login`)."""
    from corral.net.session import DEFAULT_ENDPOINT, ZenohOptions, use_loop_runtime, zenoh_config

    check_login(args, login)
    if loop:
        use_loop_runtime()
    connect = tuple(args.connect) if args.connect else () if args.zenoh_config else (DEFAULT_ENDPOINT,)
    secure = {
        "credentials": None if args.credentials is None else str(args.credentials),
        "tls_ca": None if args.tls_ca is None else str(args.tls_ca),
    }
    options = ZenohOptions(
        connect=connect,
        listen=tuple(args.listen or ()),
        mode=args.mode,
        config_file=args.zenoh_config,
        lease_ms=getattr(args, "lease_ms", None),
        **secure,
    )
    return zenoh_config(options, default_mode="peer" if loop else "client")


def check_login(args: argparse.Namespace, login: Optional[Login]) -> None:
    """Secure mode's flags, before any session: ``--tls-ca`` only with ``--credentials``
    (corral's tls/ links are secure mode's: the router asks every process for its login, and
    a session without one would be refused, in peer mode silently); and the credentials'
    user is this process's own (the router would let another's in, and its ACL would then
    drop everything this process says, silently: agent 2 with agent 1's file hung)."""
    from corral.acl import user_name

    if args.tls_ca is not None and args.credentials is None:
        raise BadInput(
            "--tls-ca",
            "needs --credentials FILE too: tls/ links are secure mode's, whose router asks every process "
            "for its login (corral credentials writes them; docs/security.md)",
        )
    if args.credentials is None:
        return
    prog = f"corral {args.command}"
    if login is None:
        raise BadInput("--credentials", f"{prog} has no user in secure mode's access-control list (docs/security.md)")
    role, ident = login
    user, expected = valid.credential_user(args.credentials), user_name(role, ident)
    if user != expected:
        whose = f"{prog} --id {ident}" if role == "agent" else prog
        raise BadInput(
            "--credentials",
            f"{str(args.credentials)!r} is the login of {user}, and {whose} logs in as {expected} "
            f"(its file: credentials/{expected}.json)",
        )


def _token_flags(server: Optional[str]) -> tuple[str, str]:
    return (f"--{server}-token", f"--no-{server}-token") if server else ("--token", "--no-token")


def add_dashboard_token(parser: argparse.ArgumentParser, *, server: Optional[str] = None) -> None:
    """``--token TOKEN`` and ``--no-token`` of the dashboard's page (``server="dashboard"``:
    ``--dashboard-token``, ``--no-dashboard-token``), one or the other; neither: the
    environment's ``CORRAL_DASHBOARD_TOKEN``, else a new one (:func:`dashboard_token_of`)."""
    flag, no_flag = _token_flags(server)
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        flag,
        type=valid.dashboard_token,
        default=None,
        metavar="TOKEN",
        help="the token the dashboard's page asks for (default: $CORRAL_DASHBOARD_TOKEN, else a new random one, "
        "printed in the page's URL); ps shows a command line to every user, the environment it does not",
    )
    group.add_argument(
        no_flag,
        action="store_true",
        help="no token: any user of this machine can open the page and edit the swarm (loopback only)",
    )


def dashboard_token_of(
    args: argparse.Namespace, host: str, *, prog: str, server: Optional[str] = None
) -> Optional[str]:
    """The token of a dashboard bound to ``host``, from the flags of
    :func:`add_dashboard_token`, the environment, or new; None for ``--no-token``, which
    only a loopback dashboard may take (a :class:`BadInput` otherwise) and which prints its
    warning on stderr."""
    import os
    import sys

    from corral.dashboard.exposure import is_loopback, no_token_warning
    from corral.dashboard.page_token import TOKEN_ENV, new_token, token_problem

    flag, no_flag = _token_flags(server)
    if getattr(args, valid.dest(no_flag)):
        if not is_loopback(host):
            raise BadInput(no_flag, f"only on loopback: the dashboard binds {host} (anyone who reaches it would edit)")
        print(no_token_warning(no_flag, prog=prog), file=sys.stderr, flush=True)
        return None
    if (given := getattr(args, valid.dest(flag))) is not None:
        return given
    if from_env := os.environ.get(TOKEN_ENV):
        if (why := token_problem(from_env)) is not None:
            raise BadInput(TOKEN_ENV, why)
        return from_env
    return new_token()


def add_plant_silence(parser: argparse.ArgumentParser) -> None:
    """``--plant-silence-s``: a process started by hand leaves at the plant's end of run, or
    after this long without a plant (:mod:`corral.plant_presence`); a child of corral up
    leaves with its supervisor instead (:mod:`corral.up.lifeline`)."""
    from corral.plant_presence import DEFAULT_SILENCE_S, FIRST_CONTACT_S

    parser.add_argument(
        "--plant-silence-s",
        type=valid.positive_number,
        default=DEFAULT_SILENCE_S,
        metavar="S",
        help=f"started by hand: leave after S s without the plant (default {DEFAULT_SILENCE_S:g}; at least "
        f"{FIRST_CONTACT_S:g} s before it is first heard), and at its end of run at once",
    )


def add_edge_faults(parser: argparse.ArgumentParser, *, with_seed: bool = True) -> None:
    """The ``--edge-*`` flags (and ``--seed``): :func:`corral.flags.edge_faults.add`."""
    edge_faults.add(parser, with_seed=with_seed)


def add_link_faults(parser: argparse.ArgumentParser) -> None:
    """``corral up``'s ``--link-*`` flags: :func:`corral.flags.link_faults.add_up_flags`."""
    link_faults.add_up_flags(parser)

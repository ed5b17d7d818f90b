"""The ``corral`` command line's shell: the parser, the table of subcommands, the exit codes.

Each subcommand is a module, :data:`COMMANDS` says which: its ``add_arguments(parser)``
declares its arguments (the shared ones from :mod:`corral.flags.options`) and its
``run(args)`` runs it and renders its output, returning the exit code. Only the module of
the subcommand being parsed is imported (``corral --help`` imports none).

    corral new N [--graph ring|ring-chords|complete|random|circulant] [--offset circle|constant|none] [--out F]
    corral check SCENARIO [--json] [--link-delay-ms MS] [--no-shift] [--edge-* ...]
    corral sim SCENARIO [--plant mujoco|ideal] [--duration S] [--summary PATH] [--record PATH.mcap]
    corral faults SCENARIO --sweep edge-delay-ms=0,50,200 [--sweep edge-loss=0,0.2] [--plant ideal|mujoco]
              [--duration S] [--tolerance] [--plot PATH.png] [--json] [--edge-* ...] [--seed N]
    corral plot RECORDING.mcap [--out DIR]
    corral export RUN.mcap --foxglove OUT.mcap | --ros2 OUT
    corral router [--listen tcp/127.0.0.1:7447] [--connect EP ...] [--id N] [--swarm ID]
              [--users FILE --acl FILE] [--tls-cert F --tls-key F]
    corral up SCENARIO [--headless] [--duration S] [--clock lockstep|realtime] [--summary PATH]
              [--record PATH] [--run-dir DIR] [--router ENDPOINT]
              [--dashboard-host 127.0.0.1] [--dashboard-port 8080] [--dashboard-token T | --no-dashboard-token]
              [--secure [--tls]] [--ros2 [DOMAIN] [--ros2-rmw zenoh|dds] [--ros2-edits]]
              [--link-delay-ms|--link-jitter-ms|--link-loss|--link-stall TARGET=V ...]
    corral compose SCENARIO [--out FILE] [--swarm ID] [--clock realtime|lockstep] [--duration S] [--links ...]
    corral link RUN-DIR TARGET [--delay-ms MS] [--jitter-ms MS] [--loss P] [--stall-s S] [--clear] [--json]
    corral proxy --upstream EP [--listen EP] [--swarm ID --target T] [--delay-ms MS] ...   (started by up)
    corral certs --out DIR [--host H ...]
    corral credentials SCENARIO --swarm ID --out DIR [--ros2 D [--ros2-edits]]
    corral dashboard SCENARIO --swarm ID [ZENOH] [--host 127.0.0.1] [--port 8080] [--token T | --no-token]
              [--plant-silence-s 10]
    corral foxglove SCENARIO --swarm ID [ZENOH] [--host 127.0.0.1] [--port 8765] [--rate-hz 30] [--plant-silence-s 10]
    corral ros2 SCENARIO --swarm ID [ZENOH] [--rmw zenoh|dds] [--domain 0] [--rate-hz 10] [--no-edits]
              [--plant-silence-s 10]
    corral ros2-interfaces [--prefix P] [--force]   (tf2_msgs and corral_msgs for rclpy; make setup runs it)
    corral edit --run-dir DIR [--force] add-edge|remove-edge|set-weight|offset|pause|resume|reset|fault ...
    corral fault RUN-DIR kill|stop|cont|restart TARGET [--for S]   (TARGET: agent/3, plant, router, ...)
    corral agent|plant|record ... --swarm ID [ZENOH]   (the processes corral up starts)
              agent, record: [--plant-silence-s 10]

A child of ``corral up`` ends with it, however it ends (:mod:`corral.up.lifeline`, set up in
:func:`main`); an agent, recorder, dashboard, Foxglove or ROS 2 bridge started by hand leaves with
the plant instead: at its end of run, or after ``--plant-silence-s`` without it
(:mod:`corral.plant_presence`).

ZENOH, the flags of every process on the swarm's Zenoh network (:mod:`corral.net.session`,
declared in :func:`corral.flags.options.add_zenoh_flags`): ``--connect EP`` (repeatable;
``--router EP`` is the same), ``--listen EP`` (repeatable), ``--mode peer|client``,
``--zenoh-config FILE``; secure mode (docs/security.md): ``--credentials FILE`` (this
process's user and password), ``--tls-ca FILE``.

Exit codes: 0 success (a graph without a spanning tree is said first by ``corral check`` and
named in the last line of a flight, ``NO CONSENSUS: ...``, not an error);
1 a failure while running (``corral up``: a process failed; ``corral faults --realtime``: a
level's ``corral up`` did not finish; ``corral edit``: the edit was refused; a Zenoh session
the router refused or nobody answered, one line naming the flags to look at,
:mod:`corral.net.connect`; any unexpected error, one line ``corral <cmd>: error: <Type>:
<message>`` without a Rust source path, the traceback with ``CORRAL_DEBUG=1``, and a
subcommand whose module does not import: ``corral <cmd>: error: cannot load the command:
...``); 2 bad input: a flag or value that is not valid (:mod:`corral.flags.args` checks
every one), a scenario that does not load, a UAV id not in the scenario, secure mode's flags
that cannot log in (``--tls-ca`` without ``--credentials``, another process's
``--credentials``), ``corral edit --run-dir DIR`` with no run in DIR or no supervisor
answering, ``corral up --run-dir DIR`` while another ``corral up`` holds DIR
(:mod:`corral.up.run_lock`);
3 the flight failed: a flip, a violation or a ground contact (``corral sim``, ``corral up``;
``corral faults``: at a level of the sweep; :mod:`corral.verdict`; a process failure, 1,
comes first); 130 interrupted (Ctrl-C; one line ``corral <cmd>: interrupted by SIGINT``;
``corral up``: 128 + the signal that stopped it; ``corral sim`` and ``corral up`` end the
run where it is and judge it). Bad input is one line on stderr naming the argument,
``corral sim: error: argument --duration: must be a finite number > 0, got 'nan'``, and no
usage text; a scenario with several problems has that line say how many, and one line for
each after it (:class:`corral.scenario.ScenarioError`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from collections.abc import Sequence
from typing import NoReturn, Optional

from corral.exit_codes import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED
from corral.flags.args import BadInput

DEBUG_ENV = "CORRAL_DEBUG"

COMMANDS = {  # name -> (its module, its line in corral --help), in corral --help's order
    "new": ("corral.commands.new", "write a scenario of N UAVs: a graph kind, an offset kind, a box that holds them"),
    "check": ("corral.commands.check", "analyse a scenario's graph and predict its consensus point"),
    "sim": ("corral.commands.sim", "fly a scenario in one process (lockstep)"),
    "faults": (
        "corral.commands.faults",
        "sweep edge-fault levels in lockstep (or link faults in realtime) and hold them to the theory",
    ),
    "compare": (
        "corral.commands.compare",
        "fly laws side by side on the same scenarios under the same faults (the paper's, linear, your own)",
    ),
    "plot": ("corral.commands.plot", "draw the paper's figures from a recording"),
    "router": ("corral.commands.router", "run a Zenoh router for the other corral processes"),
    "certs": ("corral.commands.certs", "make a CA and a router certificate for tls/ links"),
    "credentials": (
        "corral.commands.credentials",
        "credentials, router users and ACL of a secure swarm started by hand",
    ),
    "compose": (
        "corral.commands.compose",
        "write a docker-compose file of a scenario's swarm, one container per process",
    ),
    "agent": ("corral.commands.agent", "run UAV I's controller as a process (started by corral up)"),
    "plant": ("corral.commands.plant", "run the MuJoCo plant as a process (started by corral up)"),
    "record": ("corral.commands.record", "record every message of a swarm to MCAP"),
    "up": ("corral.commands.up", "start the whole swarm as processes: router, plant, agents, recorder"),
    "dashboard": ("corral.commands.dashboard", "serve the browser dashboard of a running swarm (started by corral up)"),
    "foxglove": (
        "corral.commands.foxglove",
        "stream a running swarm to the Foxglove app (corral up --foxglove starts it)",
    ),
    "ros2": (
        "corral.commands.ros2",
        "publish a running swarm on ROS 2 topics in rmw_zenoh's format (corral up --ros2 starts it)",
    ),
    "ros2-interfaces": (
        "corral.commands.ros2_interfaces",
        "build and install the ROS 2 interface packages PyPI lacks (tf2_msgs, corral_msgs) into this Python's prefix",
    ),
    "export": (
        "corral.commands.export",
        "write a recording as Foxglove (well-known encodings, named fields) or ROS 2 (a rosbag2 bag) reads it",
    ),
    "proxy": ("corral.commands.proxy", "a link-fault proxy in front of a router (corral up --link-* starts them)"),
    "link": ("corral.commands.link", "change a process's link faults live (any agent), or show them"),
    "edit": ("corral.commands.edit", "send a configuration edit to a running swarm"),
    "fault": ("corral.commands.fault", "inject a process fault into a running swarm (kill, stop, cont, restart)"),
}


class _Parser(argparse.ArgumentParser):
    """argparse whose every mistake is one line on stderr, ``corral sim: error: argument
    --duration: ...``, and exit 2 (no usage text: ``corral sim -h`` has it). No abbreviated
    flags: ``--headles`` is a mistake, not ``--headless``."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def fill(name: str, sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``sub``, the parser of subcommand ``name``, with its module's arguments and its
    ``run`` as ``func`` (imported and added once)."""
    if sub.get_default("func") is None:
        try:
            module = importlib.import_module(COMMANDS[name][0])
        except Exception as exc:  # a broken install (a dependency missing): one line, not a traceback
            if _debug():
                raise
            sub.exit(EXIT_FAILURE, f"{sub.prog}: error: cannot load the command: {_one_line(exc)} ({_HINT})\n")
        module.add_arguments(sub)
        sub.set_defaults(func=module.run)
    return sub


class _Commands(argparse._SubParsersAction):
    """The subcommands, each parser filled (:func:`fill`) only when its name is parsed, as
    pip does: ``corral sim ...`` imports the module of ``sim`` and no other."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        sub = fill(values[0], self.choices[values[0]])  # (argparse has checked the name is a choice)
        super().__call__(parser, namespace, values, option_string)
        extras = getattr(namespace, argparse._UNRECOGNIZED_ARGS_ATTR, None)
        if extras:  # said by the subcommand's parser, so that the line names it
            sub.error(f"unrecognized arguments: {' '.join(extras)}")


def parser() -> argparse.ArgumentParser:
    """The command line; a subcommand's arguments are added as it is parsed."""
    top = _Parser(prog="corral", description="Distributed consensus of a quadrotor swarm in a box.")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND", action=_Commands)
    for name, (_, line) in COMMANDS.items():
        sub.add_parser(name, help=line)
    return top


_HINT = f"set {DEBUG_ENV}=1 for the traceback"
_RUST_PATH = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")  # what Zenoh's errors end with: never shown


def _debug() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {_RUST_PATH.sub('', lines[0]).strip()}" if lines else type(exc).__name__


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command of ``argv``; its exit code (the module docstring lists them). The last
    resort: an unexpected exception is one line (its traceback with ``CORRAL_DEBUG=1``)."""
    try:
        args = parser().parse_args(argv)  # (imports the subcommand's module: MuJoCo's takes a while)
    except KeyboardInterrupt:
        print("corral: interrupted by SIGINT", file=sys.stderr)
        return EXIT_INTERRUPTED
    prog = f"corral {args.command}"
    from corral.up import lifeline

    if lifeline.hold(prog) and hasattr(args, "plant_silence_s"):
        args.plant_silence_s = None  # a child of corral up leaves with its supervisor, not its plant
    try:
        return args.func(args)
    except BadInput as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted by SIGINT", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if _debug():
            raise
        if getattr(exc, "one_line", False):  # a failure whose message is the whole line (a session refused)
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return EXIT_FAILURE
        print(f"{prog}: error: {_one_line(exc)} ({_HINT})", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())

"""``corral fault RUN-DIR kill|stop|cont|restart TARGET [--for S]``: inject a process fault;
``corral fault RUN-DIR lie agent/<i> --kind KIND ...`` and ``honest agent/<i>``: make an
agent lie, or stop.

Reads ``RUN-DIR/run.json`` for the router, the swarm id and the run's processes, sends one
:class:`corral.messages.ProcessFault` to the supervisor's ``fault/process`` queryable
(:func:`corral.net.process_faults.request_fault`; in a secure run with the run's edit
credentials, as ``corral edit``) and prints the reply: ``accepted: killed agent/3 (pid
4242); ...`` (exit 0) or ``refused: <reason>`` (exit 1). The supervisor sends the signal:
it owns the children and so knows the death was injected. A target the run does not have,
a run directory without a run, or a supervisor that does not answer is bad input (one
line naming RUN-DIR or TARGET, exit 2).

``lie`` and ``honest`` go the edit path instead (:class:`corral.messages.Lie`,
:class:`corral.messages.Honest` on ``config/edit``, as ``corral edit``): the agent, holding
its valid credentials, lies from the tick its version is adopted, with the kinds and fields
of a scenario's ``[[adversary]]`` (constant ``--value-m``, ramp ``--rate-m-s``, noise
``--sigma-m`` and ``--seed``, frozen; ``--start-s`` a later simulation time). The supervisor refuses a lie the graph and
``[resilience] f`` do not tolerate (:mod:`corral.config`), unless ``--force``.
"""

from __future__ import annotations

import argparse

from corral.faults.processes import parse_target
from corral.flags import args as valid
from corral.flags.args import BadInput
from corral.messages import Honest, Lie, ProcessFault
from corral.net.edits import request_edit
from corral.net.process_faults import request_fault
from corral.scenario import ADVERSARY_NEEDS, Adversary
from corral.up.run_dir import RunFile, answer, read_run

LIE_ACTIONS = ("lie", "honest")
KIND_FLAGS = {"value_m": "--value-m", "rate_m_s": "--rate-m-s", "sigma_m": "--sigma-m"}  # field -> its flag


def _run_processes(run: RunFile) -> set[str]:
    return {f"{p.role}/{p.id}" for p in run.processes}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=valid.existing_dir, metavar="RUN-DIR", help="the run dir of corral up")
    parser.add_argument(
        "action",
        choices=("kill", "stop", "cont", "restart", *LIE_ACTIONS),
        metavar="ACTION",
        help="kill|stop|cont|restart a process; lie|honest: an agent lies on its own share, or stops",
    )
    parser.add_argument(
        "target",
        type=valid.process_target,
        metavar="TARGET",
        help="agent/<i> (or agent-<i>), plant, router, recorder or dashboard",
    )
    parser.add_argument(
        "--for",
        dest="for_s",
        type=valid.positive_number,
        default=None,
        metavar="S",
        help="stop only: the supervisor continues the process after S seconds (needed to stop the router)",
    )
    lie = parser.add_argument_group("lie", "what the agent claims (the fields of a scenario's [[adversary]])")
    lie.add_argument(
        "--kind",
        choices=("constant", "ramp", "noise", "frozen"),
        help="constant: beta = --value-m; ramp: its beta + --rate-m-s * t; noise: + N(0, --sigma-m); "
        "frozen: its share of now",
    )
    lie.add_argument("--value-m", type=valid.finite_number, nargs=3, metavar=("X", "Y", "Z"), help="constant: beta, m")
    lie.add_argument(
        "--rate-m-s", type=valid.finite_number, nargs=3, metavar=("X", "Y", "Z"), help="ramp: per axis, m/s"
    )
    lie.add_argument("--sigma-m", type=valid.positive_number, metavar="S", help="noise: per axis, m")
    lie.add_argument("--seed", type=int, default=None, metavar="N", help="noise: its draws (default 0)")
    lie.add_argument(
        "--start-s",
        type=valid.non_negative_number,
        default=None,
        metavar="S",
        help="lie from simulation time S (default: now, the tick its version is adopted)",
    )
    lie.add_argument(
        "--force", action="store_true", help="lie even where the graph and [resilience] f do not tolerate it"
    )


def run(args: argparse.Namespace) -> int:
    target = str(parse_target(args.target))
    edit = lie_of(args, target) if args.action in LIE_ACTIONS else None  # (its flags first: no run needed)
    if edit is None:
        _only_with_lie(args)
        if args.for_s is not None and args.action != "stop":
            raise BadInput("--for", f"goes with stop only, not {args.action}")
    try:
        run = read_run(args.run_dir)
    except BadInput as exc:
        raise BadInput("RUN-DIR", exc.message) from None
    processes = _run_processes(run)
    if processes and target not in processes:
        raise BadInput(
            "TARGET", f"no process {target} in the run in {str(args.run_dir)!r} (it has {', '.join(sorted(processes))})"
        )
    if edit is not None:
        return answer(run, "RUN-DIR", lambda session: request_edit(session, run.swarm, edit))
    fault = ProcessFault(args.action, target, args.for_s)
    return answer(run, "RUN-DIR", lambda session: request_fault(session, run.swarm, fault))


def lie_of(args: argparse.Namespace, target: str) -> Lie | Honest:
    """The edit of ``lie``/``honest``; bad input naming the flag that is wrong or missing."""
    role, _, ident = target.partition("/")
    if role != "agent":
        raise BadInput("TARGET", f"only an agent lies: agent/<i>, got {target}")
    uid = int(ident)
    if args.action == "honest":
        _only_with_lie(args)
        if args.for_s is not None:
            raise BadInput("--for", "goes with stop only, not honest")
        return Honest(uid)
    if args.for_s is not None:
        raise BadInput("--for", "goes with stop only, not lie")
    if args.kind is None:
        raise BadInput("--kind", "lie needs a kind: constant, ramp, noise or frozen")
    need = ADVERSARY_NEEDS.get(args.kind)
    for field, flag in KIND_FLAGS.items():
        given = getattr(args, field) is not None
        if field == need and not given:
            raise BadInput(flag, f"a {args.kind} lie needs {flag}")
        if field != need and given:
            raise BadInput(flag, f"goes with a {_kind_of(field)} lie, not {args.kind}")
    if args.seed is not None and args.kind != "noise":
        raise BadInput("--seed", f"goes with a noise lie, not {args.kind}")
    fields = {} if need is None else {need: tuple(v) if isinstance(v := getattr(args, need), list) else v}
    start_s = args.start_s or 0.0  # (the supervisor: no earlier than the time it is adopted at)
    return Lie(Adversary(id=uid, kind=args.kind, start_s=start_s, seed=args.seed or 0, **fields), force=args.force)


def _kind_of(field: str) -> str:
    return next(kind for kind, name in ADVERSARY_NEEDS.items() if name == field)


def _only_with_lie(args: argparse.Namespace) -> None:
    """The lie's flags on another action are bad input."""
    for dest, flag in (("kind", "--kind"), ("seed", "--seed"), ("start_s", "--start-s"), *KIND_FLAGS.items()):
        if getattr(args, dest) is not None:
            raise BadInput(flag, f"goes with lie, not {args.action}")
    if args.force:
        raise BadInput("--force", f"goes with lie, not {args.action}")

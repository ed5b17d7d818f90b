"""A running swarm as its run directory tells it: ``corral edit``, ``corral fault`` and
``corral link`` find it there.

``corral up`` writes ``DIR/run.json`` (the router, the swarm id, the processes, the link
faults, and in secure mode where the edit credentials are). :func:`read_run` reads the
router and the swarm id; :func:`answer` asks the run's supervisor one question and prints
its reply. A directory without a readable ``run.json``, or a supervisor that does not
answer, is a :class:`corral.commands.args.BadInput` (one line, exit 2).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import zenoh

from corral.commands.args import BadInput
from corral.net.connect import zenoh_message
from corral.net.session import client_config


def read_run(run_dir: Path) -> tuple[str, str]:
    """The router and the swarm id of the run ``corral up`` wrote in ``run_dir``."""
    path = run_dir / "run.json"
    try:
        run = json.loads(path.read_text())
        router, swarm = run["router"], run["swarm"]
    except FileNotFoundError:
        raise BadInput("--run-dir", f"no run in {str(run_dir)!r}: it has no run.json (corral up writes one)") from None
    except (OSError, ValueError, TypeError, KeyError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise BadInput("--run-dir", f"{str(path)!r} is not corral up's run.json ({why})") from None
    if not (isinstance(router, str) and isinstance(swarm, str)):
        raise BadInput("--run-dir", f"{str(path)!r} is not corral up's run.json (router, swarm not strings)")
    return router, swarm


def secure_files(run_dir: Path) -> dict[str, Optional[str]]:
    """A secure run's credential file for ``corral edit`` and its CA (run.json says where;
    none for a run that is not secure)."""
    try:
        run = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return {}
    return {"credentials": run.get("edit_credentials"), "tls_ca": run.get("tls_ca")} if run.get("secure") else {}


def answer(run_dir: Path, argument: str, router: str, swarm: str, ask) -> int:
    """Open a session to the run's router (its edit credentials in a secure run), ``ask``
    it (a function of the session returning the supervisor's reply or None), print
    "accepted: ..." or "refused: ..." and return the exit code; nobody answering is a
    :class:`BadInput` of ``argument``."""
    try:
        with zenoh.open(client_config(router, **secure_files(run_dir))) as session:
            reply = ask(session)
    except zenoh.ZError as exc:
        first = zenoh_message(exc)
        raise BadInput(argument, f"no supervisor answered: swarm {swarm}'s router {router}: {first}") from None
    if reply is None:
        raise BadInput(argument, f"no supervisor answered: swarm {swarm} on {router} (has the run ended?)")
    print(("accepted: " if reply.accepted else "refused: ") + reply.reason)
    return 0 if reply.accepted else 1

"""A running swarm as its run directory tells it: ``corral edit``, ``corral fault`` and
``corral link`` find it there.

``corral up`` writes ``DIR/run.json``, one :class:`RunFile` (the router, the swarm id, the
processes, the link faults, the dashboard's URL and token, and in secure mode where the
edit credentials are), with :func:`write_run` at every change, readable by its owner only.
:func:`read_run` reads it back, typed and checked; :func:`answer` asks the run's
supervisor one question and prints its reply. A directory without a readable ``run.json``,
or a supervisor that does not answer, is a :class:`corral.flags.args.BadInput` (one line,
exit 2).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional, Union

import msgspec
import zenoh

from corral.faults.link import LinkSettings
from corral.flags.args import BadInput
from corral.net.connect import zenoh_message
from corral.net.session import client_config
from corral.summary import Restart

RUN_FILE = "run.json"


class RunProcess(msgspec.Struct, frozen=True):
    """One child of the run: its role, id (a UAV's id, 0, or a proxy's target) and PID."""

    role: str
    id: Union[int, str]
    pid: int


class RunLink(msgspec.Struct, frozen=True):
    """A faulted target's link-fault proxy (``corral link`` changes it)."""

    endpoint: Optional[str] = None  # where the target connects (None until the proxy listens)
    settings: Optional[LinkSettings] = None  # at the start
    counts: Optional[str] = None  # the proxy's counts file


class RunFile(msgspec.Struct, frozen=True, kw_only=True):
    """``DIR/run.json``: what ``corral up`` tells of its run, rewritten at every change. A
    reader needs the router and the swarm id; whatever else is missing reads as its default."""

    swarm: str
    router: str  # the router's endpoint
    scenario: Optional[str] = None  # the scenario file's path
    clock: Optional[str] = None  # lockstep or realtime
    links: Optional[str] = None  # "routed" or "peer"
    supervisor_pid: Optional[int] = None
    processes: list[RunProcess] = []
    recording: Optional[str] = None
    failures: list[str] = []
    restart: str = "on-failure"  # the restart policy
    restarts: list[Restart] = []
    dashboard_url: Optional[str] = None  # once it serves (with ?token= unless --no-dashboard-token)
    dashboard_token: Optional[str] = None  # the page's token (also DIR/dashboard-token)
    secure: bool = False
    link_faults: dict[str, RunLink] = {}  # target -> its proxy
    tls_ca: Optional[str] = None
    edit_credentials: Optional[str] = None  # secure mode: corral edit's credential file


def write_private(path: Path, data: Union[str, bytes]) -> None:
    """Write ``data`` to ``path`` readable by its owner only (0600 from creation on, whatever
    the umask), replacing any file there."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)
    os.chmod(path, 0o600)


def write_run(run_dir: Path, run: RunFile) -> None:
    """Write ``run`` as ``run_dir/run.json`` (0600: it holds the dashboard's token) through a
    rename: readers never see half a file."""
    tmp = run_dir / (RUN_FILE + ".tmp")
    write_private(tmp, msgspec.json.format(msgspec.json.encode(run), indent=2))
    tmp.replace(run_dir / RUN_FILE)


def read_run(run_dir: Path) -> RunFile:
    """The run ``corral up`` wrote in ``run_dir``: a :class:`BadInput` of ``--run-dir`` if
    there is none or it is not ``corral up``'s."""
    path = run_dir / RUN_FILE
    try:
        return msgspec.json.decode(path.read_bytes(), type=RunFile)
    except FileNotFoundError:
        raise BadInput("--run-dir", f"no run in {str(run_dir)!r}: it has no run.json (corral up writes one)") from None
    except (OSError, msgspec.DecodeError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise BadInput("--run-dir", f"{str(path)!r} is not corral up's run.json ({why})") from None


def secure_files(run: RunFile) -> dict[str, Optional[str]]:
    """A secure run's credential file for ``corral edit`` and its CA (none for a run that
    is not secure)."""
    return {"credentials": run.edit_credentials, "tls_ca": run.tls_ca} if run.secure else {}


def answer(run: RunFile, argument: str, ask) -> int:
    """Open a session to the run's router (its edit credentials in a secure run), ``ask``
    it (a function of the session returning the supervisor's reply or None), print
    "accepted: ..." or "refused: ..." and return the exit code; nobody answering is a
    :class:`BadInput` of ``argument``."""
    try:
        with zenoh.open(client_config(run.router, **secure_files(run))) as session:
            reply = ask(session)
    except zenoh.ZError as exc:
        first = zenoh_message(exc)
        raise BadInput(argument, f"no supervisor answered: swarm {run.swarm}'s router {run.router}: {first}") from None
    if reply is None:
        raise BadInput(argument, f"no supervisor answered: swarm {run.swarm} on {run.router} (has the run ended?)")
    print(("accepted: " if reply.accepted else "refused: ") + reply.reason)
    return 0 if reply.accepted else 1

"""What a command-line value may be: argparse ``type=`` callables and :class:`BadInput`.

Each callable takes the text of one argument and returns its value, or raises
``argparse.ArgumentTypeError`` saying what it must be and what it got; argparse then
prints ``corral <cmd>: error: argument <NAME>: <why>`` and :mod:`corral.commands.cli` exits 2.
The checks of numbers, ids, ports, hosts, endpoints and swarm ids are pure; those of
paths look at the file system and change nothing. A value that parses but does not fit
what only a command can see (a UAV id not in the scenario, a run directory whose
supervisor does not answer) is a :class:`BadInput`, the same line and the same exit 2.
"""

from __future__ import annotations

import ipaddress
import math
import os
import re
from argparse import ArgumentTypeError
from pathlib import Path

PORT_MAX = 65535
MCAP_MAGIC = b"\x89MCAP0\r\n"
ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls")
_SWARM_ID = re.compile(r"[A-Za-z0-9_.-]+")
_NOT_IN_SWARM_ID = re.compile(r"[^A-Za-z0-9_.-]")
_LABEL = re.compile(r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
_HOSTNAME_MAX = 253
CREDENTIAL_FORM = '(JSON {"user": ..., "password": ...}, as corral credentials writes)'


class BadInput(Exception):
    """A value that parsed but does not fit: ``argument`` is its name as the user typed it
    (``--id``, ``SCENARIO``), ``message`` why, on one line."""

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(f"argument {argument}: {message}")
        self.argument, self.message = argument, message


def dest(flag: str) -> str:
    """The namespace attribute of ``flag``, as argparse names it: ``--edge-delay-ms`` -> ``edge_delay_ms``."""
    return flag[2:].replace("-", "_")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ArgumentTypeError(f"must be a number, got {text!r}") from None


def finite_number(text: str) -> float:
    """Any finite number (an offset's coordinate, a phase, a turn rate that may be negative)."""
    value = _number(text)
    if not math.isfinite(value):
        raise ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive_number(text: str) -> float:
    """A finite number > 0: durations in s, rates in Hz, edge weights."""
    value = _number(text)
    if not (math.isfinite(value) and value > 0.0):
        raise ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def non_negative_number(text: str) -> float:
    """A finite number >= 0 (a circle's radius in m)."""
    value = _number(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _whole(text: str, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if value < 0:
        raise ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def uav_id(text: str) -> int:
    """A UAV id: an integer >= 0 (whether the scenario has it, the command checks)."""
    return _whole(text, "a UAV id (an integer >= 0)")


def whole_number(text: str) -> int:
    """An integer >= 0 (a seed)."""
    return _whole(text, "an integer >= 0")


def count(text: str) -> int:
    """An integer >= 1 (how many of something: plant shards)."""
    value = _whole(text, "an integer >= 1")
    if value < 1:
        raise ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def lease_ms(text: str) -> int:
    """A link lease in ms: an integer from 100 to 3600000."""
    value = _whole(text, "a lease in ms (an integer from 100 to 3600000)")
    if not 100 <= value <= 3_600_000:
        raise ArgumentTypeError(f"must be a lease in ms (an integer from 100 to 3600000), got {text!r}")
    return value


ROS_DOMAIN_MAX = 232  # ROS 2's largest ROS_DOMAIN_ID (docs.ros.org, "The ROS_DOMAIN_ID")


def ros_domain(text: str) -> int:
    """A ROS 2 domain id, an integer 0..232."""
    value = _whole(text, f"a ROS 2 domain id (an integer 0..{ROS_DOMAIN_MAX})")
    if value > ROS_DOMAIN_MAX:
        raise ArgumentTypeError(f"must be a ROS 2 domain id (an integer 0..{ROS_DOMAIN_MAX}), got {text!r}")
    return value


def _port_number(text: str, lowest: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not lowest <= value <= PORT_MAX:
        raise ArgumentTypeError(f"must be a port, an integer {lowest}..{PORT_MAX}, got {text!r}")
    return value


def port(text: str) -> int:
    """A TCP port to bind or reach, 1..65535."""
    return _port_number(text, 1)


def _is_hostname(text: str) -> bool:
    labels = text.rstrip(".").split(".") if text != "." else []
    if not labels or len(text) > _HOSTNAME_MAX or not all(_LABEL.fullmatch(label) for label in labels):
        return False
    return not labels[-1].isdigit()  # all digits: meant as an IPv4 address, and not a valid one


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def host(text: str) -> str:
    """An address to bind or reach: IPv4, IPv6 (bare, ``::1``) or a host name."""
    if not (_is_ip(text) or _is_hostname(text)):
        raise ArgumentTypeError(f"must be an IP address or a host name, got {text!r}")
    return text


def dashboard_token(text: str) -> str:
    """A dashboard's token (:func:`corral.dashboard.page_token.token_problem`)."""
    from corral.dashboard.page_token import token_problem

    if (why := token_problem(text)) is not None:
        raise ArgumentTypeError(why)
    return text


def hosts(text: str) -> list[str]:
    """A comma-separated list of hosts' addresses (``corral compose --hosts``; each once, which
    the command checks)."""
    return [host(part.strip()) for part in text.split(",")]


def _endpoint(text: str, lowest_port: int) -> str:
    protocol, slash, address = text.partition("/")
    where, colon, port_text = address.rpartition(":")
    if where.startswith("[") and where.endswith("]"):
        where_ok = ":" in where and _is_ip(where[1:-1])
    else:
        where_ok = _is_hostname(where) or (_is_ip(where) and ":" not in where)
    usage = f"must be {'|'.join(ENDPOINT_PROTOCOLS)}/HOST:PORT (an IPv6 host in brackets)"
    if protocol not in ENDPOINT_PROTOCOLS or not slash or not colon or not where_ok:
        raise ArgumentTypeError(f"{usage}, got {text!r}")
    try:
        _port_number(port_text, lowest_port)
    except ArgumentTypeError:
        raise ArgumentTypeError(f"{usage} with PORT {lowest_port}..{PORT_MAX}, got {text!r}") from None
    return text


def endpoint(text: str) -> str:
    """A Zenoh endpoint to connect to: ``tcp/HOST:PORT`` (or ``udp/``, ``tls/``), port 1..65535."""
    return _endpoint(text, 1)


def listen_endpoint(text: str) -> str:
    """A Zenoh endpoint to listen on: as :func:`endpoint`, and port 0 is any free port."""
    return _endpoint(text, 0)


def swarm_id(text: str) -> str:
    """A swarm id, one chunk of a Zenoh key: letters, digits, ``-``, ``_``, ``.``."""
    if not _SWARM_ID.fullmatch(text):
        raise ArgumentTypeError(
            f"must be a swarm id of letters, digits, '-', '_' and '.' (one chunk of a Zenoh key), got {text!r}"
        )
    return text


def swarm_id_of(name: str, suffix: str) -> str:
    """The default swarm id of a scenario: its name, with what a swarm id may not hold as
    ``-``, then ``-suffix`` (``paper-sim-3fa2c1``)."""
    return swarm_id(f"{_NOT_IN_SWARM_ID.sub('-', name)}-{suffix}")


# -- paths: read-only looks at the file system ----------------------------------------------


def existing_file(text: str) -> Path:
    """A file that exists and can be read."""
    path = Path(text)
    if not path.is_file():
        raise ArgumentTypeError(f"no such file: {text!r}" if not path.exists() else f"not a file: {text!r}")
    if not os.access(path, os.R_OK):
        raise ArgumentTypeError(f"cannot read {text!r}: permission denied")
    return path


def credential_file(text: str) -> Path:
    """A secure-mode credential file: a readable JSON object with a ``user`` and a
    ``password``, both non-empty strings, as ``corral credentials`` writes (whose user it is,
    the command checks: :func:`corral.flags.options.zenoh_config_of`)."""
    import json

    path = existing_file(text)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ArgumentTypeError(f"not a credential file {CREDENTIAL_FORM}: {text!r} ({exc})") from None
    fields = (data.get("user"), data.get("password")) if isinstance(data, dict) else (None, None)
    if not all(isinstance(f, str) and f for f in fields):
        raise ArgumentTypeError(f"not a credential file {CREDENTIAL_FORM}: {text!r}")
    return path


def credential_user(path: Path) -> str:
    """The user of a credential file that :func:`credential_file` took."""
    import json

    return str(json.loads(Path(path).read_text())["user"])


def existing_dir(text: str) -> Path:
    """A directory that exists."""
    path = Path(text)
    if not path.is_dir():
        raise ArgumentTypeError(f"no such directory: {text!r}" if not path.exists() else f"not a directory: {text!r}")
    return path


def mcap_file(text: str) -> Path:
    """An existing file that starts with MCAP's magic bytes."""
    path = existing_file(text)
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise ArgumentTypeError(f"not an MCAP recording (it does not start with MCAP's magic bytes): {text!r}")
    return path


def _creatable(path: Path, text: str) -> None:
    """Raise unless ``path`` could be made: its nearest existing ancestor is a directory we
    may write in."""
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ArgumentTypeError(f"cannot create {text!r}: {str(ancestor)!r} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ArgumentTypeError(f"cannot create {text!r}: {str(ancestor)!r} is not writable")


def output_dir(text: str) -> Path:
    """A directory that exists or can be created."""
    if not text:
        raise ArgumentTypeError("must be a directory, got ''")
    path = Path(text)
    if path.exists():
        if not path.is_dir():
            raise ArgumentTypeError(f"not a directory: {text!r}")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ArgumentTypeError(f"cannot write in {text!r}: permission denied")
    else:
        _creatable(path, text)
    return path


def output_file(text: str) -> Path:
    """A file that can be written: not a directory, its folder there or creatable."""
    if not text:
        raise ArgumentTypeError("must be a file path, got ''")
    path = Path(text)
    if path.is_dir():
        raise ArgumentTypeError(f"is a directory: {text!r}")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise ArgumentTypeError(f"cannot write {text!r}: permission denied")
    else:
        _creatable(path, text)
    return path


def summary_file(text: str) -> Path:
    """Where a summary goes: ``-`` (stdout) or a file as :func:`output_file`."""
    return Path(text) if text == "-" else output_file(text)


def process_target(text: str) -> str:
    """A process of a run to inject a fault into: ``agent/<i>`` (or ``agent-<i>``), ``plant``,
    ``router``, ``recorder``, ``dashboard`` (whether the run has it, ``corral fault`` checks)."""
    from corral.faults.processes import parse_target

    try:
        return str(parse_target(text))
    except ValueError as exc:
        raise ArgumentTypeError(str(exc)) from None

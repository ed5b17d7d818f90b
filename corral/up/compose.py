"""A scenario's swarm as a docker-compose file (``corral compose``): one container per
process, as ``corral up`` starts them, minus the supervisor. :func:`swarm_commands` writes
every corral process's command line, for the compose file and for processes started by
hand on several machines alike; :func:`document` the file as a dict and :func:`to_yaml` its
text. What each setting is and why: :mod:`corral.commands.compose`, whose docstring the
file's header points to."""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any, Optional

from corral.flags import options
from corral.flags.args import BadInput
from corral.net.session import LEASE_MS, routed
from corral.scenario import Scenario

ROUTER_IMAGE = "eclipse/zenoh"
ROUTER_PORT = 7447
ROUTER_SERVICE = "router"
SCENARIOS_DIR = "/scenarios"  # in the corral containers: the scenario's folder, read-only
RUNS_DIR = "/runs"  # in the corral containers: the runs volume (recording, plant summary)
ANY_PORT_LISTEN = "tcp/0.0.0.0:0"  # a peer in a container: every interface, a free port
SOURCE_TREE = Path(__file__).resolve().parents[2]  # where the Dockerfile is
WIDTH = 110  # flow lists are wrapped before this column


def zenoh_version() -> str:
    """The installed eclipse-zenoh package's version: the router image's tag."""
    return metadata.version("eclipse-zenoh")


def router_command(lease_ms: int = LEASE_MS) -> list[str]:
    """zenohd's arguments in the official image (the module docstring says why each)."""
    return [
        "--listen",
        f"tcp/0.0.0.0:{ROUTER_PORT}",
        "--no-multicast-scouting",
        "--rest-http-port",
        "none",
        "--cfg",
        f"transport/link/tx/lease:{lease_ms}",
    ]


def routed_links(scenario: Scenario, links: str) -> bool:
    """Whether the plant and the agents are clients of the router (``--links`` as corral up's)."""
    return routed(links, len(scenario.uav))


def swarm_commands(
    scenario: Scenario,
    scenario_file: str,
    *,
    swarm: str,
    router: str,
    clock: str,
    duration_s: float,
    routed: bool,
    listen: Callable[[str], str],
    runs_dir: str,
    dashboard_host: str = "0.0.0.0",
    dashboard_port: int = options.DASHBOARD_PORT,
) -> dict[str, list[str]]:
    """Every corral process of a swarm but the router, by service name (``plant``,
    ``agent-<i>``, ``recorder``, ``dashboard``): its command line after ``corral``.

    ``router`` is the endpoint every process connects to; ``listen(service)`` the
    endpoint a peer (plant, agent: unless ``routed``) listens on, reachable by the others;
    ``runs_dir`` where the plant's summary and the recording go."""
    common = ["--swarm", swarm, "--connect", router]
    loop = [*common, "--mode", "client"] if routed else common

    def peer(service: str) -> list[str]:
        return [] if routed else ["--listen", listen(service)]

    out = {
        "plant": [
            *["plant", scenario_file, *loop, *peer("plant"), "--clock", clock],
            *["--duration", repr(float(duration_s)), "--summary-out", f"{runs_dir}/plant.json"],
        ]
    }
    for uid in scenario.ids:
        service = f"agent-{uid}"
        out[service] = ["agent", scenario_file, "--id", str(uid), *loop, *peer(service), "--clock", clock]
    out["recorder"] = ["record", scenario_file, *common, "--out", f"{runs_dir}/{swarm}.mcap"]
    page = ["--host", dashboard_host, "--port", str(dashboard_port), "--clock", clock]
    out["dashboard"] = ["dashboard", scenario_file, *common, *page]
    return out


def _relative(path: Path, base: Path) -> str:
    """``path`` relative to ``base`` as compose wants a host path: starting with ``.``."""
    rel = os.path.relpath(path.resolve(), base.resolve())
    return rel if rel.startswith(".") else f"./{rel}"


def _check_traces(scenario_path: Path) -> None:
    """Every ``[[fault]]`` trace file must be inside the scenario's folder, which is all the
    containers see of the host."""
    try:
        entries = tomllib.loads(scenario_path.read_text()).get("fault", [])
    except (OSError, tomllib.TOMLDecodeError):
        return  # (the scenario loaded: nothing else to say here)
    for k, entry in enumerate(entries if isinstance(entries, list) else []):
        name = entry.get("file") if isinstance(entry, dict) else None
        if isinstance(name, str) and (Path(name).is_absolute() or ".." in Path(name).parts):
            raise BadInput(
                "SCENARIO",
                f"{scenario_path}: $.fault[{k}].file {name!r} is outside the scenario's folder, "
                "the only one the containers see (put the trace next to the scenario)",
            )


def document(
    scenario: Scenario,
    scenario_path: Path,
    *,
    out_dir: Path,
    swarm: str,
    clock: str,
    duration_s: Optional[float] = None,
    links: str = "auto",
) -> dict[str, Any]:
    """The compose file as data: ``x-corral`` (what every corral container shares),
    ``services``, ``networks`` and ``volumes``."""
    _check_traces(scenario_path)
    if not (SOURCE_TREE / "Dockerfile").is_file():
        raise RuntimeError(f"corral compose needs corral's source tree (its Dockerfile), not found in {SOURCE_TREE}")
    version = zenoh_version()
    commands = swarm_commands(
        scenario,
        f"{SCENARIOS_DIR}/{scenario_path.name}",
        swarm=swarm,
        router=f"tcp/{ROUTER_SERVICE}:{ROUTER_PORT}",
        clock=clock,
        duration_s=scenario.duration_s if duration_s is None else duration_s,
        routed=routed_links(scenario, links),
        listen=lambda _service: ANY_PORT_LISTEN,
        runs_dir=RUNS_DIR,
    )
    common = {
        "build": {"context": _relative(SOURCE_TREE, out_dir), "args": {"ZENOH_VERSION": version}},
        "image": f"corral:{metadata.version('corral')}",
        "init": True,
        "restart": "on-failure",
        "depends_on": [ROUTER_SERVICE],
        "networks": ["swarm"],
        "volumes": [f"{_relative(scenario_path.parent, out_dir)}:{SCENARIOS_DIR}:ro", f"runs:{RUNS_DIR}"],
    }
    router = {
        "image": f"{ROUTER_IMAGE}:{version}",
        "init": True,
        "restart": "on-failure",
        "networks": ["swarm"],
        "command": router_command(),
    }
    services: dict[str, Any] = {ROUTER_SERVICE: router}
    for name, argv in commands.items():
        service: dict[str, Any] = {"<<": "*corral"}
        if name == "plant":
            service["restart"] = "no"
        if name == "dashboard":
            service["networks"] = ["swarm", "dashboard"]
            service["ports"] = [f"127.0.0.1:{options.DASHBOARD_PORT}:{options.DASHBOARD_PORT}"]
        service["command"] = argv
        services[name] = service
    return {
        "x-corral": common,
        "services": services,
        "networks": {"swarm": {"internal": True}, "dashboard": {}},
        "volumes": {"runs": {}},
    }


# -- YAML: block mappings, flow lists, every string JSON-quoted (valid YAML, unambiguous) ------


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict) and not value:
        return "{}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_scalar(v)}" for k, v in value.items()) + "}"
    return json.dumps(value)


def _flow(items: Sequence[Any], indent: int) -> list[str]:
    """``[a, b, ...]``, wrapped before :data:`WIDTH` with continuation lines under the first item."""
    if not items:
        return ["[]"]
    words = [_scalar(x) for x in items]
    lines, line = [], "[" + words[0]
    for word in words[1:]:
        if indent + len(line) + len(word) + 3 > WIDTH:  # ", " before it and "]" or "," after
            lines.append(line + ",")
            line = " " + word
        else:
            line = f"{line}, {word}"
    return [*lines, line + "]"]


def _block(mapping: dict[str, Any], depth: int) -> list[str]:
    pad = "  " * depth
    lines: list[str] = []
    for key, value in mapping.items():
        if key == "<<":
            lines.append(f"{pad}<<: {value}")  # a merge of an anchor: written as is
        elif isinstance(value, dict) and value and any(isinstance(v, (dict, list)) for v in value.values()):
            lines += [f"{pad}{key}:", *_block(value, depth + 1)]
        elif isinstance(value, list):
            head = f"{pad}{key}: "
            flow = _flow(value, len(head))
            lines += [head + flow[0], *(" " * len(head) + rest for rest in flow[1:])]
        else:
            lines.append(f"{pad}{key}: {_scalar(value)}")
    return lines


def to_yaml(doc: dict[str, Any], *, header: str) -> str:
    """The compose file's text: ``header`` as comments, ``x-corral`` as the anchor
    ``&corral`` that every corral service merges."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += ["x-corral: &corral", *_block(doc["x-corral"], 1), "", "services:"]
    for name, service in doc["services"].items():
        lines += [f"  {name}:", *_block(service, 2)]
    lines += ["", *_block({"networks": doc["networks"]}, 0), "", *_block({"volumes": doc["volumes"]}, 0)]
    return "\n".join(lines) + "\n"


def main(
    scenario: Scenario,
    scenario_path: Path,
    *,
    out: Optional[Path],
    swarm: str,
    clock: str,
    duration_s: Optional[float],
    links: str,
) -> int:
    out_dir = Path.cwd() if out is None else out.absolute().parent
    doc = document(
        scenario, scenario_path, out_dir=out_dir, swarm=swarm, clock=clock, duration_s=duration_s, links=links
    )
    shown = _relative(scenario_path, out_dir).removeprefix("./")
    header = (
        f"{scenario.name} as containers, one per corral process: written by `corral compose {shown}`\n"
        "(corral/commands/compose.py says why each setting; generate it again rather than edit it).\n"
        f"docker-compose up --build   (the dashboard: http://127.0.0.1:{options.DASHBOARD_PORT}/?token=..., "
        "its URL in `docker-compose logs dashboard`)"
    )
    text = to_yaml(doc, header=header)
    if out is None:
        print(text, end="")
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(out)
    return 0

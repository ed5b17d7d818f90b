"""Every Zenoh key expression corral uses, written here and nowhere else.

All keys start with ``corral/<swarm>/``; the swarm id lets several runs share one Zenoh
network. The same strings name the channels of MCAP recordings.
"""

from __future__ import annotations

ROOT = "corral"


def prefix(swarm: str) -> str:
    return f"{ROOT}/{swarm}"


def uav(uav_id: int, kind: str) -> str:
    """``uav/<i>/<kind>`` (kind: state, share, cmd), relative to the swarm: how the run's
    rejection counts name a UAV's keys."""
    return f"uav/{uav_id}/{kind}"


CONFIG = "config"  # the configuration's key relative to the swarm


def state(swarm: str, uav_id: int) -> str:
    """Plant -> agent i, recorder: :class:`corral.messages.State` (the supervisor and the
    dashboard ask :func:`plant_states` instead of subscribing)."""
    return f"{ROOT}/{swarm}/{uav(uav_id, 'state')}"


def share(swarm: str, uav_id: int) -> str:
    """Agent i -> its out-neighbours, dashboard, recorder: :class:`corral.messages.Share`."""
    return f"{ROOT}/{swarm}/{uav(uav_id, 'share')}"


def cmd(swarm: str, uav_id: int) -> str:
    """Agent i -> plant, recorder: :data:`corral.messages.Command`."""
    return f"{ROOT}/{swarm}/{uav(uav_id, 'cmd')}"


def config(swarm: str) -> str:
    """Supervisor -> everyone: the versioned configuration."""
    return f"{ROOT}/{swarm}/{CONFIG}"


def edit(swarm: str) -> str:
    """Dashboard, CLI -> supervisor: configuration edit requests (a queryable)."""
    return f"{ROOT}/{swarm}/config/edit"


def process_fault(swarm: str) -> str:
    """``corral fault``, the dashboard -> supervisor (a queryable): a fault to inject into one
    of its processes, JSON :class:`corral.messages.ProcessFault` in,
    :class:`corral.messages.ProcessFaultReply` out (:mod:`corral.faults.processes`)."""
    return f"{ROOT}/{swarm}/fault/process"


def link_fault(swarm: str) -> str:
    """``corral link``, the dashboard -> supervisor (a queryable): a live link fault on one
    process's link, JSON :class:`corral.faults.link.LinkFault` in, ``LinkReply`` out; the
    supervisor forwards it to the target's proxy, or starts one and restarts the target
    behind it (:mod:`corral.up.link_faults`)."""
    return f"{ROOT}/{swarm}/fault/link"


def plant_states(swarm: str) -> str:
    """Supervisor -> plant (a queryable): the newest state of every UAV,
    :class:`corral.messages.StateSnapshot`; asked for only when an edit needs positions."""
    return f"{ROOT}/{swarm}/plant/states"


PLANT_END = "plant/end"  # the end-of-run key relative to the swarm (rejection counts)


def plant_tick(swarm: str) -> str:
    """The lead plant shard -> the other shards, once a tick: :class:`corral.messages.PlantTick`."""
    return f"{ROOT}/{swarm}/plant/tick"


def shard_states(swarm: str, shard: int) -> str:
    """Plant shard ``shard`` (1, 2, ...) -> the lead, once a tick: :class:`corral.messages.ShardStates`."""
    return f"{ROOT}/{swarm}/plant/shard/{shard}/states"


def plant_end(swarm: str) -> str:
    """Plant -> everyone, once at the normal end of its run: :class:`corral.messages.PlantEnd`
    (in secure mode only the plant may put it, :mod:`corral.acl`)."""
    return f"{ROOT}/{swarm}/{PLANT_END}"


def run_control(swarm: str) -> str:
    """Supervisor -> plant: :class:`corral.messages.RunControl` (pause / resume)."""
    return f"{ROOT}/{swarm}/run"


def link(swarm: str, target: str) -> str:
    """The supervisor -> the link-fault proxy of ``target`` (``agent/3``, ``plant``; a
    queryable): JSON :class:`corral.faults.link.LinkRequest` in, ``LinkReply`` out."""
    return f"{ROOT}/{swarm}/link/{target}"


def status_name(role: str, ident: str | int) -> str:
    """``status/<role>/<id>``, relative to the swarm (rejection counts)."""
    return f"status/{role}/{ident}"


def status(swarm: str, role: str, ident: str | int) -> str:
    """Each process -> dashboard, about once a second: :class:`corral.messages.Status`."""
    return f"{ROOT}/{swarm}/{status_name(role, ident)}"


def alive(swarm: str, role: str, ident: str | int) -> str:
    """Liveliness token of a running process."""
    return f"{ROOT}/{swarm}/alive/{role}/{ident}"


def wire(swarm: str, from_id: int | str, to_id: int | str) -> str:
    """Liveliness token held by agent ``to_id`` while it is subscribed to ``from_id``'s share
    (``"*"`` for either id: the expression that matches them all)."""
    return f"{ROOT}/{swarm}/wire/{from_id}/{to_id}"


def everything(swarm: str) -> str:
    """Every key of the swarm (the recorder's subscription)."""
    return f"{ROOT}/{swarm}/**"


def relative(swarm: str, key: str) -> str:
    """``key`` without its ``corral/<swarm>/`` prefix (liveliness token names)."""
    return key.removeprefix(f"{ROOT}/{swarm}/")


def split(key: str) -> tuple[str, str] | None:
    """(swarm, the rest) of a ``corral/<swarm>/...`` key, else None."""
    root, _, rest = key.partition("/")
    swarm, _, rest = rest.partition("/")
    return (swarm, rest) if root == ROOT and swarm and rest else None


def parse_alive(name: str) -> tuple[str, str] | None:
    """(role, id) of an ``alive/<role>/<id>`` token (full key or relative name), else None."""
    parts = name.split("/")
    if len(parts) >= 3 and parts[-3] == "alive":
        return parts[-2], parts[-1]
    return None


def parse_wire(name: str) -> tuple[int, int] | None:
    """(from j, to i) of a ``wire/<j>/<i>`` token (full key or relative name), else None."""
    parts = name.split("/")
    if len(parts) >= 3 and parts[-3] == "wire":
        try:
            return int(parts[-2]), int(parts[-1])
        except ValueError:
            return None
    return None


def parse_uav_key(key: str) -> tuple[str, int, str] | None:
    """(swarm, uav id, kind) of a ``corral/<swarm>/uav/<i>/<kind>`` key, else None."""
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[2] != "uav":
        return None
    try:
        return parts[1], int(parts[3]), parts[4]
    except ValueError:
        return None

"""The access-control list of a secure swarm (``corral up --secure``), generated from the
scenario: pure code, every key string from :mod:`corral.keys`, plain dicts out.

Each process is a Zenoh user of its own (``<role>-<id>``: ``supervisor-0``, ``plant-0``,
``agent-<i>``, ``recorder-0``, ``dashboard-0``, ``edit-0`` for ``corral edit``), and the
router applies :func:`access_control` (its ``access_control`` config) with
``default_permission: "deny"``. A rule names, for one user, the messages it may send to the
router (``ingress``) or receive from it (``egress``) on the listed keys:

- agent i puts only ``uav/<i>/share``, ``uav/<i>/cmd`` and ``status/agent/<i>``; holds only
  ``alive/agent/<i>`` and ``wire/<j>/<i>`` (any UAV j: an edit can give it any in-neighbour);
  subscribes to (and receives) its state ``uav/<i>/state``, the others' ``uav/<j>/share``,
  ``config``, and the plant's ``plant/end`` and ``status/plant/0`` and its token
  ``alive/plant/0`` (started by hand it leaves with the plant, :mod:`corral.plant_presence`);
  queries ``config``;
- the plant puts only ``uav/<i>/state`` (every UAV), ``status/plant/0`` and ``plant/end``
  (the one process that may end the run for those started by hand); holds
  ``alive/plant/0``; subscribes to every ``uav/<i>/cmd``, ``config`` and ``run``, and to the
  agents' ``alive/agent/*`` tokens and the recorder's ``alive/recorder/0``; declares the
  ``plant/states`` queryable and replies there;
- the supervisor puts ``config``, ``run`` and ``status/supervisor/0``; holds
  ``alive/supervisor/0``; declares the ``config``, ``config/edit``, ``fault/process`` and
  ``fault/link`` queryables and is the only one that may reply on them (``fault/link``
  refuses in a secure run); queries ``plant/states``;
- the recorder subscribes to ``corral/<swarm>/**`` (it records everything) and to the
  plant's token ``alive/plant/0``, and holds ``alive/recorder/0``;
- the dashboard subscribes to ``config``, ``status/*/*`` and ``plant/end``, to the liveliness tokens
  ``alive/*/*`` and ``wire/*/*``, queries ``config``, ``plant/states``, ``config/edit``
  (its edits), ``fault/process`` and ``fault/link``, puts ``status/dashboard/0`` and holds
  ``alive/dashboard/0``;
- ``corral edit``, ``corral fault`` and ``corral link`` (user ``edit-0``) only query
  ``config/edit``, ``fault/process`` and ``fault/link``;
- with a ROS 2 bridge (:class:`Ros2Access`: ``corral up --secure --ros2 [DOMAIN]``), two more
  users. ``ros2-0``, the bridge, reads as a tool does (subscribes to ``config``, queries
  ``config`` and ``plant/states``, and started by hand watches the plant as the recorder does), holds
  ``alive/ros2/0``, and in rmw_zenoh's keyspace of its domain only (:mod:`corral.ros2.keys`) puts on
  ``<domain>/**``, declares and replies on its services' queryables under ``<domain>/corral/**`` and holds
  ``@ros2_lv/<domain>/**`` tokens; it queries ``config/edit`` only when the run grants it edits
  (``--ros2-edits``). ``ros2-node-0``, the login of the ROS 2 machines' sessions, may do anything in
  that domain's keyspace (``<domain>/**``, ``@ros2_lv/<domain>/**``) and nothing under
  ``corral/<swarm>/``: edits from ROS 2 reach the swarm only through the bridge.

Everything else is denied: a put by agent 1 on ``uav/2/cmd`` stops at the router.
:func:`allows` evaluates the list for one message (the unit tests use it), with Zenoh's
rule: a rule applies when its key expression includes the message's.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple, Optional

from corral import keys

Principal = tuple[str, str]  # (role, id)
TOOLS: tuple[Principal, ...] = (
    ("supervisor", "0"),
    ("plant", "0"),
    ("recorder", "0"),
    ("dashboard", "0"),
    ("edit", "0"),
)


ROS2: tuple[Principal, ...] = (("ros2", "0"), ("ros2-node", "0"))  # the bridge; the ROS 2 machines' sessions


class Ros2Access(NamedTuple):
    """A secure swarm's ROS 2 bridge: its ROS domain, and whether it may send edits on."""

    domain: int
    edits: bool = False


def principals(ids: Iterable[int], ros2: Optional[Ros2Access] = None) -> list[Principal]:
    """Every process of a swarm of UAVs ``ids`` that gets credentials of its own (with
    ``ros2``: the bridge and the ROS 2 machines' login too)."""
    return [TOOLS[0], TOOLS[1], *(("agent", str(i)) for i in ids), *TOOLS[2:], *(ROS2 if ros2 else ())]


def user_name(role: str, ident: str | int) -> str:
    """The Zenoh user name of a process (also its credential file's stem)."""
    return f"{role}-{ident}"


# (messages, flow, key expressions) of one process
Grant = tuple[tuple[str, ...], str, tuple[str, ...]]


def grants(
    swarm: str, ids: Sequence[int], role: str, ident: str | int, ros2: Optional[Ros2Access] = None
) -> list[Grant]:
    """What the process ``role``/``ident`` of a swarm of UAVs ``ids`` may do (see the module
    docstring); an unknown role may do nothing, and so may a ROS 2 role without ``ros2``."""
    s = swarm
    if role in ("ros2", "ros2-node"):
        return [] if ros2 is None else _ros2_grants(swarm, role, ros2)
    put, sub, live = ("put",), ("declare_subscriber",), ("liveliness_token",)
    plant_alive = (keys.alive(s, "plant", 0),)
    watch_plant = [  # a process by hand leaves with the plant (corral.plant_presence): its token
        (("declare_liveliness_subscriber", "liveliness_query"), "ingress", plant_alive),
        (live, "egress", plant_alive),
    ]
    if role == "agent":
        i = int(ident)
        others = [j for j in ids if j != i]
        reads = (
            keys.state(s, i),
            *(keys.share(s, j) for j in others),
            keys.config(s),
            keys.plant_end(s),
            keys.status(s, "plant", 0),
        )
        return [
            (put, "ingress", (keys.share(s, i), keys.cmd(s, i), keys.status(s, "agent", i))),
            (sub, "ingress", reads),
            (put, "egress", reads),
            (("query",), "ingress", (keys.config(s),)),
            (("reply",), "egress", (keys.config(s),)),
            (live, "ingress", (keys.alive(s, "agent", i), *(keys.wire(s, j, i) for j in others))),
            *watch_plant,
        ]
    if role == "plant":
        reads = (*(keys.cmd(s, i) for i in ids), keys.config(s), keys.run_control(s))
        agents_alive = (keys.alive(s, "agent", "*"), keys.alive(s, "recorder", 0))  # (tick 0 waits for them)
        return [
            (put, "ingress", (*(keys.state(s, i) for i in ids), keys.status(s, "plant", 0), keys.plant_end(s))),
            (sub, "ingress", reads),
            (put, "egress", reads),
            (("declare_queryable", "reply"), "ingress", (keys.plant_states(s),)),
            (("query",), "egress", (keys.plant_states(s),)),
            (("declare_liveliness_subscriber", "liveliness_query"), "ingress", agents_alive),
            (live, "egress", agents_alive),
            (live, "ingress", (keys.alive(s, "plant", 0),)),
        ]
    if role == "supervisor":
        served = (keys.config(s), keys.edit(s), keys.process_fault(s), keys.link_fault(s))
        return [
            (put, "ingress", (keys.config(s), keys.run_control(s), keys.status(s, "supervisor", 0))),
            (("declare_queryable", "reply"), "ingress", served),
            (("query",), "egress", served),
            (("query",), "ingress", (keys.plant_states(s),)),
            (("reply",), "egress", (keys.plant_states(s),)),
            (live, "ingress", (keys.alive(s, "supervisor", 0),)),
        ]
    if role == "recorder":
        return [
            (sub, "ingress", (keys.everything(s),)),
            (put, "egress", (keys.everything(s),)),
            (live, "ingress", (keys.alive(s, "recorder", 0),)),
            *watch_plant,
        ]
    if role == "dashboard":
        reads = (keys.config(s), keys.status(s, "*", "*"), keys.plant_end(s))
        tokens = (keys.alive(s, "*", "*"), keys.wire(s, "*", "*"))
        asks = (keys.config(s), keys.plant_states(s), keys.edit(s), keys.process_fault(s), keys.link_fault(s))
        return [
            (sub, "ingress", reads),
            (put, "egress", reads),
            (("declare_liveliness_subscriber", "liveliness_query"), "ingress", tokens),
            (live, "egress", tokens),
            (("query",), "ingress", asks),
            (("reply",), "egress", asks),
            (put, "ingress", (keys.status(s, "dashboard", 0),)),
            (live, "ingress", (keys.alive(s, "dashboard", 0),)),
        ]
    if role == "edit":  # corral edit and corral fault
        asks = (keys.edit(s), keys.process_fault(s), keys.link_fault(s))
        return [(("query",), "ingress", asks), (("reply",), "egress", asks)]
    return []


def _ros2_grants(swarm: str, role: str, ros2: Ros2Access) -> list[Grant]:
    """The bridge's (``ros2``) and the ROS 2 machines' (``ros2-node``) rules (module docstring)."""
    domain_keys, graph = (f"{ros2.domain}/**",), (f"@ros2_lv/{ros2.domain}/**",)
    live = ("liveliness_token",)
    if role == "ros2-node":
        everything = ("put", "delete", "declare_subscriber", "query", "declare_queryable", "reply")
        tokens = (*live, "declare_liveliness_subscriber", "liveliness_query")
        return [(everything, flow, domain_keys) for flow in ("ingress", "egress")] + [
            (tokens, flow, graph) for flow in ("ingress", "egress")
        ]
    s = swarm
    plant = (keys.plant_end(s), keys.status(s, "plant", 0))
    asks = (keys.config(s), keys.plant_states(s), *((keys.edit(s),) if ros2.edits else ()))
    plant_alive = (keys.alive(s, "plant", 0),)
    services = (f"{ros2.domain}/corral/**",)
    return [
        (("declare_subscriber",), "ingress", (keys.config(s), *plant)),
        (("put",), "egress", (keys.config(s), *plant)),
        (("query",), "ingress", asks),
        (("reply",), "egress", asks),
        (live, "ingress", (keys.alive(s, "ros2", 0),)),
        (("declare_liveliness_subscriber", "liveliness_query"), "ingress", plant_alive),
        (live, "egress", plant_alive),
        (("put",), "ingress", domain_keys),
        (("declare_queryable", "reply"), "ingress", services),
        (("query",), "egress", services),
        (live, "ingress", graph),
        (("declare_subscriber", "declare_queryable"), "egress", domain_keys),  # (its publishers' matching)
    ]


def with_matching(swarm: str, granted: list[Grant]) -> list[Grant]:
    """``granted`` and, for a process that puts or queries anything, the declarations of
    the swarm's subscribers and queryables coming to it (``egress``, on ``corral/<swarm>/**``:
    the declared expression may be a wildcard, ``**`` for the recorder, ``status/*/*`` for
    the dashboard, and a rule must include it). A Zenoh publisher sends only once it has
    heard of a matching subscriber (write-side filtering; without these a publisher
    declared before its subscribers never sends, measured). They tell a process who
    listens, never what anyone says."""
    if any(flow == "ingress" and {"put", "query"} & set(messages) for messages, flow, _ in granted):
        return [*granted, (("declare_subscriber", "declare_queryable"), "egress", (keys.everything(swarm),))]
    return list(granted)


def access_control(swarm: str, ids: Sequence[int], ros2: Optional[Ros2Access] = None) -> dict:
    """The router's ``access_control`` config: default deny, one subject per process (its
    user name), one rule per grant, one policy per process."""
    rules, subjects, policies = [], [], []
    for role, ident in principals(ids, ros2):
        user = user_name(role, ident)
        mine = []
        granted = grants(swarm, ids, role, ident, ros2)
        if role != "ros2-node":  # (it has nothing under corral/<swarm>/, not even declarations)
            granted = with_matching(swarm, granted)
        for n, (messages, flow, key_exprs) in enumerate(granted):
            rule_id = f"{user}/{n}"
            rules.append(
                {
                    "id": rule_id,
                    "messages": list(messages),
                    "flows": [flow],
                    "permission": "allow",
                    "key_exprs": list(key_exprs),
                }
            )
            mine.append(rule_id)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"id": user, "rules": mine, "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def includes(outer: str, inner: str) -> bool:
    """Whether key expression ``outer`` includes ``inner`` (every key ``inner`` matches,
    ``outer`` matches), for the chunk wildcards ``*`` and ``**``."""
    return _includes(outer.split("/"), inner.split("/"))


def _includes(outer: list[str], inner: list[str]) -> bool:
    if not outer:
        return not inner
    head, rest = outer[0], outer[1:]
    if head == "**":
        return any(_includes(rest, inner[k:]) for k in range(len(inner) + 1))
    if not inner or inner[0] == "**":
        return False
    return (head == "*" or head == inner[0]) and _includes(rest, inner[1:])


def allows(acl: dict, user: str, message: str, flow: str, key: str) -> bool:
    """Whether ``acl`` lets ``user`` send (``ingress``) or receive (``egress``) ``message``
    on ``key``: an allow rule of one of its policies applies (no rule here denies)."""
    subjects = {s["id"] for s in acl["subjects"] if user in s.get("usernames", ())}
    rules = {r["id"]: r for r in acl["rules"]}
    for policy in acl["policies"]:
        if not subjects.intersection(policy["subjects"]):
            continue
        for rule_id in policy["rules"]:
            r = rules[rule_id]
            if (
                r["permission"] == "allow"
                and message in r["messages"]
                and flow in r["flows"]
                and any(includes(k, key) for k in r["key_exprs"])
            ):
                return True
    return acl["default_permission"] == "allow"

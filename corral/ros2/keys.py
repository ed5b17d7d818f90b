"""rmw_zenoh's key expressions, written here and nowhere else: what ``corral ros2``
(:mod:`corral.ros2.process`) declares so that a ROS 2 machine running
``RMW_IMPLEMENTATION=rmw_zenoh_cpp`` sees the swarm. Pure (strings only).

These keys are not corral's own (:mod:`corral.keys` holds those, all under
``corral/<swarm>/``): they are ROS 2's, in the keyspace rmw_zenoh defines, so they live in
a module of their own. The formats are rmw_zenoh's, from ros2/rmw_zenoh ``docs/design.md``
("Topic and Service name mapping to Zenoh key expressions", "Graph Cache") and
``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` (``TopicInfo``, ``Entity``,
``mangle_name``, ``qos_to_keyexpr``), with the defaults of ``rmw_zenoh_cpp/src/detail/qos.cpp``:

- a topic's data key ``<domain>/<topic without its leading slash>/<DDS type name>/<type hash>``,
  the type as DDS names it (``geometry_msgs::msg::dds_::PoseStamped_``) and the hash
  ``RIHS01_<sha256 hex>`` (REP 2011); a service's queryable is on the same key of its name,
  its service type and that type's hash (``0/corral/edit/corral_msgs::srv::dds_::Edit_/RIHS01_...``);
- a node's liveliness token ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<name>``,
  a publisher's ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/MP/<enclave>/<namespace>/<node name>``
  ``/<topic>/<type>/<hash>/<qos>``, a service server's the same with kind ``SS``, the
  service's name, and its type without ``_Request_`` / ``_Response_`` (``corral_msgs::srv::dds_::Edit_``),
  every name *mangled*: each ``/`` replaced by ``%`` (an empty enclave or the root
  namespace ``/`` is ``%``);
- the QoS as ``qos_to_keyexpr`` writes it: ``reliability:durability:history,depth:deadline
  s,ns:lifespan s,ns:liveliness,lease s,lease ns``, each field empty where it is
  rmw_zenoh's default (reliable, volatile, keep last 42, infinite durations, automatic).
"""

from __future__ import annotations

import re

import msgspec

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SERVICE = "NN", "MP", "SS"  # entity kinds (subscriptions "MS" and clients "SC" are not declared)
SLASH = "%"  # what a '/' becomes in a token's names
DEFAULT_DOMAIN = 0  # ROS_DOMAIN_ID's default
RATE_HZ = 10.0  # plant/states queries a second of wall time while watched (1.8 % of a core; bench/ros2_cost.py)

# RMW's enum values (rmw/types.h), as qos_to_keyexpr prints them
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1
DEFAULT_DEPTH = 42  # rmw_zenoh's depth when none is asked


class Qos(msgspec.Struct, frozen=True):
    """The QoS a publisher offers (durations all infinite, liveliness automatic: the only
    ones rmw_zenoh implements)."""

    depth: int = DEFAULT_DEPTH
    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST


def qos_string(qos: Qos) -> str:
    """``qos_to_keyexpr``'s compact form: ``::,10:,:,:,,`` for keep last 10, reliable, volatile."""

    def unless_default(value: int, default: int) -> str:
        return "" if value == default else str(value)

    reliability = unless_default(qos.reliability, RELIABLE)
    durability = unless_default(qos.durability, VOLATILE)
    history = unless_default(qos.history, KEEP_LAST)
    depth = unless_default(qos.depth, DEFAULT_DEPTH)
    return f"{reliability}:{durability}:{history},{depth}:,:,:,,"


def dds_type(msgtype: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """A name as one chunk of a token: every ``/`` a ``%`` (``/`` -> ``%``, '' -> ``%``)."""
    return name.replace("/", SLASH) or SLASH


def data_key(domain: int, topic: str, msgtype: str, type_hash: str) -> str:
    """The key a topic's messages are put on:
    ``0/corral/uav_1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_...``."""
    return f"{domain}/{topic.strip('/')}/{dds_type(msgtype)}/{type_hash}"


def node_token(domain: int, zid: str, node_id: int, name: str, namespace: str = "/", enclave: str = "/") -> str:
    """A node's liveliness token (kind ``NN``; its entity id is its node id)."""
    head = f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{node_id}/{NODE}"
    return f"{head}/{mangle(enclave)}/{mangle(namespace)}/{mangle(name)}"


def publisher_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node_name: str,
    topic: str,
    msgtype: str,
    type_hash: str,
    qos: Qos,
    namespace: str = "/",
    enclave: str = "/",
) -> str:
    """A publisher's liveliness token (kind ``MP``), its topic the fully qualified name."""
    head = f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{entity_id}/{PUBLISHER}"
    node = f"{mangle(enclave)}/{mangle(namespace)}/{mangle(node_name)}"
    return f"{head}/{node}/{mangle(topic)}/{dds_type(msgtype)}/{type_hash}/{qos_string(qos)}"


def service_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node_name: str,
    service: str,
    srvtype: str,
    type_hash: str,
    qos: Qos,
    namespace: str = "/",
    enclave: str = "/",
) -> str:
    """A service server's liveliness token (kind ``SS``): ``service`` its fully qualified
    name, ``srvtype`` the service type (``corral_msgs/srv/Edit``), ``type_hash`` the
    service type's (``ServiceData::make`` in ``rmw_service_data.cpp``)."""
    head = f"{ADMIN_SPACE}/{domain}/{zid}/{node_id}/{entity_id}/{SERVICE}"
    node = f"{mangle(enclave)}/{mangle(namespace)}/{mangle(node_name)}"
    return f"{head}/{node}/{mangle(service)}/{dds_type(srvtype)}/{type_hash}/{qos_string(qos)}"


def liveliness_everything(domain: int) -> str:
    """Every graph token of a domain (what rmw_zenoh subscribes to at start)."""
    return f"{ADMIN_SPACE}/{domain}/**"


_NOT_IN_NAME = re.compile(r"[^A-Za-z0-9_]")


def node_name(swarm: str) -> str:
    """The bridge's ROS 2 node name for a swarm id: ``corral_`` and the id with what a ROS
    name may not hold (``-``, ``.``) as ``_`` (``paper-sim-3fa2c1`` -> ``corral_paper_sim_3fa2c1``)."""
    return "corral_" + _NOT_IN_NAME.sub("_", swarm)

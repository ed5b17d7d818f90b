"""ROS 2 over Fast DDS (Jazzy's default RMW, rmw_fastrtps_cpp) confined to loopback, for the
tests' rclpy processes: :func:`ros2_env` is the environment to start them with, and
:func:`assert_loopback_only` checks, while they run, that every UDP socket they hold is bound
to 127.0.0.1 (what ``ss -uanp`` lists for their PIDs, read from ``/proc``).

Fast DDS by default binds every interface and multicasts discovery on each (this machine has
eth0 too). The profile written here gives each participant one UDPv4 transport whose
interface whitelist is 127.0.0.1, no built-in transports (no shared memory, no default UDP),
and unicast-only discovery: its metatraffic locator and initial peers are 127.0.0.1 (up to 32
participants per domain on the host), so there is no multicast socket at all.

Two facts of Jazzy's stack this relies on (found by checking the sockets):

- Fast DDS 2.14 (Jazzy's) reads the profile from ``FASTRTPS_DEFAULT_PROFILES_FILE``;
  ``FASTDDS_DEFAULT_PROFILES_FILE`` is Fast DDS 3's name (both are set).
- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` must NOT be set with it: rmw_fastrtps_cpp then
  appends its own shared-memory transport and a UDPv4 transport without a whitelist to the
  profile's, which binds 0.0.0.0 and eth0's address. ``SYSTEM_DEFAULT`` leaves the profile
  alone, so it is set (over whatever the caller's environment says).

Each test passes its own ``domain_id`` (tests run in parallel under xdist; a domain's ports
are 7400 + 250 * id): grep ``ros2_env(`` for the ones taken.
"""

from __future__ import annotations

import os
import socket
import struct
from collections.abc import Iterable, Mapping
from pathlib import Path

LOOPBACK = "127.0.0.1"
RMW = "rmw_fastrtps_cpp"
MAX_PARTICIPANTS = 32  # per domain on the host: the initial peers' port range

PROFILE = f"""\
<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udpv4</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>{LOOPBACK}</address></interfaceWhiteList>
      <maxInitialPeersRange>{MAX_PARTICIPANTS}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="loopback_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>loopback_udpv4</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>{LOOPBACK}</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>{LOOPBACK}</address></udpv4></locator>
        </initialPeersList>
      </builtin>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>{LOOPBACK}</address></udpv4></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
"""


def ros2_env(tmp_path: Path, domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment (``base``, default ``os.environ``, with these set) for an rclpy process
    on Fast DDS confined to loopback in ROS domain ``domain_id``, its logs in ``tmp_path``:
    the profile (written to ``tmp_path/fastdds-loopback.xml``) through both profile
    variables, ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` (the module docstring says why
    not LOCALHOST), ``ROS_DOMAIN_ID``, ``ROS_LOG_DIR``, ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``;
    ``ROS_STATIC_PEERS`` and ``ROS_LOCALHOST_ONLY`` removed."""
    if not 0 <= domain_id <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..232 for Fast DDS's ports, got {domain_id}")
    profile = Path(tmp_path) / "fastdds-loopback.xml"
    profile.write_text(PROFILE)
    logs = Path(tmp_path) / "ros-log"
    logs.mkdir(exist_ok=True)
    env = dict(os.environ if base is None else base)
    for name in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(name, None)
    env.update(
        RMW_IMPLEMENTATION=RMW,
        FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
        FASTDDS_DEFAULT_PROFILES_FILE=str(profile),
        ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT",
        ROS_DOMAIN_ID=str(domain_id),
        ROS_LOG_DIR=str(logs),
    )
    return env


def _address(hex_address: str) -> str:
    """``/proc/net/udp``'s ``0100007F`` (and udp6's 32 digits), each 32-bit word in host order, as text."""
    words = [struct.pack("=I", int(hex_address[i : i + 8], 16)) for i in range(0, len(hex_address), 8)]
    raw = b"".join(words)
    return socket.inet_ntop(socket.AF_INET if len(raw) == 4 else socket.AF_INET6, raw)


def udp_sockets(pid: int) -> list[tuple[str, int]]:
    """The local (address, port) of every UDP socket (IPv4 and IPv6) process ``pid`` holds."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # (closed meanwhile)
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    found = []
    for table in ("udp", "udp6"):
        lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        for fields in (line.split() for line in lines):
            if fields[9] in inodes:
                address, port = fields[1].split(":")
                found.append((_address(address), int(port, 16)))
    return sorted(found)


def assert_loopback_only(pids: Iterable[int]) -> dict[int, list[tuple[str, int]]]:
    """Every UDP socket of every process in ``pids`` is bound to 127.0.0.1 (none to 0.0.0.0,
    ::, another interface's address or a multicast group), and each holds at least one (a
    DDS participant that opened nothing is not confined, it is not there); returns them."""
    held = {pid: udp_sockets(pid) for pid in pids}
    for pid, sockets in held.items():
        assert sockets, f"process {pid} holds no UDP socket: no DDS participant to check"
        outside = [s for s in sockets if s[0] != LOOPBACK]
        assert outside == [], f"process {pid} has UDP sockets off loopback: {outside} (all: {sockets})"
    return held


def loopback_env(tmp: Path, domain: int) -> dict[str, str]:
    """:func:`ros2_env` of ``os.environ`` in ``tmp`` (made if need be), for ROS domain ``domain``."""
    Path(tmp).mkdir(parents=True, exist_ok=True)
    return ros2_env(Path(tmp), domain)


def domain_ports(domain: int) -> range:
    """The UDP ports of ROS domain ``domain`` (the RTPS well-known ports: 7400 + 250 d, the
    next 250 for its participants)."""
    base = 7400 + 250 * domain
    return range(base, base + 250)


def dds_sockets(pid: int, domain: int) -> set[tuple[str, int]]:
    """The (address, port) of each UDP socket process ``pid`` has bound in ``domain``'s ports."""
    return {s for s in udp_sockets(pid) if s[1] in domain_ports(domain)}

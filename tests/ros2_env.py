"""The environment of a test's (or a bench's) ROS 2 processes: DDS confined to loopback.

Fast DDS by default finds its peers by multicast on every interface; a test's node must
neither be seen from nor see the network. :func:`loopback_env` gives a Fast DDS profile
whose only transport is UDPv4 on 127.0.0.1 (the builtin transports, shared memory among
them, off), ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the test's own ``ROS_DOMAIN_ID``
(tests run in parallel) and ``ROS_LOG_DIR`` in its tmp folder. The profile is named in
``FASTRTPS_DEFAULT_PROFILES_FILE``, the variable Fast DDS 2.x reads (Jazzy's 2.14: it never
opens a file named in ``FASTDDS_DEFAULT_PROFILES_FILE``), and in that one too, Fast DDS 3's.

:func:`dds_sockets` lists what a process has bound in a domain's ports, so that a test can
check that the profile took (without it, Fast DDS binds them on 0.0.0.0).
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>corral_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="corral_loopback" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>corral_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def loopback_env(tmp: Path, domain: int) -> dict[str, str]:
    """``os.environ`` with DDS confined to 127.0.0.1 in ROS domain ``domain`` (the module
    docstring); the profile and the ROS logs go into ``tmp``."""
    tmp.mkdir(parents=True, exist_ok=True)
    profile = tmp / "fastdds-loopback.xml"
    profile.write_text(PROFILE)
    (tmp / "ros-log").mkdir(exist_ok=True)
    return os.environ | {
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile),
        "FASTDDS_DEFAULT_PROFILES_FILE": str(profile),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": str(domain),
        "ROS_LOG_DIR": str(tmp / "ros-log"),
    }


def domain_ports(domain: int) -> range:
    """The UDP ports of ROS domain ``domain`` (the RTPS well-known ports: 7400 + 250 d, the
    next 250 for its participants)."""
    base = 7400 + 250 * domain
    return range(base, base + 250)


def _udp_table() -> dict[int, tuple[str, int]]:
    """This network namespace's UDP sockets: inode -> (local address, port)."""
    out = {}
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        address, port = fields[1].split(":")
        dotted = ".".join(str(b) for b in reversed(bytes.fromhex(address)))
        out[int(fields[9])] = (dotted, int(port, 16))
    return out


def dds_sockets(pid: int, domain: int) -> set[tuple[str, int]]:
    """The (address, port) of each UDP socket process ``pid`` has bound in ``domain``'s ports."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    ports = domain_ports(domain)
    return {addr for inode, addr in _udp_table().items() if inode in inodes and addr[1] in ports}

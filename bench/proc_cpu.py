"""CPU time from Linux's /proc, for the benches: a process's (user + system, every thread)
and what the machine's cores did (``/proc/stat``'s first line), in clock ticks of
``SC_CLK_TCK`` (10 ms here)."""

from __future__ import annotations

import os
from pathlib import Path

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def stat_cpu_s(stat: str) -> float:
    """The CPU time, s, of the process whose ``/proc/<pid>/stat`` text is ``stat``: utime
    plus stime (fields 14 and 15 of proc(5), counted after the command's closing paren)."""
    rest = stat.rsplit(")", 1)[1].split()
    return (int(rest[11]) + int(rest[12])) * TICK_S


def process_cpu_s(pid: int) -> float:
    """Process ``pid``'s CPU time so far, s."""
    return stat_cpu_s(Path(f"/proc/{pid}/stat").read_text())


def machine_ticks() -> list[int]:
    """The machine's cores so far, in clock ticks: user nice system idle iowait irq softirq steal."""
    return [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]

"""Scenario generator for benchmarks: N UAVs in a ring with chords, a turning circle formation.

``swarm_toml(n)`` returns the TOML text of a scenario with ``n`` UAVs spread on a grid near
the floor, references above them, a weighted ring plus chords k -> k + n/3, a circle
offset, and a box that holds them all, at the clock of ``topologies/paper-sim.toml``
unless told otherwise. ``run_sim`` and ``start_up`` run ``corral sim`` and ``corral up`` on
such a file as the benches do.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_sim(scenario: Path, *, duration_s: float, summary: Path, plant: str = "mujoco") -> dict:
    """``corral sim SCENARIO`` to its end; its summary."""
    argv = [sys.executable, "-m", "corral", "sim", str(scenario), "--plant", plant, "--duration", str(duration_s)]
    subprocess.run([*argv, "--summary", str(summary), "--quiet"], cwd=ROOT, check=True, capture_output=True)
    return json.loads(summary.read_text())


def start_up(
    scenario: Path, *, clock: str, duration_s: float, run_dir: Path, summary: Path, flags=()
) -> subprocess.Popen:
    """``corral up SCENARIO`` in the background, from the repository (output discarded,
    stderr piped); ``flags``: more of its flags, e.g. ``["--headless"]``."""
    argv = [sys.executable, "-m", "corral", "up", str(scenario), "--clock", clock, "--duration", str(duration_s)]
    argv += ["--run-dir", str(run_dir), "--summary", str(summary), *flags]
    return subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def swarm_toml(n: int, *, physics_dt_s: float = 0.001, control_rate_hz: float = 250.0, duration_s: float = 10.0) -> str:
    side = math.ceil(math.sqrt(n))
    half = 0.6 * side + 2.0
    lines = [
        f'name = "bench-{n}"',
        f"duration_s = {duration_s}",
        "[clock]",
        f"physics_dt_s = {physics_dt_s}",
        f"control_rate_hz = {control_rate_hz}",
        "[box]",
        f"x = [{-half}, {half}]",
        f"y = [{-half}, {half}]",
        "z = [0.0, 4.0]",
    ]
    for k in range(n):
        x, y = 1.2 * (k % side - (side - 1) / 2), 1.2 * (k // side - (side - 1) / 2)
        phase = 2 * math.pi * k / n
        lines += [
            "[[uav]]",
            f"id = {k + 1}",
            f"position = [{x + math.cos(phase)!r}, {y + math.sin(phase)!r}, 0.3]",
            f'offset = {{ kind = "circle", radius = 1.0, rate = 0.2, phase = {phase!r} }}',
            f"reference = [{x / half!r}, {y / half!r}, {0.5 + 0.5 * (k % 3) / 3!r}]",
        ]
    edges = {(k, (k + 1) % n): 1.0 for k in range(n)}
    if n > 3:
        edges.update({(k, (k + n // 3) % n): 0.5 for k in range(0, n, 2)})
    for (j, i), w in edges.items():
        if i != j:
            lines += ["[[edge]]", f"from = {j + 1}", f"to = {i + 1}", f"weight = {w}"]
    return "\n".join(lines) + "\n"

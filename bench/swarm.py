"""Scenarios for benchmarks: ``corral new``'s (:mod:`corral.new_scenario`), N UAVs in a ring
with chords, a turning circle formation.

``swarm_toml(n)`` returns the TOML text of a scenario with ``n`` UAVs spread on a grid near
the floor, references above them, a weighted ring plus chords k -> k + n/3, a circle
offset, and a box that holds them all, at the given rates. ``run_sim`` and ``start_up`` run
``corral sim`` and ``corral up`` on such a file as the benches do.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from corral.new_scenario import scenario_text  # noqa: E402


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


def swarm_toml(
    n: int,
    *,
    physics_dt_s: float = 0.001,
    control_rate_hz: float = 250.0,
    duration_s: float = 10.0,
    share_delay_ticks: int = 0,
) -> str:
    """``corral new N`` (ring with chords, circle offsets) at these rates, named ``bench-N``."""
    return scenario_text(
        n,
        name=f"bench-{n}",
        duration_s=duration_s,
        control_rate_hz=control_rate_hz,
        physics_dt_s=physics_dt_s,
        share_delay_ticks=share_delay_ticks,
    )

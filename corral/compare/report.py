"""What ``corral compare`` prints and draws of its flights (:class:`corral.compare.flights.Row`).

- :func:`table`: one line per law: the scenarios flown, how many failed (a flip, a
  violation, a ground contact or a failure of the law: :mod:`corral.verdict`), in how many
  beta left the box (and the violations in all), the flips and ground contacts, how many
  reached consensus and the median time, the minimum margin to the walls (the least over the
  scenarios, and the median), the control effort (the median of the largest thrust
  commanded, of the motors' total, and of the time a bound cut the command), the law's
  failures and the longest failsafe;
- :func:`verdict`: the last line, which laws failed which share of the scenarios, and how;
- :func:`figure`: the distribution of the minimum margin per law (each scenario a dot, with
  its box), the walls at 0.

Rows that could not be flown (their scenario or law does not load) count as failed and are
named on their own lines.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Optional

from corral.compare.flights import Row


def _median(values: Sequence[float]) -> Optional[float]:
    return statistics.median(values) if values else None


def _num(x: Optional[float], fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _name(law: str) -> str:
    from corral.sim.check import law_name

    return law_name(law)


def laws_of(rows: list[Row]) -> list[str]:
    """The laws, in the order first flown."""
    return list(dict.fromkeys(r.law for r in rows))


HEAD = (
    "law",
    "flown",
    "failed",
    "left box",
    "violations",
    "flips",
    "contacts",
    "consensus",
    "median t s",
    "min margin m",
    "median margin m",
    "peak thrust",
    "saturated s",
    "law faults",
    "failsafe s",
)


def law_line(law: str, rows: list[Row]) -> list[str]:
    """One law's cells of :data:`HEAD`."""
    flown = [r for r in rows if r.error is None]
    margins = [r.min_margin_m for r in flown if r.min_margin_m is not None]
    times = [r.time_to_consensus_s for r in flown if r.time_to_consensus_s is not None]
    thrust = _median([r.peak_thrust_fraction for r in flown])
    return [
        _name(law),
        str(len(rows)),
        str(sum(r.failed for r in rows)),
        str(sum(r.violations > 0 for r in flown)),
        str(sum(r.violations for r in flown)),
        str(sum(r.flips for r in flown)),
        str(sum(r.contacts for r in flown)),
        f"{len(times)}/{len(flown)}",
        _num(_median(times), ".2f"),
        _num(min(margins) if margins else None, ".3f"),
        _num(_median(margins), ".3f"),
        "-" if thrust is None else f"{thrust:.0%}",
        _num(_median([r.saturated_s for r in flown]), ".2f"),
        str(sum(r.law_faults for r in flown)),
        _num(max((r.failsafe_s for r in flown), default=None), ".2f"),
    ]


def table(rows: list[Row]) -> str:
    """The comparison, a line per law (and a line per flight that could not be made)."""
    from corral.sweeps.table import columns

    lines = [law_line(law, [r for r in rows if r.law == law]) for law in laws_of(rows)]
    out = columns(HEAD, lines)
    errors = [f"not flown: {r.scenario} with {_name(r.law)}: {r.error}" for r in rows if r.error is not None]
    return "\n".join([out, *errors])


def failed_laws(rows: list[Row]) -> list[str]:
    """The laws that failed some scenario."""
    return [law for law in laws_of(rows) if any(r.failed for r in rows if r.law == law)]


def _how(rows: list[Row]) -> str:
    kinds = [
        ("beta left the box", sum(r.violations > 0 for r in rows)),
        ("a UAV flipped", sum(r.flips > 0 for r in rows)),
        ("a ground contact", sum(r.contacts > 0 for r in rows)),
        ("the law failed", sum(r.law_faults > 0 for r in rows)),
        ("not flown", sum(r.error is not None for r in rows)),
    ]
    return ", ".join(f"{what} in {n}" for what, n in kinds if n)


def verdict(rows: list[Row]) -> str:
    """The last line: ``compare: ok: ...`` or ``compare: FAILED: ...``, each law's failures."""
    parts = []
    for law in laws_of(rows):
        mine = [r for r in rows if r.law == law]
        bad = [r for r in mine if r.failed]
        if bad:
            parts.append(f"{_name(law)} failed {len(bad)} of {len(mine)} scenarios ({_how(bad)})")
        else:
            parts.append(f"{_name(law)} failed none of {len(mine)}")
    return f"compare: {'FAILED' if failed_laws(rows) else 'ok'}: " + "; ".join(parts)


def figure(rows: list[Row], title: str):
    """The minimum margin per law: a box per law and a dot per scenario (jittered), the
    walls at 0; a flight that left the box is below it."""
    import matplotlib.pyplot as plt
    import numpy as np

    laws = laws_of(rows)
    data = [[r.min_margin_m for r in rows if r.law == law and r.min_margin_m is not None] for law in laws]
    fig, ax = plt.subplots(figsize=(max(4.5, 1.8 * len(laws) + 2.0), 4.2))
    ax.axhline(0.0, color="tab:red", linewidth=1.5, label="the walls (margin 0)")
    ax.boxplot(data, showfliers=False, widths=0.5, medianprops={"color": "tab:orange", "linewidth": 2.0})
    below = [sum(v < 0.0 for v in values) for values in data]
    labels = [f"{_name(law)}\n{n} of {len(v)} left the box" for law, n, v in zip(laws, below, data)]
    ax.set_xticks(range(1, len(laws) + 1), labels)
    rng = np.random.default_rng(0)
    for k, values in enumerate(data, start=1):
        ax.scatter(k + rng.uniform(-0.15, 0.15, len(values)), values, s=8, alpha=0.5, color="tab:blue")
    ax.set_ylabel("minimum margin of beta to the walls, m")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def plot(rows: list[Row], title: str, path: Path) -> None:
    """Write :func:`figure` to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = figure(rows, title)
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""The paper's figures from a recording (``corral plot RECORDING.mcap --out DIR``).

Reads the states of a recording, its configuration versions (``config``: the edits of a
live run) and the scenario kept in its metadata (the box and the offsets of version 0),
and writes PNG figures with matplotlib (Agg backend, no screen needed):

- ``positions_3d.png``   3D paths of the UAVs and the box (the paper's Figs. 4 and 8)
- ``beta_x.png``, ``beta_y.png``  beta = p - Delta per UAV over time (Figs. 5-6, 9-10)
- ``spread_margin.png``  spread of beta and the minimum margin to the box over time
- ``resilience.png``  only for a run with a lying agent (a scenario's ``[[adversary]]`` or a
  live ``corral fault lie``): per axis, the normals' beta, the liar's own beta and the beta
  it claims (its shares' p-bar, inverse-transformed), and the normals' initial range, which
  W-MSR (``[resilience] f`` >= 1) keeps their consensus inside

beta is computed as the plant and the dashboard compute it (:class:`corral.swarm.SwarmView`):
each state under the offsets of the configuration version it carries, a version's offset
transitions starting at the first state that carries it (the tick the plant adopted it).

Each UAV has its colour in the dashboard's scene (:func:`corral.scene.uav_colour`,
distinct past ten UAVs), and the legend naming them sits right of the axes, in as many
columns as it needs, so that no curve is under it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np

from corral.config import initial_config
from corral.metrics import margin, spread
from corral.offsets import offset_at
from corral.recording import mcap_file
from corral.scenario import ScenarioError, decode
from corral.scene import uav_colour
from corral.swarm import SwarmView
from corral.transform import beta_of


def load_tracks(path: str | Path, records: Optional[list] = None):
    """(scenario, {uav id: (t_s (K,), pos_world_m (K, 3), beta_m (K, 3))}) of a recording,
    beta under the configuration version each state carries (see the module docstring).
    ``records``: the recording's, already read (:func:`plot` reads it once)."""
    meta = mcap_file.metadata(path)
    if not meta.get("scenario"):
        raise ScenarioError(str(path), "metadata.scenario", "the recording carries no scenario")
    scenario = decode(meta["scenario"], source=f"{path} (metadata)")
    view = SwarmView(scenario.ids, initial_config(scenario))
    raw: dict[int, set] = {u.id: set() for u in scenario.uav}  # a set: a re-sent state counts once
    adopted_at_s: dict[int, float] = {}  # version -> time of the first state carrying it
    for r in mcap_file.read(path) if records is None else records:
        if r.kind == "state" and r.uav_id in raw:
            s = r.message
            raw[r.uav_id].add((s.t_s, *s.pos_world_m, s.config_version))
            if s.t_s < adopted_at_s.get(s.config_version, np.inf):
                adopted_at_s[s.config_version] = s.t_s
        elif r.kind == "config":
            view.add_config(r.message)
    for version, t_s in adopted_at_s.items():
        view.adopt(version, t_s)
    tracks = {}
    for uid, rows in raw.items():
        ordered = sorted(rows)
        a = np.asarray([row[:4] for row in ordered], dtype=float).reshape(-1, 4)
        t, pos = a[:, 0], a[:, 1:]
        delta = np.asarray([offset_at(view.offset(uid, row[4]), row[0]).value for row in ordered]).reshape(-1, 3)
        tracks[uid] = (t, pos, pos - delta)
    return scenario, tracks


LEGEND_ROWS = 20  # UAVs per legend column


def colours(tracks: dict) -> dict[int, tuple[float, float, float]]:
    """UAV id -> its matplotlib colour (the dashboard's, by its place in the scenario)."""
    return {uid: tuple(c / 255.0 for c in uav_colour(k)) for k, uid in enumerate(tracks)}


def _legend_outside(ax, n: int) -> None:
    """The UAVs' legend right of the axes (``tight_layout`` makes room for it)."""
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize=8 if n <= 10 else 7,
        ncol=math.ceil(n / LEGEND_ROWS),
    )


def _width_in(n: int) -> float:
    return 7.0 + 0.9 * math.ceil(n / LEGEND_ROWS)  # the axes' 7 in and the legend's columns


def positions_figure(scenario, tracks):
    """3D paths of the UAVs and the box (o start, x end)."""
    import matplotlib.pyplot as plt

    colour = colours(tracks)
    fig = plt.figure(figsize=(_width_in(len(tracks)), 6))
    ax = fig.add_subplot(projection="3d")
    for uid, (_t, pos, _) in tracks.items():
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], label=f"UAV {uid}", color=colour[uid])
        ax.scatter(*pos[0], marker="o", s=12, color=colour[uid])
        ax.scatter(*pos[-1], marker="x", s=24, color=colour[uid])
    bounds = scenario.box.bounds
    if all(b is not None for b in bounds):
        (x0, x1), (y0, y1), (z0, z1) = bounds
        for xs, ys, zs in _box_edges(x0, x1, y0, y1, z0, z1):
            ax.plot(xs, ys, zs, color="0.6", lw=0.6)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{scenario.name}: positions (o start, x end)")
    _legend_outside(ax, len(tracks))
    fig.tight_layout()
    return fig


def beta_figure(name: str, tracks, axis: int):
    """beta along ``axis`` (0: x, 1: y) per UAV over time (the paper's Figs. 5-6)."""
    import matplotlib.pyplot as plt

    letter = "xyz"[axis]
    colour = colours(tracks)
    fig, ax = plt.subplots(figsize=(_width_in(len(tracks)), 3.5))
    for uid, (t, _, beta) in tracks.items():
        ax.plot(t, beta[:, axis], label=f"UAV {uid}", color=colour[uid])
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"beta_{letter} = {letter} - Delta_{letter} (m)")
    ax.set_title(f"{name}: beta_{letter}")
    ax.grid(alpha=0.3)
    _legend_outside(ax, len(tracks))
    fig.tight_layout()
    return fig


def spread_figure(scenario, tracks):
    """The spread of beta and the minimum margin to the box over time."""
    import matplotlib.pyplot as plt

    bounds = scenario.box.bounds
    n = min(len(v[0]) for v in tracks.values())
    t = next(iter(tracks.values()))[0][:n]
    betas = [v[2][:n] for v in tracks.values()]
    spreads = [spread([b[k] for b in betas]) for k in range(n)]
    margins = [margin([b[k] for b in betas], bounds) for k in range(n)]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.semilogy(t, np.maximum(spreads, 1e-9), label="spread of beta (m)")
    if margins and margins[0] is not None:
        ax.semilogy(t, np.maximum(margins, 1e-9), label="min margin to the box (m)")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{scenario.name}: spread and margin")
    fig.tight_layout()
    return fig


def load_claims(path: str | Path, scenario, records: Optional[list] = None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{liar id: (t_s (K,), the beta it claimed (K, 3))}: the shares of every UAV that is an
    adversary in the scenario or in a configuration version of the recording that is well
    formed (as an agent checks it) and that some state carried (the plant adopted it);
    empty when none is. ``records``: as for :func:`load_tracks`."""
    from corral.validate import check_config

    if records is None:
        records = list(mcap_file.read(path))
    ids = tuple(scenario.ids)
    adopted = {r.message.config_version for r in records if r.kind == "state"}
    liars = {a.id for a in scenario.adversary}
    for r in records:
        if r.kind == "config" and r.message.version in adopted and check_config(r.message, ids, -1) is None:
            liars |= {a.id for a in r.message.adversaries}
    bounds = scenario.box.bounds
    rows: dict[int, set] = {uid: set() for uid in liars}
    for r in records:
        if r.kind == "share" and r.uav_id in rows:
            sh = r.message
            rows[r.uav_id].add((sh.t_s, *(beta_of(sh.pbar[k], bounds[k]) for k in range(3))))
    claims = {}
    for uid, got in rows.items():
        a = np.asarray(sorted(got), dtype=float).reshape(-1, 4)
        claims[uid] = (a[:, 0], a[:, 1:])
    return claims


def resilience_figure(scenario, tracks, claims):
    """Per axis: the normals' beta, each liar's own beta (dotted) and its claim (dashed),
    and the band of the normals' initial range."""
    import matplotlib.pyplot as plt

    from corral.theory.prediction import initial_range_beta

    colour = colours(tracks)
    normals = [uid for uid in tracks if uid not in claims]
    ranges = initial_range_beta(scenario, normals)
    f = scenario.resilience.f
    law = f"[resilience] f = {f}: W-MSR" if f else "[resilience] f = 0: the paper's law"
    liars = ", ".join(str(uid) for uid in claims)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(_width_in(len(tracks) + len(claims)), 7.5))
    for axis, ax in enumerate(axes):
        letter = "xyz"[axis]
        lo, hi = ranges[axis]
        ax.axhspan(lo, hi, color="0.5", alpha=0.15, lw=0, label="normals' initial range")
        for uid in normals:
            t, _, beta = tracks[uid]
            ax.plot(t, beta[:, axis], color=colour[uid], lw=1.2, label=f"UAV {uid}")
        for uid, (t, claimed) in claims.items():  # (one liar: its claim in red; more: each in its colour)
            t_own, _, beta = tracks[uid]
            ax.plot(t_own, beta[:, axis], color=colour[uid], lw=1.0, ls=":", label=f"UAV {uid} (liar), its beta")
            claim_colour = "red" if len(claims) == 1 else colour[uid]
            ax.plot(t, claimed[:, axis], color=claim_colour, lw=1.4, ls="--", label=f"UAV {uid} claims")
        ax.set_ylabel(f"beta_{letter} (m)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{scenario.name}: {law}; UAV {liars} lying")
    _legend_outside(axes[0], len(tracks) + len(claims) + 1)  # (the normals, each liar's two lines, the band)
    fig.tight_layout()
    return fig


def plot(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the figures of recording ``path`` into ``out_dir``; return their paths."""
    import matplotlib

    matplotlib.use("Agg")

    records = list(mcap_file.read(path))  # (once, for the tracks and the liars' claims)
    scenario, tracks = load_tracks(path, records)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [_save(positions_figure(scenario, tracks), out / "positions_3d.png")]
    for axis in (0, 1):
        written.append(_save(beta_figure(scenario.name, tracks, axis), out / f"beta_{'xy'[axis]}.png"))
    written.append(_save(spread_figure(scenario, tracks), out / "spread_margin.png"))
    claims = load_claims(path, scenario, records)
    if claims:
        written.append(_save(resilience_figure(scenario, tracks, claims), out / "resilience.png"))
    return written


def _box_edges(x0, x1, y0, y1, z0, z1):
    for y in (y0, y1):
        for z in (z0, z1):
            yield (x0, x1), (y, y), (z, z)
    for x in (x0, x1):
        for z in (z0, z1):
            yield (x, x), (y0, y1), (z, z)
    for x in (x0, x1):
        for y in (y0, y1):
            yield (x, x), (y, y), (z0, z1)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

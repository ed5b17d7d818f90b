"""The docs' figures are made by one command, and each image shows what its caption says.

``docs/make_figures.py --quick`` (what ``make figures`` runs, shorter) is run as the child
process a reader would run, into a temporary folder, and every image it writes is checked;
the images committed in ``docs/figures`` are held to the same checks, and every figure the
docs show must be one that the script makes. No pixel goldens: each check is a property
that a blank, wrong-size, empty or misplaced picture does not have, with a margin that holds
on any machine (the measured values on 2 cores are in the comments).

The dashboard's screenshot cannot be read for text, so the script records in its manifest
(``figures.json``) where the page had the 3D canvas and the plots when it was captured, what
its status panel said, and each UAV's path over the last seconds from the swarm's own states;
the checks look in the screenshot where those say the box, the labels, the mean-β marker and
the curves must be drawn (with the dashboard's own camera rule, ``swarm_page.project``).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from corral.scenario import load
from corral.scene import box_edges, page_box, uav_colour

from conftest import ROOT
from swarm_page import LABEL_ABOVE_M, PAPER, box_edge_coverage, project, text_pixels_above

SCRIPT = ROOT / "docs" / "make_figures.py"
COMMITTED = ROOT / "docs" / "figures"
# file -> (width, height) px: the dashboard's viewport; matplotlib's figsize (in) times dpi 110
# (corral/recording/figures.py, corral/sweeps/edge.py, corral/sweeps/link.py; 7.9 in wide with 4 UAVs' legend)
SIZES = {
    "dashboard.png": (1400, 1000),
    "positions_3d.png": (869, 660),
    "beta_x.png": (869, 385),
    "beta_y.png": (869, 385),
    "spread_margin.png": (770, 385),
    "resilience-f1.png": (869, 825),  # three axes, 7.5 in high; the legend of 6 normals and the liar's 2
    "resilience-f0.png": (869, 825),
    "fault-sweep.png": (1320, 495),
    "link-delay-sweep.png": (1320, 495),
    "compare-laws.png": (616, 462),  # (corral/compare/report.py: 5.6 by 4.2 in with two laws)
}
PANELS = {
    "beta_x.png": 1,
    "beta_y.png": 1,
    "spread_margin.png": 1,
    "resilience-f1.png": 1,  # (three stacked, STACKED: each spans the width)
    "resilience-f0.png": 1,
    "fault-sweep.png": 2,
    "link-delay-sweep.png": 2,
    "compare-laws.png": 1,
}
STACKED = {"resilience-f1.png": 3, "resilience-f0.png": 3}  # axes one above the other (x, y, z)
# the curves' colours: matplotlib's cycle is Tableau 10, which is also uav_colour's first ten;
# less its brown and grey, which anti-aliased black text matches too (an empty axes: 83 and 554 px)
CYCLE = tuple(uav_colour(k) for k in (0, 1, 2, 3, 4, 6, 8, 9))
CURVE_COLOURS = {  # figure -> how many distinct colours of the cycle its curves, markers or bars show at least
    "positions_3d.png": 4,  # one path per UAV
    "beta_x.png": 4,
    "beta_y.png": 4,
    "spread_margin.png": 2,  # spread and margin
    "resilience-f1.png": 4,  # the six normals (less the two colours left out of CYCLE)
    "resilience-f0.png": 4,
    "fault-sweep.png": 2,  # one curve per level (at least two levels)
    "link-delay-sweep.png": 2,  # the runs' markers and the watchdog's steps as bars
    "compare-laws.png": 2,  # the flights' dots (blue), the medians (orange), the walls (red)
}
PLOT_TITLES = ("spread", "minimum margin", "β_x per UAV", "β_y per UAV")  # the dashboard's four plots, in order
CONSENSUS_CM = 5.0


def rgb_of(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def near_colour(rgb: np.ndarray, colour, tol: float = 40.0) -> np.ndarray:
    return np.abs(rgb - np.asarray(colour, dtype=float)).max(axis=2) < tol


def has_run(mask: np.ndarray, length: int) -> np.ndarray:
    """Per row of ``mask``: has it ``length`` True in a row?"""
    sums = np.cumsum(np.pad(mask.astype(np.int32), ((0, 0), (1, 0))), axis=1)
    return (sums[:, length:] - sums[:, :-length] == length).any(axis=1)


def check_not_blank(rgb: np.ndarray) -> None:
    """Guards against an empty or one-colour image (a page not drawn, a figure without data)."""
    grey = rgb.mean(axis=2)
    assert grey.std() > 15.0, f"nearly uniform (std {grey.std():.1f})"  # the figures here: 30 to 60
    packed = rgb.astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
    assert len(np.unique(packed)) > 200, "too few colours"  # antialiased text: thousands


def check_matplotlib(name: str, rgb: np.ndarray) -> None:
    """A figure of corral plot or corral faults: white paper, its axes and coloured curves."""
    h, w = rgb.shape[:2]
    white = (rgb.min(axis=2) == 255).mean()
    assert 0.5 < white < 0.98, f"{white:.0%} white"  # measured 63 to 95 %: a figure, not a blank page
    if name in PANELS:  # each 2D axes' frame: black spines, one pixel, the length of its axes
        dark = rgb.max(axis=2) < 100
        rows = np.flatnonzero(has_run(dark, int(0.25 * w)))  # top and bottom spines (and none else that long)
        cols = np.flatnonzero(has_run(dark.T, int(0.4 * h / STACKED.get(name, 1))))  # every panel's left, right
        assert len(rows) >= 2 and rows.max() - rows.min() > 0.5 * h, f"no axes' top and bottom: rows {rows}"
        assert len(cols) >= 2 * PANELS[name], f"fewer than {PANELS[name]} axes' frames: columns {cols}"
    else:  # positions_3d: mplot3d's three light-grey panes, a third of the picture (measured 30 %)
        neutral = np.abs(rgb - rgb.mean(axis=2, keepdims=True)).max(axis=2) < 4
        pane = neutral & (rgb.mean(axis=2) > 225) & (rgb.mean(axis=2) < 252)
        assert pane.mean() > 0.1, f"no 3D axes' panes ({pane.mean():.0%})"
    shown = [c for c in CYCLE if near_colour(rgb, c).sum() >= 100]  # a curve: 500 px and more here, none 25
    assert len(shown) >= CURVE_COLOURS[name], f"curves in {len(shown)} colours of the cycle, not {CURVE_COLOURS[name]}"


def box(rect: dict) -> tuple[int, int, int, int]:
    return tuple(round(rect[k]) for k in ("x", "y", "width", "height"))  # type: ignore[return-value]


def discs(centres_px, r: int, shape: tuple[int, int]) -> np.ndarray:
    """A mask of the discs of radius ``r`` px about ``centres_px`` (x, y)."""
    mask = np.zeros(shape, dtype=bool)
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = dx**2 + dy**2 <= r**2
    for x, y in centres_px:
        xi, yi = int(round(x)), int(round(y))
        y0, y1, x0, x1 = max(0, yi - r), min(shape[0], yi + r + 1), max(0, xi - r), min(shape[1], xi + r + 1)
        if y0 < y1 and x0 < x1:
            mask[y0:y1, x0:x1] |= disc[y0 - yi + r : y1 - yi + r, x0 - xi + r : x1 - xi + r]
    return mask


def tinted(rgb: np.ndarray, colour) -> np.ndarray:
    """Pixels of ``colour`` drawn over white, anti-aliased or shaded: on the line from white
    to it, at least half way."""
    white = np.full(3, 255.0)
    d = np.asarray(colour, dtype=float) - white
    a = ((rgb - white) @ d) / (d @ d)
    off = np.linalg.norm(rgb - white - a[..., None] * d, axis=-1)
    return (a > 0.5) & (a < 1.3) & (off < 25.0)


def check_dashboard(rgb: np.ndarray, page: dict) -> None:
    """The dashboard mid-flight: the 3D swarm in its box with the UAVs' labels and the mean-β
    marker where the page's camera puts them, and the four plots with their curves."""
    sc = load(PAPER)
    assert page["viewport"] == list(SIZES["dashboard.png"])
    # what the page said when it was captured: consensus, after the approach
    status = page["status"]
    t = float(re.search(r"sim time ([0-9.]+) s", status).group(1))
    spread_cm = float(re.search(r"spread ([0-9.]+) cm", status).group(1))
    assert t >= 9.0 and spread_cm < CONSENSUS_CM, f"not mid-flight at consensus: t {t} s, spread {spread_cm} cm"
    for uid in sc.ids:
        assert re.search(rf"UAV {uid}\s+up\b", status), f"UAV {uid}'s agent not up in the status panel"
    # the canvas: the box's 12 edges where the camera projects them (96 % here; 25 px off: 13-17 %)
    x, y, w, h = box(page["canvas"])
    assert x >= 0 and y >= 0 and x + w <= rgb.shape[1] and y + h <= rgb.shape[0] and w >= 400, page["canvas"]
    canvas = rgb[y : y + h, x : x + w]
    on_edges = box_edge_coverage(canvas, sc)
    assert on_edges >= 0.85, f"only {on_edges:.0%} of the box's projected edges are drawn"
    for shift in ((0.0, 25.0), (25.0, 0.0)):
        assert box_edge_coverage(canvas, sc, shift) < 0.4, f"the box's edges moved by {shift} px are blue too"
    # each UAV's label: dark text just above where the camera puts the UAV, somewhere along the
    # path it flew in the seconds before the capture (the page draws a state up to 3 s old;
    # 76 to 257 px here, 0 a label's height lower); none in the sky above the box
    paths = {int(k): np.asarray(v, dtype=float).reshape(-1, 3) for k, v in page["paths_m"].items()}
    assert set(paths) == set(sc.ids) and all(len(p) for p in paths.values()), "no paths in the manifest"
    for uid, path in paths.items():
        anchors = project(path + [0.0, 0.0, LABEL_ABOVE_M], sc, (w, h))
        assert text_pixels_above(canvas, anchors) >= 10, f"no label's text above UAV {uid}"
    lo, hi = page_box(sc.box.bounds, [u.position for u in sc.uav])
    top_px = project(box_edges(lo, hi).reshape(-1, 3), sc, (w, h))[:, 1].min()
    sky = canvas[: max(0, int(top_px) - 20)]
    assert sky.size and (sky.max(axis=2) < 120).sum() == 0, "dark pixels in the sky above the box"
    # the UAVs in their colours along their paths (one may be behind a label or a marker:
    # here UAV 1 behind "predicted β", 7 px; the others 122 to 175 px)
    coloured = 0
    for k, uid in enumerate(sc.ids):
        near = discs(project(paths[uid], sc, (w, h)), 20, (h, w))
        coloured += (tinted(canvas, uav_colour(k)) & near).sum() >= 30
    assert coloured >= len(sc.ids) - 1, f"only {coloured} UAVs drawn in their colours"
    # the β markers: at consensus every UAV's β is inside the dark mean-β sphere, drawn at the
    # mean β the status panel shows (98 dark px of the 201 within 8 px here; the script captures
    # when no label covers it: docs/make_figures.py mean_beta_clear; 18 px once, covered)
    mean = [float(v) for v in re.search(r"mean β \(([-+0-9.]+), ([-+0-9.]+), ([-+0-9.]+)\) m", status).groups()]
    mx, my = project(mean, sc, (w, h))[0]
    disc = discs([(mx, my)], 8, (h, w))
    assert (disc & (canvas.max(axis=2) < 90)).sum() >= 40, f"no dark mean-β sphere at {mx:.0f}, {my:.0f} px"
    # the plots panel: four plots in view, each with its curve in its plotting area (measured:
    # spread 223 dark px, margin 291 green, each UAV's β 88 to 286 px)
    plots = page["plots"]
    assert [p["title"].startswith(t) for p, t in zip(plots, PLOT_TITLES)] == [True] * 4, [p["title"] for p in plots]
    strokes = [[(51, 51, 51)], [(34, 170, 102)], [uav_colour(k) for k in range(4)], [uav_colour(k) for k in range(4)]]
    for plot, colours in zip(plots, strokes):
        px, py, pw, ph = box(plot["over"])
        assert px >= 0 and py >= 0 and px + pw <= rgb.shape[1] and py + ph <= rgb.shape[0], f"{plot} out of view"
        area = rgb[py : py + ph, px : px + pw]
        for colour in colours:
            n = near_colour(area, colour).sum()
            assert n >= 30, f"{plot['title']}: {n} px of its curve's colour {colour}"


def check_figures(folder: Path, quick: bool) -> dict:
    """Every figure in ``folder`` as its caption says; the manifest names how each was made."""
    manifest = json.loads((folder / "figures.json").read_text())
    assert set(manifest["figures"]) == set(SIZES)
    assert {p.name for p in folder.glob("*.png")} == set(SIZES)
    for name, (width, height) in SIZES.items():
        entry = manifest["figures"][name]
        assert entry["quick"] is quick, name
        assert entry["commands"] and all(c.startswith("corral ") for c in entry["commands"]), entry["commands"]
        rgb = rgb_of(folder / name)
        assert rgb.shape == (height, width, 3), f"{name}: {rgb.shape[1]}x{rgb.shape[0]}, not {width}x{height}"
        check_not_blank(rgb)
        if name == "dashboard.png":
            check_dashboard(rgb, entry["page"])
        else:
            check_matplotlib(name, rgb)
        size_kb = (folder / name).stat().st_size / 1024
        assert size_kb < 500, f"{name}: {size_kb:.0f} KB"  # docs assets, committed: kept small
    return manifest


@pytest.mark.slow
def test_one_command_makes_every_figure_as_its_caption_says(tmp_path):
    """``docs/make_figures.py --quick``: the real commands (sim, plot, faults, up with the
    dashboard in Chromium), about 50 s here; nothing of the run left behind."""
    out = tmp_path / "figures"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert sorted(Path(line).name for line in done.stdout.split()) == sorted(SIZES)
    manifest = check_figures(out, quick=True)
    swarm = re.search(r"swarm (\S+)", manifest["figures"]["dashboard.png"]["page"]["status"]).group(1)
    left = [p for p in Path("/proc").glob("[0-9]*") if swarm in _cmdline(p)]
    assert not left, f"processes of the dashboard's run left: {left}"
    assert manifest["figures"]["dashboard.png"]["exit_codes"] == [130]  # stopped as by Ctrl-C


def _cmdline(proc: Path) -> str:
    try:
        return (proc / "cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def test_the_committed_figures_are_the_scripts_and_show_what_their_captions_say():
    """docs/figures holds exactly the script's figures, from a full run, each passing the
    same checks; every figure the docs show (README.md, docs/**/*.md) is one of them."""
    manifest = check_figures(COMMITTED, quick=False)
    assert all(e["exit_codes"] for e in manifest["figures"].values())
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    shown = {m for p in docs for m in re.findall(r"figures/([\w.-]+\.(?:png|gif|svg|jpe?g))", p.read_text())}
    assert shown <= set(SIZES), f"the docs show figures the script does not make: {sorted(shown - set(SIZES))}"


def _refused(check, *args) -> str:
    with pytest.raises(AssertionError) as info:
        check(*args)
    return str(info.value)


def test_the_checks_refuse_a_blank_an_empty_or_a_misplaced_picture(tmp_path):
    """What the checks guard against, on the committed figures spoiled: a blank image, a
    dashboard whose canvas is empty, is drawn 25 px off, has no labels or no plotted
    curves, and matplotlib axes without curves, or curves without axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert "uniform" in _refused(check_not_blank, np.full((385, 869, 3), 255.0))
    page = json.loads((COMMITTED / "figures.json").read_text())["figures"]["dashboard.png"]["page"]
    shot = rgb_of(COMMITTED / "dashboard.png")
    x, y, w, h = box(page["canvas"])
    spoiled = {}
    spoiled["empty canvas"] = shot.copy()
    spoiled["empty canvas"][y : y + h, x : x + w] = 255.0
    spoiled["drawn 25 px off"] = shot.copy()
    spoiled["drawn 25 px off"][y : y + h, x : x + w - 25] = shot[y : y + h, x + 25 : x + w]
    spoiled["no text in the scene"] = shot.copy()
    scene = spoiled["no text in the scene"][y : y + h, x : x + w]
    scene[scene.max(axis=2) < 120] = 255.0
    spoiled["plots without curves"] = shot.copy()
    for plot in page["plots"]:
        px, py, pw, ph = box(plot["over"])
        spoiled["plots without curves"][py : py + ph, px : px + pw] = 255.0
    for what, rgb in spoiled.items():
        assert _refused(check_dashboard, rgb, page), what

    def saved(fig) -> np.ndarray:
        fig.savefig(tmp_path / "spoiled.png", dpi=110)
        plt.close(fig)
        return rgb_of(tmp_path / "spoiled.png")

    fig, ax = plt.subplots(figsize=(7.9, 3.5))  # axes, no curve
    ax.set(xlabel="t (s)", title="beta_x")
    assert "curves" in _refused(check_matplotlib, "beta_x.png", saved(fig))
    fig, ax = plt.subplots(figsize=(7.9, 3.5))  # curves, no axes
    for k in range(4):
        ax.plot([0, 1], [k, k + 1], color=np.asarray(uav_colour(k)) / 255.0)
    ax.axis("off")
    assert "axes" in _refused(check_matplotlib, "beta_x.png", saved(fig))
    fig = plt.figure(figsize=(7.9, 6))  # 3D axes, no path
    fig.add_subplot(projection="3d")
    assert "curves" in _refused(check_matplotlib, "positions_3d.png", saved(fig))

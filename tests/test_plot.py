"""``corral plot``: the figures of a recording, and beta under the edits it holds."""

from __future__ import annotations

import numpy as np
import pytest

from corral import keys
from corral.codec import encode
from corral.config import initial_config
from corral.messages import Config, OffsetTransition, State
from corral.offsets import ConstantOffset, Transition, offset_at
from corral.recording import figures, mcap_file
from corral.scenario import load
from corral.sim.runner import run

from conftest import TOPOLOGIES

PAPER = TOPOLOGIES / "paper-sim.toml"


@pytest.mark.process
def test_a_sim_recording_is_plotted_with_the_scenario_offsets(tmp_path):
    scenario = load(PAPER)
    path = tmp_path / "r.mcap"
    summary = run(scenario, plant="ideal", duration_s=2.0, record=path, scenario_text=PAPER.read_text())
    assert summary.recorded_messages > 0
    written = figures.plot(path, tmp_path / "plots")
    assert sorted(p.name for p in written) == ["beta_x.png", "beta_y.png", "positions_3d.png", "spread_margin.png"]
    assert all(p.exists() and p.stat().st_size > 0 for p in written)
    sc, tracks = figures.load_tracks(path)
    assert sc.name == scenario.name and sorted(tracks) == scenario.ids
    ticks = round(2.0 * scenario.clock.control_rate_hz)
    for u in scenario.uav:
        t, pos, beta = tracks[u.id]
        assert len(t) == ticks and np.all(np.diff(t) > 0)
        delta = np.array([offset_at(u.offset, ti).value for ti in t])
        np.testing.assert_allclose(beta, pos - delta, rtol=0, atol=1e-12)


def test_beta_follows_an_edit_recorded_on_the_config_key(tmp_path):
    """States of version 0 then 1, and the version 1 config (UAV 1 moves, through a
    transition, to a constant offset): beta uses it from the first state of version 1."""
    scenario = load(PAPER)
    swarm = "plot-test"
    base = initial_config(scenario)
    old = scenario.uav[0].offset
    new = ConstantOffset(value=(0.5, -0.25, 0.0))
    duration_s, switch_s = 0.5, 0.3
    v1 = Config(1, base.edges, {**base.offsets, 1: OffsetTransition(old, new, duration_s)})
    path = tmp_path / "edited.mcap"
    times = [round(k * 0.01, 2) for k in range(121)]  # 0 .. 1.2 s, version 1 from 0.3 s
    positions = {u.id: tuple(u.position) for u in scenario.uav}
    with mcap_file.McapRecorder(path, metadata={"scenario": PAPER.read_text(), "runner": "up", "swarm": swarm}) as rec:
        for k, t in enumerate(times):
            version = 0 if t < switch_s else 1
            if t == switch_s:  # the supervisor's publish, just before the plant's first state of v1
                rec.write(keys.config(swarm), encode(v1), log_time_ns=round(t * 1e9) - 1)
            for u in scenario.uav:
                st = State(k, t, positions[u.id], (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), version)
                rec.write(keys.state(swarm, u.id), encode(st), log_time_ns=round(t * 1e9))
    configs = [r for r in mcap_file.read(path) if r.kind == "config"]
    assert len(configs) == 1 and configs[0].message == v1 and configs[0].topic == keys.config(swarm)

    _, tracks = figures.load_tracks(path)
    t, pos, beta = tracks[1]
    assert t.tolist() == times
    edited = Transition(old, new, switch_s, duration_s)
    expected = np.array(
        [np.subtract(pos[k], offset_at(old if ti < switch_s else edited, ti).value) for k, ti in enumerate(t)]
    )
    np.testing.assert_allclose(beta, expected, rtol=0, atol=1e-12)
    after = t >= switch_s + duration_s
    assert after.any()
    np.testing.assert_allclose(beta[after], pos[after] - np.array(new.value), rtol=0, atol=1e-12)
    scenario_only = pos - np.array([offset_at(old, ti).value for ti in t])
    assert np.linalg.norm(beta[after] - scenario_only[after], axis=1).min() > 0.1  # the edit is honoured
    np.testing.assert_allclose(beta[t < switch_s], scenario_only[t < switch_s], rtol=0, atol=1e-12)
    for u in scenario.uav[1:]:  # the others keep the scenario's offsets
        t_u, pos_u, beta_u = tracks[u.id]
        np.testing.assert_allclose(
            beta_u, pos_u - np.array([offset_at(u.offset, ti).value for ti in t_u]), rtol=0, atol=1e-12
        )


def test_a_malformed_config_is_not_decoded(tmp_path):
    path = tmp_path / "bad.mcap"
    swarm = "plot-test"
    with mcap_file.McapRecorder(path, metadata={"scenario": PAPER.read_text(), "swarm": swarm}) as rec:
        rec.write(keys.config(swarm), b"\x01\x02", log_time_ns=1)
    (r,) = mcap_file.read(path)
    assert r.kind == "" and r.message == b"\x01\x02" and r.uav_id == -1


def test_the_config_key_of_any_swarm_is_read_as_a_config(tmp_path):
    path = tmp_path / "c.mcap"
    cfg = initial_config(load(PAPER))
    st = State(0, 0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    with mcap_file.McapRecorder(path, metadata={"runner": "up"}) as rec:
        rec.write(keys.config("s1"), encode(cfg), log_time_ns=1)  # before any UAV key, no swarm in the metadata
        rec.write(keys.state("s1", 1), encode(st), log_time_ns=2)
        rec.write(keys.status("s1", "plant", 0), b"x", log_time_ns=3)
    assert [(r.kind, r.message == cfg) for r in mcap_file.read(path)][:2] == [("config", True), ("state", False)]
    assert [r.kind for r in mcap_file.read(path)][2] == ""


def _tracks(n_uav: int):
    """n_uav UAVs whose beta_y crosses the whole axes (where an inside legend would sit)."""
    t = np.linspace(0.0, 10.0, 200)
    out = {}
    for k in range(n_uav):
        beta = np.zeros((len(t), 3))
        beta[:, 1] = np.cos(t + k) * (1.0 + k / n_uav)
        out[k + 1] = (t, beta.copy(), beta)
    return out


@pytest.mark.parametrize("n_uav", [4, 12, 64])
def test_every_uav_has_a_colour_of_its_own_and_the_legend_covers_no_curve(n_uav):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb

    from corral.scene import UAV_COLOURS

    fig = figures.beta_figure("test", _tracks(n_uav), 1)
    try:
        (ax,) = fig.axes
        colours = [to_rgb(line.get_color()) for line in ax.get_lines()]
        assert len(colours) == n_uav and len(set(colours)) == n_uav  # UAV 11 is not UAV 1 again
        first = [tuple(round(255 * c) for c in rgb) for rgb in colours[:10]]
        assert first == list(UAV_COLOURS[: min(10, n_uav)])  # the dashboard's colours, UAV for UAV
        fig.canvas.draw()
        legend = ax.get_legend().get_window_extent()
        data = ax.get_window_extent()
        assert len(ax.get_legend().get_texts()) == n_uav
        assert legend.x0 >= data.x1  # right of the axes: over no curve
        page = fig.bbox
        assert page.x0 <= legend.x0 and legend.x1 <= page.x1 and page.y0 <= legend.y0 and legend.y1 <= page.y1
    finally:
        plt.close(fig)

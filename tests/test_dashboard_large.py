"""The dashboard's pure parts for a large swarm: labels that never overlap on screen, the
swarm's summary line, a paged and sorted UAV table, the process table summed up past a
dozen agents, the graph as a matrix image, the picked UAV ids of the plots, the batched
body mesh, and the camera on the swarm."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from corral import scene
from corral.config import initial_config
from corral.dashboard import labels, panels
from corral.dashboard.state import DashboardModel, ProcessRow
from corral.messages import Config, EdgeWeight, State, Status
from corral.new_scenario import scenario_text
from corral.scenario import decode, load

from conftest import PAPER

CANVAS = (640.0, 1000.0)


def big(n: int = 64):
    return decode(scenario_text(n))


def camera_of(sc):
    lo, hi = scene.page_box(sc.box.bounds, [u.position for u in sc.uav])
    return scene.initial_camera(lo, hi)


def boxes_overlap(picked, by_key, camera) -> list[tuple]:
    """Pairs of picked labels whose boxes (no gap) meet on the canvas."""
    px = {k: scene.project_px([by_key[k].anchor_m], camera, CANVAS)[0] for k in picked}
    box = {k: labels.label_box_px(px[k], by_key[k].text, by_key[k].anchor) for k in picked}
    return [(a, b) for a, b in itertools.combinations(picked, 2) if labels.overlap(box[a], box[b])]


def test_the_labels_picked_at_64_uavs_never_overlap_whether_spread_or_gathered():
    """At the start (spread over the box) a dozen or more labels fit; gathered within 0.3 m
    (as at consensus) only a few; in either case no two of them meet on the canvas, and the
    limit holds. Every label of 4 UAVs at paper-sim-like spacing is kept."""
    sc = big()
    camera = camera_of(sc)
    rng = np.random.default_rng(7)
    spread_out = {u.id: tuple(u.position) for u in sc.uav}
    centre = np.mean(list(spread_out.values()), axis=0)
    gathered = {i: tuple(centre + rng.uniform(-0.3, 0.3, 3)) for i in spread_out}
    for positions, fewest in ((spread_out, 10), (gathered, 1)):
        cands = [
            labels.Label(i, (p[0], p[1], p[2] + scene.UAV_LABEL_ABOVE_M), f"UAV {i}") for i, p in positions.items()
        ]
        cands.append(labels.Label("mean", tuple(centre), "mean β", "top-center", counted=False))
        picked = labels.pick_labels(cands, camera, CANVAS, limit=labels.MAX_UAV_LABELS)
        by_key = {c.key: c for c in cands}
        assert fewest <= len(picked) and sum(isinstance(k, int) for k in picked) <= labels.MAX_UAV_LABELS
        assert boxes_overlap(picked, by_key, camera) == []
        every = labels.pick_labels(cands, camera, CANVAS)  # no limit: still none overlap
        assert boxes_overlap(every, by_key, camera) == []
    paper = load(PAPER)  # its start, and its square at consensus (a realtime run's positions)
    at_consensus = [(-1.05, -1.15, 3.58), (-1.15, 0.54, 3.58), (0.55, 0.64, 3.58), (0.64, -1.06, 3.58)]
    for positions in ([u.position for u in paper.uav], at_consensus):
        four = [
            labels.Label(k + 1, (p[0], p[1], p[2] + scene.UAV_LABEL_ABOVE_M), f"UAV {k + 1}")
            for k, p in enumerate(positions)
        ]
        assert labels.pick_labels(four, camera_of(paper), (640, 900)) == [1, 2, 3, 4]


def test_a_label_off_the_canvas_or_behind_the_camera_is_not_shown():
    lo, hi = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 4.0])
    camera = scene.initial_camera(lo, hi)
    position = np.asarray(camera[0])
    behind = tuple(position + (position - np.asarray(camera[1])))
    cands = [labels.Label("behind", behind, "UAV 1"), labels.Label("far", (500.0, 0.0, 0.0), "UAV 2")]
    assert labels.pick_labels(cands, camera, (640, 900)) == []


def test_label_priority_puts_the_picked_the_nearest_a_wall_and_the_farthest_from_the_mean_first():
    betas = {1: (0.0, 0.0, 1.0), 2: (0.1, 0.0, 1.0), 3: (5.0, 0.0, 1.0), 4: (0.0, 0.1, 1.0)}
    margins = {1: 2.0, 2: 0.2, 3: 1.0, 4: 2.0}
    assert labels.label_priority([1, 2, 3, 4], betas, margins) == [2, 3, 1, 4]
    assert labels.label_priority([1, 2, 3, 4], betas, margins, picked=4) == [4, 2, 3, 1]


def model_at(sc, positions: dict[int, tuple], t_s: float = 1.0) -> DashboardModel:
    model = DashboardModel(sc)
    for i, p in positions.items():
        model.on_state(i, State(100, t_s, p, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.0)
        model.on_token(f"alive/agent/{i}", i != 5)
    return model


def test_the_swarm_line_and_the_paged_uav_table_at_64_uavs():
    sc = big()
    positions = {u.id: tuple(u.position) for u in sc.uav}
    snap = model_at(sc, positions).snapshot(1.0)
    margins = panels.uav_margins(snap, sc.box.bounds)
    worst = min(margins, key=lambda i: (margins[i], i))
    line = panels.swarm_markdown(snap, sc.ids, sc.box.bounds)
    assert line.startswith("**64 UAVs** · agents down **1** (5) · worst margin")
    assert f"(UAV {worst})" in line and "on a failsafe step 0" in line
    table = panels.uav_markdown(snap, sc.ids, bounds=sc.box.bounds, sort="margin", page=2)
    rows = [r for r in table.splitlines() if r.startswith("| UAV ") and not r.startswith("| UAV |")]
    assert len(rows) == panels.UAV_ROWS
    by_margin = panels.uav_order(snap, sc.ids, sc.box.bounds, "margin")
    assert [int(r.split("|")[1].split()[1]) for r in rows] == by_margin[12:24]
    assert table.endswith("UAVs 13–24 of 64, by margin (page 2 of 6)")
    last = panels.uav_markdown(snap, sc.ids, bounds=sc.box.bounds, page=99)  # past the end: the last page
    assert last.endswith("UAVs 61–64 of 64, by id (page 6 of 6)")
    assert "| UAV 5 | **down** |" in panels.uav_markdown(snap, sc.ids, bounds=sc.box.bounds)


def test_the_process_table_sums_up_many_agents_and_lists_only_those_in_trouble():
    agents = [
        ProcessRow("agent", str(i), i != 7, Status("agent", i, 10, 20, 3 if i == 9 else 0), 0.5) for i in range(1, 41)
    ]
    rows = (ProcessRow("plant", "0", True, Status("plant", 0, 100, 200, 0), 0.5), *agents)
    table = panels.processes_markdown(rows)
    assert "| plant 0 | yes | 100 | 200 | 0 |  |" in table
    assert "| **agents (40)** | 39 of 40 | 400 | 800 | 3 |  |" in table
    listed = [line for line in table.splitlines() if line.startswith("| agent ")]
    assert [line.split("|")[1].strip() for line in listed] == ["agent 7", "agent 9"]
    assert "Messages dropped (malformed or not valid): **3**" in table
    few = panels.processes_markdown(rows[:5])  # 4 agents: every one in full
    assert sum(line.startswith("| agent ") for line in few.splitlines()) == 4


def test_the_adjacency_image_colours_row_i_column_j_by_the_wiring():
    ids = list(range(1, 21))
    edges = (EdgeWeight(1, 2, 1.0), EdgeWeight(3, 2, 1.0))
    config = Config(1, edges, {i: None for i in ids})
    wiring = {(1, 2): "wired", (3, 2): "down", (4, 5): "unconfigured"}
    image = panels.adjacency_rgb(config, wiring, ids, side_px=200)
    cell = 200 // 20
    assert image.shape == (20 * cell, 20 * cell, 3) and image.dtype == np.uint8

    def at(i: int, j: int) -> tuple:
        return tuple(image[(i - 1) * cell + cell // 2, (j - 1) * cell + cell // 2])

    rgb = panels.ADJACENCY_RGB
    assert at(2, 1) == rgb["wired"] and at(2, 3) == rgb["down"] and at(5, 4) == rgb["unconfigured"]
    assert at(1, 2) == rgb["none"] and at(3, 3) == rgb["self"]


def test_the_hears_table_can_show_one_uav():
    sc = big(16)
    table = panels.hears_markdown(initial_config(sc), {}, sc.ids, only=(5,))
    assert len(table.splitlines()) == 3 and table.splitlines()[2].startswith("| 5 |")


@pytest.mark.parametrize(
    "text, expected",
    [("", ()), ("3, 17 40", (3, 17, 40)), ("4,4", (4,)), ("x", "'x' is not a UAV id"), ("99", "no UAV 99")],
)
def test_the_uavs_to_plot_are_parsed_or_refused_with_the_reason(text, expected):
    ids = list(range(1, 65))
    if isinstance(expected, tuple):
        assert panels.parse_ids(text, ids, most=4) == expected
    else:
        with pytest.raises(ValueError, match=expected):
            panels.parse_ids(text, ids, most=4)
    with pytest.raises(ValueError, match="at most 4 UAVs, not 5"):
        panels.parse_ids("1 2 3 4 5", ids, most=4)


def test_the_batched_body_is_one_closed_mesh_as_wide_as_the_drawn_arms():
    vertices, faces = scene.quad_body_mesh(0.15)
    assert vertices.ndim == 2 and vertices.shape[1] == 3 and faces.min() == 0 and faces.max() == len(vertices) - 1
    a = 0.15 / np.sqrt(2.0)
    assert np.isclose(np.abs(vertices[:, :2]).max(), a + 0.06, atol=0.01)  # a motor's disc, its edge
    # every edge of a closed surface is shared by exactly two triangles
    edge_count: dict[tuple[int, int], int] = {}
    for f in faces:
        for u, v in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            key = (min(u, v), max(u, v))
            edge_count[key] = edge_count.get(key, 0) + 1
    assert set(edge_count.values()) == {2}


def test_the_camera_on_the_swarm_frames_its_uavs():
    positions = [(1.0, 1.0, 2.0), (2.0, 1.5, 2.2), (1.5, 2.0, 1.8)]
    lo, hi = scene.swarm_extent(positions)
    assert np.allclose(lo, [0.5, 0.5, 1.3]) and np.allclose(hi, [2.5, 2.5, 2.7])
    camera = scene.initial_camera(lo, hi)
    px = scene.project_px(positions, camera, CANVAS)
    assert ((px > 0) & (px < CANVAS)).all()


def test_the_share_age_table_at_64_uavs_lists_the_faulted_and_the_oldest_and_sums_up_the_rest():
    from corral.dashboard import fault_panel
    from corral.faults.edge import DelayFault

    sc = big()
    config = initial_config(sc)
    j, i = config.edges[5].from_id, config.edges[5].to_id
    config = Config(2, config.edges, config.offsets, faults=(DelayFault(edge=(j, i), delay_ms=200.0),))
    rows = [
        ProcessRow(
            "agent",
            str(k),
            k != 9,
            Status("agent", k, 1, 1, 0, share_age_s={e.from_id: 0.01 * k for e in config.edges if e.to_id == k}),
            0.5,
        )
        for k in sc.ids
    ]
    alive = {f"agent/{k}" for k in sc.ids if k != 9}
    table = fault_panel.edges_markdown(config, rows, alive, 1.0)
    edge_rows = [r for r in table.splitlines() if "→" in r and not r.startswith("| edge")]
    assert len(edge_rows) == fault_panel.ROWS
    assert any(r.startswith(f"| {j} → {i} |") and "200 ms" in r for r in edge_rows)  # the faulted edge first
    assert f"| … {len(config.edges) - fault_panel.ROWS} more | nothing | at most" in table
    agent_rows = [r for r in table.splitlines() if r.startswith("| agent ") and "alive" not in r]
    assert (
        len(agent_rows) == fault_panel.ROWS
        and agent_rows[0].startswith("| agent 9 | **no** |")
        or any(r.startswith("| agent 9 | **no** |") for r in agent_rows)
    )
    assert "| agent 64 | yes | " in table  # the oldest shares (0.64 s)
    assert f"| … {64 - fault_panel.ROWS} more | yes | at most" in table

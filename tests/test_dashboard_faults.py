"""The Faults tab's pure parts (corral/dashboard/fault_panel.py) and the scene's faulty edges
(corral/scene.py): the SetFaults edit the tab builds, what it draws and the share-age
table. The page itself, against a real run, is tested in tests/browser/test_faults_tab.py."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from corral import scene
from corral.config import Refused, check_faults_edit, initial_config
from corral.dashboard import fault_panel
from corral.dashboard.state import DashboardModel, ProcessRow
from corral.faults.edge import BurstFault, DelayFault, JitterFault, LossFault, TraceFault
from corral.messages import Config, EdgeWeight, SetFaults, Status
from corral.scenario import load

from conftest import TOPOLOGIES

PAPER = TOPOLOGIES / "paper-sim.toml"
RING = {(1, 2), (2, 3), (3, 4), (4, 1)}


def ring_config(faults=(), version: int = 1) -> Config:
    edges = tuple(EdgeWeight(j, i, 1.0) for j, i in sorted(RING))
    return Config(version, edges, {}, faults=tuple(faults))


def test_apply_replaces_only_the_edges_delay_and_loss_and_the_supervisor_takes_it():
    jitter = JitterFault(edge=(1, 2), jitter_ms=20.0)
    other = DelayFault(edge=(2, 3), delay_ms=100.0)
    every = DelayFault(delay_ms=50.0)  # edge "*"
    old = (
        DelayFault(edge=(1, 2), delay_ms=200.0, start_s=5.0),
        jitter,
        other,
        every,
        LossFault(edge=(1, 2), probability=0.1),
    )
    new = fault_panel.with_edge_faults(old, (1, 2), delay_ms=500.0, probability=0.2)
    assert new == (
        jitter,
        other,
        every,
        DelayFault(edge=(1, 2), delay_ms=500.0),
        LossFault(edge=(1, 2), probability=0.2),
    )
    check_faults_edit(SetFaults(new), RING)  # the supervisor's own check: accepted
    assert fault_panel.edge_fields(new, (1, 2)) == (500.0, 0.2)
    # delay 0 and loss 0: the edge's delay and loss go, its jitter stays
    assert fault_panel.with_edge_faults(new, (1, 2), delay_ms=0.0, probability=0.0) == (jitter, other, every)
    # "*" is the faults of edge "*" only
    assert fault_panel.with_edge_faults(old, "*", delay_ms=0.0, probability=0.5) == (
        *old[:3],
        old[4],
        LossFault(edge="*", probability=0.5),
    )
    assert fault_panel.edge_fields(old, "*") == (50.0, 0.0)


def test_clear_edge_removes_every_kind_on_that_edge_only():
    burst = BurstFault(edge=(1, 2), p_good_bad=0.1, p_bad_good=0.5)
    keep = (DelayFault(edge=(2, 3), delay_ms=100.0), LossFault(probability=0.3))
    faults = (DelayFault(edge=(1, 2), delay_ms=200.0), burst, *keep)
    assert fault_panel.without_edge_faults(faults, (1, 2)) == keep
    assert fault_panel.without_edge_faults(faults, "*") == faults[:3]


@pytest.mark.parametrize(
    ("delay_ms", "probability", "says"),
    [
        (-1.0, 0.0, "delay_ms: must be in [0, 10000]"),
        (20_000.0, 0.0, "delay_ms: must be in [0, 10000]"),
        (0.0, 1.5, "probability: must be in [0, 1]"),
    ],
)
def test_out_of_range_fields_are_refused_by_the_supervisors_check_with_the_reason(delay_ms, probability, says):
    faults = fault_panel.with_edge_faults((), (1, 2), delay_ms=delay_ms, probability=probability)
    with pytest.raises(Refused, match=re.escape(says)):
        check_faults_edit(SetFaults(faults), RING)


def test_a_fault_on_an_edge_not_in_the_graph_is_refused_and_can_be_cleared_from_the_list():
    stale = DelayFault(edge=(1, 3), delay_ms=100.0)  # left by a graph edit
    config = ring_config([stale])
    choices = fault_panel.edge_choices(config)
    assert choices == (fault_panel.EVERY_EDGE_CHOICE, "4 → 1", "1 → 2", "1 → 3", "2 → 3", "3 → 4")
    with pytest.raises(Refused, match="no edge 1 -> 3 in the graph"):
        check_faults_edit(SetFaults(config.faults), RING)
    cleared = fault_panel.without_edge_faults(config.faults, fault_panel.parse_choice("1 → 3"))
    check_faults_edit(SetFaults(cleared), RING)
    assert cleared == ()


def test_dropdown_entries_parse_back_and_others_are_refused():
    for choice in fault_panel.edge_choices(ring_config()):
        edge = fault_panel.parse_choice(choice)
        assert edge == "*" if choice == fault_panel.EVERY_EDGE_CHOICE else fault_panel.edge_name(edge) == choice
    for bad in ("1 -> 2", "1 → x", "", "1 → 2 → 3", "¹ → 2"):
        with pytest.raises(ValueError, match="not an edge"):
            fault_panel.parse_choice(bad)


@pytest.mark.parametrize(
    ("fields", "says"),
    [
        ((math.nan, 0.0), "delay (ms) must be a finite number"),
        ((0.0, math.inf), "loss probability must be a finite number"),
        (("500", 0.0), "delay (ms) must be a finite number"),
        ((True, 0.0), "delay (ms) must be a finite number"),
        ((0.0, None), "loss probability must be a finite number"),
    ],
)
def test_fields_that_are_not_numbers_are_refused_in_the_page(fields, says):
    reason = fault_panel.check_fields(*fields)
    assert reason is not None and says in reason


def test_stop_for_must_be_a_number_not_below_zero():
    assert fault_panel.check_fields(0.0, 0.0, stop_for_s=2.0) is None
    assert "must be >= 0" in fault_panel.check_fields(0.0, 0.0, stop_for_s=-1.0)
    assert "finite number" in fault_panel.check_fields(0.0, 0.0, stop_for_s=math.nan)


def test_what_acts_on_each_edge_follows_windows_traces_and_every_edge():
    faults = (
        DelayFault(delay_ms=50.0),  # every edge
        DelayFault(edge=(1, 2), delay_ms=200.0, start_s=5.0, end_s=10.0),
        TraceFault(edge=(2, 3), points_ms=((0.0, 10.0), (4.0, 300.0))),
        LossFault(edge=(3, 4), probability=0.2),
        LossFault(edge=(3, 4), probability=0.5),
        JitterFault(edge=(4, 1), jitter_ms=20.0),
        BurstFault(edge=(4, 1), p_good_bad=0.1, p_bad_good=0.5),
    )
    at_1 = fault_panel.acting_on_edges(faults, sorted(RING), 1.0)
    at_6 = fault_panel.acting_on_edges(faults, sorted(RING), 6.0)
    assert at_1[(1, 2)].delay_ms == 50.0 and at_6[(1, 2)].delay_ms == 250.0  # the window
    assert at_1[(2, 3)].delay_ms == 60.0 and at_6[(2, 3)].delay_ms == 350.0  # the trace
    assert at_1[(3, 4)].loss == pytest.approx(0.6)  # 1 - 0.8 * 0.5
    assert at_1[(4, 1)].jitter_ms == 20.0 and at_1[(4, 1)].burst
    assert fault_panel.edge_label((3, 4), at_1[(3, 4)]) == "3 → 4: 50 ms · loss 60 %"
    assert fault_panel.edge_label((4, 1), at_1[(4, 1)]) == "4 → 1: 50 ms · ±20 ms · burst loss"
    assert fault_panel.acting_on_edges((DelayFault(edge=(1, 2), delay_ms=0.0),), RING, 0.0) == {}  # nothing acts
    assert fault_panel.acting_on_edges(faults[1:2], RING, 10.0) == {}  # the window is over
    assert fault_panel.acting_text(None) == "–"


def rows_with_ages(ages: dict[int, dict[int, float]], old: set[int] = frozenset()) -> list[ProcessRow]:
    return [
        ProcessRow("agent", str(i), True, Status("agent", i, 1, 1, 0, share_age_s=a), 5.0 if i in old else 0.5)
        for i, a in ages.items()
    ]


def test_the_table_shows_per_edge_share_ages_and_each_agents_largest():
    config = ring_config([DelayFault(edge=(1, 2), delay_ms=500.0)])
    rows = rows_with_ages({1: {4: 0.0}, 2: {1: 0.5}, 3: {2: 0.01}}, old={3})
    table = fault_panel.edges_markdown(config, rows, {"agent/1", "agent/2", "agent/4"}, 3.0)
    assert "| 1 → 2 | 500 ms | 0.50 |" in table
    assert "| 2 → 3 | – | 0.01 (old) |" in table  # agent 3's newest status is 5 s old
    assert "| 3 → 4 | – | – |" in table  # agent 4 has sent no status
    assert "| agent 2 | yes | 0.50 |" in table and "| agent 3 | **no** | 0.01 (old) |" in table
    assert "| agent 4 | yes | – |" in table
    assert fault_panel.faults_markdown(config).endswith("- delay 500 ms on 1 -> 2")
    assert "none" in fault_panel.faults_markdown(ring_config())


def test_the_model_hands_the_agents_share_ages_to_the_table():
    sc = load(PAPER)
    model = DashboardModel(sc)
    model.on_token("alive/agent/2", True)
    model.on_status(Status("agent", 2, 5, 6, 0, 1.0, 1, share_age_s={1: 0.5}), 10.0)
    model.on_status(Status("agent", 3, 5, 6, 0, 1.0, 1, share_age_s={2: -1.0}), 10.0)  # not valid: dropped
    snap = model.snapshot(11.0)
    table = fault_panel.edges_markdown(initial_config(sc), snap.processes, snap.alive, snap.t_s)
    assert "| 1 → 2 | – | 0.50 |" in table and "| 2 → 3 | – | – |" in table
    assert model.rejected_by_key()  # the negative age was counted


def test_process_choices_are_the_agents_then_the_router_and_recorder_if_seen():
    assert fault_panel.process_choices([1, 2]) == ("agent/1", "agent/2")
    assert fault_panel.process_choices([1], {"router/0", "plant/0", "recorder/0"}) == (
        "agent/1",
        "router/0",
        "recorder/0",
    )


def test_faulty_edges_are_split_from_the_others_and_keep_their_sideways_shift():
    positions = {1: (0.0, 0.0, 1.0), 2: (2.0, 0.0, 1.0), 3: (0.0, 3.0, 1.0)}
    edges = {(1, 2): "wired", (2, 1): "wired", (3, 1): "down"}
    arrows = scene.edge_arrow_points(positions, edges, clearance_m=0.25, lateral_m=0.1)
    points, colours = scene.arrow_arrays(arrows, edges, {(1, 2)}, scene.FAULTY_EDGE_COLOURS)
    assert points.shape == (1, 2, 3) and tuple(colours[0]) == scene.FAULT_COLOUR
    assert abs(points[0][0][1]) == pytest.approx(0.1)  # shifted: 2 -> 1 is drawn too
    rest, rest_colours = scene.arrow_arrays(arrows, edges, {(2, 1), (3, 1)})
    assert [tuple(c) for c in rest_colours] == [scene.EDGE_COLOURS["wired"], scene.EDGE_COLOURS["down"]]
    assert scene.arrow_arrays(arrows, edges, set())[0].shape == (0, 2, 3)
    all_points, _ = scene.edge_arrows(positions, edges, clearance_m=0.25, lateral_m=0.1)
    assert np.allclose(np.concatenate([points, rest]), all_points)  # the same arrows, split


def test_dashes_cover_the_segment_in_dash_and_gap_steps():
    segment = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    d = scene.dashes(segment, dash_m=0.1, gap_m=0.15)
    assert d.shape == (4, 2, 3)  # starts at 0, 0.25, 0.5, 0.75
    assert np.allclose(d[:, 0, 0], [0.0, 0.25, 0.5, 0.75]) and np.allclose(d[:, 1, 0], [0.1, 0.35, 0.6, 0.85])
    assert np.allclose(d[:, :, 1:], 0.0)
    last = scene.dashes(np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.3]]]), dash_m=0.2, gap_m=0.05)
    assert np.allclose(last[-1][:, 2], [0.25, 0.3])  # the last dash ends at the segment's end
    assert scene.dashes(np.zeros((0, 2, 3))).shape == (0, 2, 3)

"""The dashboard's pure drawing, model and panel code (the page itself in headless
Chromium is tested in ``tests/browser/``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from corral import scene
from corral.config import initial_config
from corral.dashboard import panels
from corral.dashboard.state import DashboardModel
from corral.messages import Config, EdgeWeight, GroundContact, OffsetTransition, State, Status
from corral.offsets import ConstantOffset, offset_at
from corral.scenario import load

from conftest import TOPOLOGIES

PAPER = TOPOLOGIES / "paper-sim.toml"


# ---------------------------------------------------------------------------------------
# pure scene code
# ---------------------------------------------------------------------------------------
def test_box_edges_are_the_twelve_edges_of_the_box():
    lo, hi = np.array([-3.5, -3.5, 0.0]), np.array([3.5, 3.5, 4.0])
    edges = scene.box_edges(lo, hi)
    assert edges.shape == (12, 2, 3)
    d = np.abs(edges[:, 1] - edges[:, 0])
    assert np.all((d > 0).sum(axis=1) == 1)  # each along exactly one axis
    assert sorted(np.round(d.max(axis=1), 9)) == sorted([7.0] * 8 + [4.0] * 4)
    corners = {tuple(p) for p in edges.reshape(-1, 3)}
    assert len(corners) == 8 and all(all(c[k] in (lo[k], hi[k]) for k in range(3)) for c in corners)


def test_box_extent_spans_positions_on_an_unbounded_axis():
    lo, hi = scene.box_extent([(-1.0, 1.0), None, (0.0, 2.0)], [(0.0, 5.0, 1.0), (0.0, -2.0, 1.0)], margin_m=0.5)
    assert lo.tolist() == [-1.0, -2.5, 0.0] and hi.tolist() == [1.0, 5.5, 2.0]


def test_quaternion_matrix_rotates_x_to_y_for_a_quarter_turn_of_yaw():
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    assert np.allclose(scene.quat_matrix(q) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = scene.quat_matrix(rng.normal(size=4))
        assert np.allclose(r @ r.T, np.eye(3)) and math.isclose(np.linalg.det(r), 1.0)


def test_quadrotor_frame_is_posed_by_position_and_quaternion():
    arm = 0.2
    body = scene.quad_body_segments(arm)
    tips = sorted(tuple(float(x) for x in np.round(p, 9)) for p in body[:2].reshape(-1, 3))
    a = round(arm / math.sqrt(2.0), 9)
    assert tips == sorted([(a, a, 0.0), (-a, -a, 0.0), (a, -a, 0.0), (-a, a, 0.0)])  # motors on the diagonals
    nose = body[-1]
    assert np.allclose(nose[0], 0.0) and nose[1][0] > 0 and np.allclose(nose[1][1:], 0.0)
    p = np.array([1.0, 2.0, 3.0])
    assert np.allclose(scene.quad_segments(p, (1.0, 0.0, 0.0, 0.0), arm), body + p)
    yawed = scene.quad_segments(p, (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)), arm)
    assert np.allclose(yawed[-1][1] - p, [0.0, 0.8 * arm, 0.0])  # the nose now points along +y
    assert np.allclose(
        np.linalg.norm(yawed.reshape(-1, 3) - p, axis=1), np.linalg.norm(body.reshape(-1, 3), axis=1)
    )  # rigid


def test_arrows_stop_short_of_the_markers_and_pairs_sit_side_by_side():
    a, b = np.array([0.0, 0.0, 1.0]), np.array([2.0, 0.0, 1.0])
    pts = scene.arrow_points(a, b, clearance_m=0.25)
    assert np.allclose(pts, [[0.25, 0.0, 1.0], [1.75, 0.0, 1.0]])
    assert scene.arrow_points(a, a + [0.4, 0.0, 0.0], clearance_m=0.25) is None
    fwd = scene.arrow_points(a, b, clearance_m=0.25, lateral_m=0.1)
    back = scene.arrow_points(b, a, clearance_m=0.25, lateral_m=0.1)
    assert np.isclose(abs(fwd[0][1] - back[0][1]), 0.2)  # shifted to opposite sides
    assert np.allclose(fwd[:, 2], 1.0)  # sideways is horizontal

    positions = {1: a, 2: b, 3: np.array([0.0, 3.0, 1.0])}
    edges = {(1, 2): "wired", (2, 1): "down", (3, 1): "unconfigured", (4, 1): "down"}  # 4 has no position
    points, colours = scene.edge_arrows(positions, edges, clearance_m=0.25, lateral_m=0.1)
    assert points.shape == (3, 2, 3) and colours.shape == (3, 3)
    by_pair = dict(zip(sorted(k for k in edges if k[0] in positions), map(tuple, colours)))
    assert by_pair[(1, 2)] == scene.EDGE_COLOURS["wired"] and by_pair[(2, 1)] == scene.EDGE_COLOURS["down"]
    assert by_pair[(3, 1)] == scene.EDGE_COLOURS["unconfigured"]
    empty_points, empty_colours = scene.edge_arrows({}, edges)
    assert empty_points.shape == (0, 2, 3) and empty_colours.shape == (0, 3)


def test_the_first_camera_projects_its_look_at_point_to_the_centre_and_up_is_up():
    lo, hi = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 4.0])
    camera = scene.initial_camera(lo, hi)
    position, look_at, _ = (np.asarray(v) for v in camera)
    (centre, above, right_of, nearer) = scene.project_px(
        [look_at, look_at + [0.0, 0.0, 1.0], look_at + [1.0, 1.0, 0.0], (look_at + position) / 2.0], camera, (600, 1000)
    )
    assert np.allclose(centre, [300.0, 500.0])
    assert above[1] < 500.0 and np.isclose(above[0], 300.0)  # y down, z up: straight up the canvas
    assert right_of[0] > 300.0  # the camera is at the front right: +x +y is to the right
    assert np.allclose(nearer, centre)  # on the line of sight
    # the vertical field of view: a point tan(fov/2) * depth above the look-at point is at the top
    depth = np.linalg.norm(look_at - position)
    forward = (look_at - position) / depth
    true_up = np.cross(np.cross(forward, [0.0, 0.0, 1.0]), forward)
    top = look_at + true_up / np.linalg.norm(true_up) * depth * math.tan(scene.CAMERA_FOV_RAD / 2.0)
    assert np.allclose(scene.project_px([top], camera, (600, 1000))[0], [300.0, 0.0])


@pytest.mark.parametrize(
    "configured, wired, alive, expected",
    [
        (True, True, {1, 2}, "wired"),
        (True, False, {1, 2}, "down"),
        (True, True, {2}, "down"),  # the sender is gone: nothing arrives on the wire
        (False, True, {1, 2}, "unconfigured"),
        (False, False, {1, 2}, None),
    ],
)
def test_edge_state_comes_from_the_tokens(configured, wired, alive, expected):
    wires = {(1, 2)} if wired else set()
    assert scene.edge_state(1, 2, configured=configured, wires=wires, alive_agents=alive) == expected


def test_trail_keeps_the_last_seconds_and_restarts_when_time_goes_back():
    trail = scene.Trail(length_s=1.0)
    for k in range(31):
        trail.append(k * 0.1, (k * 0.1, 0.0, 0.0))
    pts = trail.points()
    assert pts[0][0] == pytest.approx(2.0) and pts[-1][0] == pytest.approx(3.0) and len(trail) == 11
    assert trail.segments().shape == (10, 2, 3)
    trail.append(0.5, (9.0, 9.0, 9.0))
    assert len(trail) == 1 and trail.segments().shape == (0, 2, 3)
    segments, colours = scene.trail_segments([pts, np.zeros((1, 3))], [(255, 0, 0), (0, 0, 255)])
    assert segments.shape == (10, 2, 3) and colours.shape == (10, 2, 3)
    assert tuple(colours[-1][1]) == (255, 0, 0) and colours[0][0][1] > 200  # fades from near white


# ---------------------------------------------------------------------------------------
# the model and the panels' text, fed by hand
# ---------------------------------------------------------------------------------------
def state(tick: int, t_s: float, pos, version: int = 0) -> State:
    return State(tick, t_s, tuple(pos), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), version)


def feed(
    model: DashboardModel, sc, t_s: float, *, version: int = 0, wall_s: float | None = None, shift=(0.0, 0.0, 0.0)
):
    """Every UAV at its offset plus ``shift`` (so all betas equal ``shift``)."""
    tick = round(t_s * 100)
    for u in sc.uav:
        d = offset_at(u.offset, t_s).value
        model.on_state(
            u.id, state(tick, t_s, [d[k] + shift[k] for k in range(3)], version), t_s if wall_s is None else wall_s
        )


def test_model_betas_use_the_adopted_offsets_from_when_the_version_was_first_seen():
    sc = load(PAPER)
    model = DashboardModel(sc)
    feed(model, sc, 1.0, shift=(0.1, 0.2, 2.0))
    snap = model.snapshot(1.0)
    assert snap.spread_m == pytest.approx(0.0, abs=1e-12)
    assert snap.mean_beta_m == pytest.approx((0.1, 0.2, 2.0))
    new = ConstantOffset(value=(0.5, 0.0, 0.0))
    base = initial_config(sc)
    v1 = Config(1, base.edges, {**base.offsets, 1: OffsetTransition(sc.uav[0].offset, new, 2.0)})
    model.on_config(v1)
    model.on_state(1, state(500, 5.0, (0.5, 0.0, 2.0), version=1), 5.0)  # adopted at t = 5 s
    assert model.snapshot(5.0).betas_m[1] == pytest.approx(
        tuple(np.subtract((0.5, 0.0, 2.0), offset_at(sc.uav[0].offset, 5.0).value))
    )
    model.on_state(1, state(800, 8.0, (0.5, 0.0, 2.0), version=1), 8.0)  # transition over: the new offset
    assert model.snapshot(8.0).betas_m[1] == pytest.approx((0.0, 0.0, 2.0))
    assert model.snapshot(8.0).adopted_version == 1 and model.snapshot(8.0).config.version == 1


def test_model_edges_processes_and_prediction_follow_tokens_and_configs():
    sc = load(PAPER)
    model = DashboardModel(sc)
    for i in sc.ids:
        model.on_token(f"alive/agent/{i}", True)
    for j, i in [(1, 2), (2, 3), (3, 4)]:
        model.on_token(f"wire/{j}/{i}", True)
    model.on_token("wire/2/1", True)  # wired, not configured
    model.on_status(Status("plant", 0, 10, 20, 3), 0.0)
    model.on_status(Status("agent", 3, 5, 6, 0, 1.0, 0, governor_active_s=1.25, saturated_ticks=7), 0.0)
    snap = model.snapshot(1.0)
    assert snap.edges == {(1, 2): "wired", (2, 3): "wired", (3, 4): "wired", (4, 1): "down", (2, 1): "unconfigured"}
    rows = {(r.role, r.ident): r for r in snap.processes}
    assert rows[("agent", "1")].alive and not rows[("plant", "0")].alive and rows[("plant", "0")].status.malformed == 3
    table = panels.processes_markdown(snap.processes)
    assert "| plant 0 | **no** | 10 | 20 | 3 |  |" in table
    assert "| agent 3 | yes | 5 | 6 | 0 | 1.2 / 7 |" in table  # the governor's seconds / saturated ticks
    onboard = panels.processes_markdown(snap.processes, vehicle_on_agent=False)  # (the vehicle's loops have them)
    assert "| agent 3 | yes | 5 | 6 | 0 | onboard |" in onboard
    assert "| 1 | 4 (1) | 4 → 1 **down**, 2 → 1 unwiring |" in panels.hears_markdown(snap.config, snap.edges, sc.ids)
    model.on_token("alive/agent/2", False)
    snap = model.snapshot(1.0)
    assert snap.edges[(1, 2)] == "down" and snap.edges[(2, 3)] == "down" and snap.edges[(3, 4)] == "wired"
    assert (2, 1) not in snap.edges
    assert snap.predicted_valid and snap.predicted_beta_m == pytest.approx([-0.262, -0.262, 3.6186], abs=1e-3)
    base = initial_config(sc)
    model.on_config(Config(1, base.edges[:3], base.offsets))
    model.on_config(Config(2, base.edges, base.offsets))  # back to the scenario's graph: still not the prediction
    assert not model.snapshot(1.0).predicted_valid
    table = panels.hears_markdown(model.snapshot(1.0).config, model.snapshot(1.0).edges, sc.ids)
    assert (
        "| 2 | 1 (1) | 1 → 2 **down** |" in table and "| 1 | 4 (1) | 4 → 1 **down** |" in table
    )  # 2 -> 1: its sender is gone


def test_the_topology_tab_states_the_robustness_of_the_graph_in_force_and_whether_f_holds():
    """paper-sim's directed ring is 1-robust, fine for f = 0 and naming the deficiency for
    f = 1; (1, 2)-robust: of two disjoint arcs each has one UAV hearing from outside it, and
    no set fewer. K_4 (every pair both ways) is 2-robust, below 2f+1 = 3, and (2, 4)-robust:
    a set of 1 or 2 has every UAV hearing 2 outside it, so no pair breaks any s. 1 -> 2 -> 3
    alone has no spanning tree (1 and 4 hear no one)."""
    sc = load(PAPER)
    ring = initial_config(sc)
    assert panels.robustness_markdown(ring, sc.ids, 0) == (
        "**robustness** 1-robust · (1, 2)-robust · **f** 0, the paper's law"
    )
    text = panels.robustness_markdown(ring, sc.ids, 1)
    assert "**f** 1: **not tolerated** with up to f liars among any UAV's in-neighbours (needs 3-robust)" in text
    assert "**not tolerated** with up to f in all (needs (2, 2)-robust)" in text
    assert "neither of {1} and {2, 3, 4} is 3-reachable" in text
    k4 = Config(1, tuple(EdgeWeight(j, i, 1.0) for i in sc.ids for j in sc.ids if i != j), ring.offsets)
    assert panels.robustness_markdown(k4, sc.ids, 1).startswith("**robustness** 2-robust · (2, 4)-robust")
    assert "with up to f in all" in panels.robustness_markdown(k4, sc.ids, 1)
    broken = Config(2, ring.edges[:2], ring.offsets)  # 1 -> 2 -> 3; 4 hears no one, nor does 1
    assert panels.robustness_markdown(broken, sc.ids, 0).endswith("· **no spanning tree**")


def test_the_uav_table_shows_each_uav_s_watchdog_step_from_the_plant_s_status():
    sc = load(PAPER)
    model = DashboardModel(sc)
    assert "watchdog" not in panels.uav_markdown(model.snapshot(1.0), sc.ids)  # lockstep, or no status yet
    steps = {1: "fly", 2: "onboard", 3: "hold-position", 4: "hold-setpoint"}
    model.on_status(Status("plant", 0, 10, 20, 0, watchdog=steps), 0.0)
    table = panels.uav_markdown(model.snapshot(1.0), sc.ids)
    assert "| watchdog |" in table.splitlines()[0]
    rows = {line.split("|")[1].strip(): line.split("|")[-2].strip() for line in table.splitlines()[2:]}
    assert rows == {"UAV 1": "fly", "UAV 2": "onboard", "UAV 3": "**hold-position**", "UAV 4": "**hold-setpoint**"}
    model.on_status(Status("plant", 0, 11, 21, 0, watchdog={1: "nonsense"}), 0.5)  # not a step: refused
    assert model.snapshot(1.0).watchdog == steps and model.rejected.by_key


def test_the_status_panel_shows_a_flip_and_a_ground_contact_from_the_plant_s_status():
    sc = load(PAPER)
    model = DashboardModel(sc)
    assert "**events** –" in panels.status_markdown(model.snapshot(1.0), clock="realtime", swarm="s")  # not heard yet
    model.on_status(Status("plant", 0, 10, 20, 0, t_s=1.0), 0.0)
    assert "**events** none" in panels.status_markdown(model.snapshot(1.0), clock="realtime", swarm="s")
    events = dict(flipped_at_s={3: 1.317, 9: 0.5}, ground_contact={2: GroundContact("floor", 4.1)})  # 9: no such UAV
    model.on_status(Status("plant", 0, 11, 21, 0, t_s=5.0, **events), 1.0)
    text = panels.status_markdown(model.snapshot(2.0), clock="realtime", swarm="s")
    assert "**events** ⚠ **UAV 3 flipped at 1.32 s · UAV 2 at the box's floor from 4.10 s**" in text, text
    assert "UAV 9" not in text
    for bad in (dict(flipped_at_s={1: math.nan}), dict(ground_contact={1: GroundContact("wall", 1.0)})):
        model.on_status(Status("plant", 0, 12, 22, 0, t_s=6.0, **bad), 2.0)  # refused: the events stay
        assert "UAV 3 flipped at 1.32 s" in panels.status_markdown(model.snapshot(3.0), clock="realtime", swarm="s")
    assert sum(model.rejected.by_key["status/plant/0"].values()) == 2


def test_model_history_real_time_factor_and_stall():
    sc = load(PAPER)
    model = DashboardModel(sc, sample_dt_s=0.05)
    for k in range(101):  # 1 s of states at 100 Hz, on a wall clock running at half speed
        feed(model, sc, k * 0.01, wall_s=k * 0.02, shift=(0.0, 0.0, 1.0 + 0.001 * k))
    snap = model.snapshot(2.0)
    assert snap.real_time_factor == pytest.approx(0.5, rel=0.05)
    hist = snap.history
    assert 19 <= len(hist) <= 21 and np.all(np.diff(hist[:, 0]) >= 0.05 - 1e-9)
    assert np.allclose(hist[:, 1], 0.0, atol=1e-9)  # same beta for all: no spread
    assert hist[-1][2] == pytest.approx(1.1, abs=1e-3)  # margin of beta_z = 1.1 to the floor
    assert model.snapshot(2.0 + 1.5).real_time_factor == 0.0  # no state for 1.5 s: paused or stalled
    assert model.snapshot(2.0, with_trails=False, with_text=False).history is None


def test_formation_editor_reads_and_rebuilds_the_paper_square():
    sc = load(PAPER)
    form = panels.formation_of(initial_config(sc), sc.ids)
    assert form.kind == "circle" and form.radius_m == 1.2 and form.phase_step_rad == pytest.approx(-math.pi / 2)
    assert panels.offsets_of(form, sc.ids) == {u.id: u.offset for u in sc.uav}
    form.kind = "constant"
    constants = panels.offsets_of(form, sc.ids)
    assert isinstance(constants[2], ConstantOffset) and constants[2].value == pytest.approx((0.0, -1.2, 0.0), abs=1e-9)
    form.kind = "none"
    assert set(panels.offsets_of(form, sc.ids).values()) == {None}
    assert len(panels.candidate_edges(sc.ids, [(1, 2)])) == 12
    assert panels.candidate_edges(list(range(1, 13)), [(1, 2)], [(3, 2)]) == [(1, 2), (3, 2)]
    cfg = Config(3, (EdgeWeight(1, 2, 1.0),), {})
    assert panels.edges_with_weights(cfg, {(1, 2): 0.5, (2, 3): 9.0}) == (EdgeWeight(1, 2, 0.5),)

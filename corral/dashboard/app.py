"""The viser side of the dashboard: the 3D scene, the GUI panels and their callbacks.

:class:`DashboardApp` builds everything once on a ``viser.ViserServer``; :meth:`draw` is
called by the process's draw thread with a :class:`corral.dashboard.state.Snapshot` (about 30 Hz)
and updates poses every call, trails and arrows at a third of that, text and plots at
about 2 Hz; a scene that has not moved is not sent again, so a browser idles. viser's
scene and GUI state are shared by every browser, and a browser that connects late is sent
all of it.

Edits: every control sends one edit through ``send_edit`` (the process passes
:func:`corral.net.edits.request_edit` on its own session: the supervisor's ``config/edit``
request); the reply shows in the feedback line at the top ("Accepted: ..." or
"Refused: <reason>"), and a refused toggle springs back. The Faults tab
(:mod:`corral.dashboard.faults_tab`) sends edge faults as edits too, and process faults through
``send_fault`` (:func:`corral.net.process_faults.request_fault`: the supervisor's
``fault/process`` request) and link faults through ``send_link``
(:func:`corral.net.link_faults.request_link_fault`: ``fault/link``), their replies shown
the same way. An edge with an edge fault acting on it is drawn apart: a thinner arrow,
purple while wired, and a label with what acts on it (``1 → 2: 500 ms · loss 20 %``). The controls follow the
configuration the supervisor publishes, so every browser sees the same. Every edit and
its answer is logged on stderr. Reads and writes no Zenoh key itself.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Optional

import numpy as np
import viser

from corral import scene
from corral.config import initial_config
from corral.dashboard import fault_panel, labels, panels
from corral.dashboard.faults_tab import FaultsTab
from corral.dashboard.panels import Formation
from corral.dashboard.state import Snapshot
from corral.faults.link import LinkFault, LinkReply
from corral.messages import (
    AddEdge,
    Config,
    EdgeWeight,
    Edit,
    EditReply,
    Pause,
    ProcessFault,
    ProcessFaultReply,
    RemoveEdge,
    Reset,
    SetEdges,
    SetOffset,
)
from corral.scenario import Scenario

SendEdit = Callable[[Edit], Optional[EditReply]]
SendFault = Callable[[ProcessFault], Optional[ProcessFaultReply]]
SendLink = Callable[[LinkFault], Optional[LinkReply]]
ARM_M = 0.15  # drawn arm length (a Crazyflie's is 0.046 m: scaled up to be seen in the box)
BETA_RADIUS_M = 0.05
CLEARANCE_M = 0.22  # arrows stop this far from the UAV centres
SHAFT_M, HEAD_M = 0.012, 0.04  # an edge's arrow: shaft and head radius
FAULTY_SHAFT_M, FAULTY_HEAD_M = 0.006, 0.03  # an edge with an edge fault acting: thinner
DASH_PX = 4.0  # a faulty edge's dashes: this wide on screen
MEAN_LABEL_AT, PREDICTED_LABEL_AT = (0.0, 0.0, -0.1), (0.0, 0.0, 0.16)  # their labels, from their markers, m
FAULT_LABEL_ABOVE_M = 0.06  # a faulty edge's label sits this far above its arrow's middle
SLOW_EVERY, TEXT_EVERY = 3, 15  # frames between trail/arrow/label updates, text/plot updates
CANVAS_PX = (640, 1000)  # the 3D canvas between the two panels of a 1400 x 1000 page, until a browser says
NODES_PER_UAV_UP_TO = 12  # past this many UAVs every body is one instance of one batched mesh, every beta one point
TOGGLES_UP_TO = 12  # with at most this many UAVs every candidate edge gets a toggle and a weight box
PLOT_EVERY_UAV_UP_TO = 12  # past this many UAVs the beta plots show the swarm's percentiles, and the UAVs picked
PLOT_PICKS = 4  # UAVs a plot of percentiles shows besides them, at most
PERCENTILES = (0, 25, 50, 75, 100)
BAND_STROKES = ("#999", "#555", "#000", "#555", "#999")


class DashboardApp:
    def __init__(
        self,
        server: viser.ViserServer,
        scenario: Scenario,
        *,
        send_edit: SendEdit,
        send_fault: SendFault,
        send_link: Optional[SendLink] = None,
        presets: Mapping[str, tuple[EdgeWeight, ...]],
        clock: str,
        swarm: str,
    ) -> None:
        self.server, self.scenario, self.send_edit, self.send_fault = server, scenario, send_edit, send_fault
        self.send_link = send_link  # (fault/link: the Faults tab's link faults)
        self.ids = list(scenario.ids)
        self.clock, self.swarm = clock, swarm
        self.presets = dict(presets)
        self.colours = {i: scene.uav_colour(k) for k, i in enumerate(self.ids)}
        self.config: Optional[Config] = None  # newest seen by draw()
        self._edit_lock = threading.Lock()
        self._fault_lock = threading.Lock()  # (a restart's answer may take seconds: edits need not wait)
        self._frame = 0
        self._history_revision = -1
        self._text: dict[str, str] = {}
        self._scene_key: object = None
        self._last_text_snap: Optional[Snapshot] = None
        self._adjacency_key: object = None
        server.scene.set_up_direction("+z")
        # No environment map: with one, a software-rendered (SwiftShader) browser spends a
        # whole core re-lighting even a static scene; the default lights suffice, unshadowed.
        server.scene.configure_environment_map(hdri=None)
        server.scene.configure_default_lights(True, cast_shadow=False)
        server.gui.configure_theme(control_width="large", show_share_button=False)
        self._build_scene()
        self._build_gui()

    # -- scene -------------------------------------------------------------------------
    def _build_scene(self) -> None:
        s = self.server.scene
        bounds = self.scenario.box.bounds
        lo, hi = scene.page_box(bounds, [u.position for u in self.scenario.uav])
        centre, dims = (lo + hi) / 2.0, hi - lo
        ground_z = lo[2] if bounds[2] is not None else 0.0
        s.add_grid(
            "/ground",
            width=float(dims[0]) + 4.0,
            height=float(dims[1]) + 4.0,
            plane="xy",
            cell_size=0.5,
            section_size=1.0,
            position=(float(centre[0]), float(centre[1]), float(ground_z)),
        )
        if any(b is not None for b in bounds):  # its 12 edges (a wireframe add_box also draws face diagonals)
            s.add_line_segments("/box", scene.box_edges(lo, hi), scene.BOX_COLOUR, thickness=0.015)
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = scene.initial_camera(lo, hi)
        n = len(self.ids)
        starts = np.array([next(u for u in self.scenario.uav if u.id == i).position for i in self.ids], dtype=float)
        colours = np.array([self.colours[i] for i in self.ids], dtype=np.uint8)
        self.batched = n > NODES_PER_UAV_UP_TO
        self.uav_frames, self.uav_bodies, self.beta_markers = {}, {}, {}
        self.bodies = self.betas = None
        if not self.batched:  # a small swarm: each UAV its X frame in its colour, unlit, and its beta sphere
            body = scene.quad_body_segments(ARM_M)
            for i, p in zip(self.ids, starts):
                self.uav_frames[i] = s.add_frame(f"/uav/{i}", show_axes=False, position=tuple(p))
                self.uav_bodies[i] = s.add_line_segments(f"/uav/{i}/body", body, self.colours[i], thickness=0.012)
                self.beta_markers[i] = s.add_icosphere(
                    f"/beta/uav{i}", radius=BETA_RADIUS_M, color=self.colours[i], visible=False
                )
        else:  # every UAV one instance of one mesh: a pose update is one message whatever the swarm's size
            vertices, faces = scene.quad_body_mesh(ARM_M)
            self.bodies = s.add_batched_meshes_simple(
                "/uavs",
                vertices,
                faces,
                batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                batched_positions=starts,
                batched_colors=colours,
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
            )
            self.bodies.on_click(self._on_uav_click)
            self.betas = s.add_point_cloud(
                "/betas", starts, colours, point_size=2 * BETA_RADIUS_M, point_shape="circle", visible=False
            )
        self.uav_labels: dict[int, viser.LabelHandle] = {}  # made when first shown (labels.pick_labels)
        self.picked: Optional[int] = None  # the UAV clicked in the scene: labelled first
        self.mean_marker = s.add_icosphere("/beta/mean", radius=0.07, color=(40, 40, 40), visible=False)
        self.mean_label = s.add_label("/beta/mean/label", "mean β", position=MEAN_LABEL_AT, anchor="top-center")
        self.predicted_marker = s.add_icosphere(
            "/beta/predicted", radius=0.13, color=(230, 170, 0), wireframe=True, visible=False
        )
        self.predicted_label = s.add_label(
            "/beta/predicted/label", "predicted β", position=PREDICTED_LABEL_AT, anchor="bottom-center"
        )
        self._labelled: set[object] = {"mean", "predicted"}
        self.arrows: Optional[viser.ArrowsHandle] = None
        self.faulty_arrows: Optional[viser.ArrowsHandle] = None
        self.fault_dashes: Optional[viser.LineSegmentsHandle] = None
        self.fault_labels: dict[tuple[int, int], viser.LabelHandle] = {}
        self.trails: Optional[viser.LineSegmentsHandle] = None

    def _draw_arrows(self, snap: Snapshot) -> None:
        """The edges' arrows; those with an edge fault acting apart, dashed and labelled."""
        acting = fault_panel.acting_on_edges(snap.config.faults, snap.edges, snap.t_s)
        arrows = scene.edge_arrow_points(snap.positions_m, snap.edges, clearance_m=CLEARANCE_M)
        points, colours = scene.arrow_arrays(arrows, snap.edges, set(snap.edges) - set(acting))
        self.arrows = self._arrow_set(self.arrows, "/edges", points, colours, SHAFT_M, HEAD_M)
        points, colours = scene.arrow_arrays(arrows, snap.edges, set(acting), scene.FAULTY_EDGE_COLOURS)
        self.faulty_arrows = self._arrow_set(
            self.faulty_arrows, "/faulty_edges", points, colours, FAULTY_SHAFT_M, FAULTY_HEAD_M
        )
        self._draw_fault_dashes(scene.dashes(points) if len(points) else np.zeros((0, 2, 3)))
        self._draw_fault_labels(arrows, acting)

    def _draw_fault_dashes(self, segments: np.ndarray) -> None:
        if len(segments) == 0:
            if self.fault_dashes is not None and self.fault_dashes.visible:
                self.fault_dashes.visible = False
            return
        if self.fault_dashes is None or self.fault_dashes.points.shape != segments.shape:
            if self.fault_dashes is not None:
                self.fault_dashes.remove()
            self.fault_dashes = self.server.scene.add_line_segments(
                "/fault_dashes", segments, scene.FAULT_COLOUR, thickness=DASH_PX, thickness_units="screen"
            )
        else:
            self.fault_dashes.points = segments
            self.fault_dashes.visible = True

    def _arrow_set(
        self,
        handle: Optional[viser.ArrowsHandle],
        name: str,
        points: np.ndarray,
        colours: np.ndarray,
        shaft_m: float,
        head_m: float,
    ) -> Optional[viser.ArrowsHandle]:
        """``handle`` showing these arrows (a new one if their number changed), hidden if none."""
        if len(points) == 0:
            if handle is not None and handle.visible:
                handle.visible = False
            return handle
        if handle is None or handle.points.shape != points.shape:
            if handle is not None:
                handle.remove()
            return self.server.scene.add_arrows(
                name, points, colours, shaft_radius=shaft_m, head_radius=head_m, head_length=0.1
            )
        handle.points, handle.colors = points, colours
        handle.visible = True
        return handle

    def _draw_fault_labels(
        self, arrows: dict[tuple[int, int], np.ndarray], acting: dict[tuple[int, int], fault_panel.Acting]
    ) -> None:
        """One label per faulty edge, above its arrow's middle (``/fault_labels/<j>-<i>``)."""
        for edge in [e for e in self.fault_labels if e not in acting or e not in arrows]:
            self.fault_labels.pop(edge).remove()
        for edge, what in acting.items():
            if edge not in arrows:
                continue
            middle = arrows[edge].mean(axis=0) + np.array([0.0, 0.0, FAULT_LABEL_ABOVE_M])
            text, position = fault_panel.edge_label(edge, what), tuple(float(x) for x in middle)
            label = self.fault_labels.get(edge)
            if label is None:
                name = f"/fault_labels/{edge[0]}-{edge[1]}"
                self.fault_labels[edge] = self.server.scene.add_label(
                    name, text, position=position, anchor="bottom-center"
                )
            else:
                if label.text != text:
                    label.text = text
                label.position = position

    def _draw_trails(self, snap: Snapshot) -> None:
        segments, colours = scene.trail_segments(
            [snap.trails[i] for i in self.ids], [self.colours[i] for i in self.ids]
        )
        if len(segments) == 0:
            return
        if self.trails is None or self.trails.points.shape != segments.shape:
            if self.trails is not None:
                self.trails.remove()
            self.trails = self.server.scene.add_line_segments("/trails", segments, colours, thickness=0.01)
        else:
            self.trails.points, self.trails.colors = segments, colours

    # -- GUI ---------------------------------------------------------------------------
    def _build_gui(self) -> None:
        g = self.server.gui
        self.feedback = g.add_markdown("Edits go to the supervisor; its answer shows here.")
        tabs = g.add_tab_group()
        with tabs.add_tab("Status", viser.Icon.HEART_RATE_MONITOR):
            self.status_md = g.add_markdown("waiting for the swarm…")
            self.swarm_md = g.add_markdown("")
            self.uav_sort = self.uav_page = None
            if len(self.ids) > panels.UAV_ROWS:  # a page of the table at a time, in the order asked
                self.uav_sort = g.add_dropdown("sort UAVs by", panels.SORTS, initial_value="margin")
                self.uav_page = g.add_slider("page", 1, panels.pages(len(self.ids)), 1, 1)
                self.uav_sort.on_update(lambda ev: self._redraw_text())
                self.uav_page.on_update(lambda ev: self._redraw_text())
            self.uav_md = g.add_markdown("")
            self.process_md = g.add_markdown("")
            g.add_markdown(
                "Markers: small discs are each UAV's β = p − Δ (inside the box); dark sphere: mean β; "
                "gold wire sphere: predicted consensus β. Arrows j → i: green wired, red down, "
                "orange being unwired; thin and purple (labelled): an edge fault acts on it."
            )
            self.labels_md = g.add_markdown("")
            g.add_button_group("camera on", ("the box", "the swarm")).on_click(
                lambda ev: self._aim_camera(ev.target.value)
            )
        with tabs.add_tab("Topology", viser.Icon.TOPOLOGY_STAR_3):
            self._build_topology()
        with tabs.add_tab("Formation", viser.Icon.CIRCLE_DOTTED):
            self._build_formation()
        with tabs.add_tab("Faults", viser.Icon.BOLT):
            self.faults_tab = FaultsTab(
                g,
                self.ids,
                initial_config(self.scenario),
                submit_edit=self._submit,
                submit_fault=self._submit_fault,
                submit_link=self._submit_link,
                refuse=self._refuse,
            )
        with tabs.add_tab("Run", viser.Icon.PLAYER_PLAY):
            for label, edit in (("Pause", Pause(True)), ("Resume", Pause(False)), ("Reset to scenario", Reset())):
                g.add_button(label).on_click(lambda ev, e=edit, name=label: self._submit(e, name.lower()))
            g.add_markdown(
                "Pause holds the simulation clock, in lockstep or realtime: every UAV stands still until Resume. "
                "Reset goes back to the scenario file's graph and offsets."
            )
        plots = g.add_panel()
        with plots.add_tab("Plots", viser.Icon.CHART_LINE):
            self._build_plots()
        plots.dock_left()
        plots.set_width(340)
        main = g.main_panel  # docked too, so neither panel hides the scene
        main.dock_right()
        main.set_width(420)

    def _build_topology(self) -> None:
        g = self.server.gui
        self.robustness_md = g.add_markdown("")
        small = len(self.ids) <= TOGGLES_UP_TO
        if not small:  # no toggle per edge: the form first, then the graph as a matrix
            self._build_edge_form()
            self.adjacency = g.add_image(
                panels.adjacency_rgb(initial_config(self.scenario), {}, self.ids), label="j → i", format="png"
            )
            g.add_markdown(
                "Row i hears column j (scenario order): green wired, red down, orange being unwired; "
                "a grid line every 5 UAVs. The table: whom **to i** hears."
            )
        self.hears_md = g.add_markdown("")
        names = sorted(self.presets)  # scenario files with the same UAV ids
        if names:
            first = self.scenario.name if self.scenario.name in names else names[0]
            self.preset = g.add_dropdown("preset", names, initial_value=first)
            g.add_button("Apply preset").on_click(
                lambda ev: self._submit(SetEdges(self.presets[self.preset.value]), f"preset {self.preset.value}")
            )
        self.edge_boxes, self.edge_weights = {}, {}
        if not small:
            return
        edges0 = [(e.from_, e.to) for e in self.scenario.edge]
        preset_edges = [[(e.from_id, e.to_id) for e in p] for p in self.presets.values()]
        candidates = panels.candidate_edges(self.ids, edges0, *preset_edges)
        weight0 = {(e.from_, e.to): e.weight for e in self.scenario.edge}
        with g.add_folder("Edges j → i (i hears j)"):
            for j, i in candidates:
                box = self.edge_boxes[(j, i)] = g.add_checkbox(f"{j} → {i}", (j, i) in weight0)
                self.edge_weights[(j, i)] = g.add_number(f"a {j} → {i}", weight0.get((j, i), 1.0), min=0.01, step=0.1)
                box.on_update(lambda ev, pair=(j, i): self._on_edge_toggle(ev, pair))
            g.add_button("Apply weights").on_click(lambda ev: self._apply_weights())
        with g.add_folder("Any edge j → i"):  # every pair, also those without a toggle above
            self._build_edge_form()

    def _build_edge_form(self) -> None:
        g = self.server.gui
        names = [str(i) for i in self.ids]
        self.pick_from = g.add_dropdown("from j", names, initial_value=names[0])
        self.pick_to = g.add_dropdown("to i", names, initial_value=names[-1])
        self.pick_weight = g.add_number("weight a", 1.0, min=0.01, step=0.1)
        g.add_button_group("edge", ("Add edge", "Remove edge", "Set weight")).on_click(
            lambda ev: self._pick_edge(ev.target.value)
        )
        self.pick_to.on_update(lambda ev: self._redraw_hears())

    def _build_formation(self) -> None:
        g = self.server.gui
        f = panels.formation_of(initial_config(self.scenario), self.ids)
        self.form_kind = g.add_dropdown("formation", ("circle", "constant", "none"), initial_value=f.kind)
        self.form_radius = g.add_number("radius (m)", f.radius_m, min=0.0, step=0.1)
        self.form_rate = g.add_number("rate (rad/s)", round(f.rate_rad_s, 6), step=0.05)
        self.form_phase = g.add_number("phase of the first UAV (rad)", round(f.phase_rad, 6), step=0.1)
        self.form_step = g.add_number("phase step between UAVs (rad)", round(f.phase_step_rad, 6), step=0.1)
        self.constants_m = dict(f.constants_m)  # what "constant" applies (the editors below write it)
        self.form_constants: dict[int, viser.GuiVector3Handle] = {}
        self.constant_uav = None
        if len(self.ids) <= TOGGLES_UP_TO:
            for i in self.ids:
                self.form_constants[i] = g.add_vector3(f"UAV {i} constant offset (m)", f.constants_m[i], step=0.05)
        else:  # one editor, for the UAV picked
            names = [str(i) for i in self.ids]
            self.constant_uav = g.add_dropdown("UAV", names, initial_value=names[0])
            self.constant_one = g.add_vector3("its constant offset (m)", f.constants_m[self.ids[0]], step=0.05)
            self.constant_uav.on_update(lambda ev: self._show_constant())
            self.constant_one.on_update(lambda ev: self._keep_constant(ev))
        self.form_transition = g.add_number("transition (s)", 2.0, min=0.1, step=0.5)
        g.add_button("Apply formation").on_click(lambda ev: self._apply_formation())

    def _build_plots(self) -> None:
        g = self.server.gui
        lin = {"x": {"time": False, "auto": True}, "y": {"auto": True}}
        axes = ({"label": "t (s)"}, {"label": ""})
        one = (np.zeros(1), np.zeros(1))

        def plot(title: str, label: str, stroke: str):
            series = ({"label": "t (s)"}, {"label": label, "stroke": stroke, "width": 1.5})
            return g.add_uplot(one, series, title=title, scales=lin, height=170, axes=axes)

        self.plot_spread = plot("spread maxᵢ‖βᵢ − mean β‖: log10 of metres", "log10 spread", "#333")
        self.plot_margin = plot("minimum margin of β to the box (m)", "margin (m)", "#2a6")
        self.many = len(self.ids) > PLOT_EVERY_UAV_UP_TO
        self.plot_picks: tuple[int, ...] = ()
        self._plots_lock = threading.Lock()
        if self.many:
            self.plot_pick_text = g.add_text(f"plot UAVs (ids, at most {PLOT_PICKS})", "")
            self.plot_pick_text.on_update(lambda ev: self._on_plot_picks())
        self.plot_bx = self.plot_by = None
        self._add_beta_plots()

    def _beta_series(self) -> tuple[dict, ...]:
        """The β plots' series: one per UAV, or past :data:`PLOT_EVERY_UAV_UP_TO` the
        swarm's percentiles and the UAVs picked."""

        def uav(i: int) -> dict:
            return {"label": f"UAV {i}", "stroke": scene.hex_colour(self.colours[i]), "width": 1.5}

        if not self.many:
            return tuple(uav(i) for i in self.ids)
        names = {0: "min", 50: "median", 100: "max"}
        bands = tuple(
            {"label": names.get(q, f"{q} %"), "stroke": c, "width": 2.0 if q == 50 else 1.0}
            for q, c in zip(PERCENTILES, BAND_STROKES)
        )
        return bands + tuple(uav(i) for i in self.plot_picks)

    def _add_beta_plots(self) -> None:
        g = self.server.gui
        series = ({"label": "t (s)"}, *self._beta_series())
        empty = tuple(np.zeros(1) for _ in series)
        lin = {"x": {"time": False, "auto": True}, "y": {"auto": True}}
        axes = ({"label": "t (s)"}, {"label": ""})
        what = ": the swarm's percentiles" if self.many else " per UAV"
        for old in (self.plot_bx, self.plot_by):
            if old is not None:
                old.remove()
        self.plot_bx = g.add_uplot(empty, series, title=f"β_x{what} (m)", scales=lin, height=190, axes=axes)
        self.plot_by = g.add_uplot(empty, series, title=f"β_y{what} (m)", scales=lin, height=190, axes=axes)
        self._history_revision = -1  # drawn again at the next text frame

    def _on_plot_picks(self) -> None:
        try:
            picks = panels.parse_ids(self.plot_pick_text.value, self.ids, most=PLOT_PICKS)
        except ValueError as exc:
            self._refuse(f"plot UAVs: {exc}")
            return
        with self._plots_lock:
            if picks != self.plot_picks:
                self.plot_picks = picks
                self._add_beta_plots()

    # -- edits (viser's callback threads) ---------------------------------------------------
    def _submit(self, edit: Edit, what: str) -> bool:
        with self._edit_lock:
            return self._ask(lambda: self.send_edit(edit), "edit", what)

    def _submit_fault(self, fault: ProcessFault, what: str) -> bool:
        with self._fault_lock:
            return self._ask(lambda: self.send_fault(fault), "fault", what)

    def _submit_link(self, fault: LinkFault, what: str) -> bool:
        send = self.send_link
        with self._fault_lock:  # (the first on an agent's link restarts it: seconds)
            return self._ask(lambda: None if send is None else send(fault), "link fault", what)

    def _refuse(self, reason: str) -> None:
        """A request the page itself refuses (nothing sent)."""
        print(f"dashboard: refused in the page: {reason}", file=sys.stderr, flush=True)
        self.feedback.content = f"Refused: {reason}"

    def _ask(
        self, send: Callable[[], Optional[EditReply | ProcessFaultReply | LinkReply]], kind: str, what: str
    ) -> bool:
        """Send one request, log and show its reply; True if accepted."""
        self.feedback.content = f"Sending: {what}…"
        t0, t_wall = time.monotonic(), time.time()
        try:
            reply = send()
        except Exception as exc:  # a broken link must not kill the callback thread
            reply, error = None, str(exc)
        else:
            error = "no answer from the supervisor"
        answer = "no answer" if reply is None else ("accepted" if reply.accepted else "refused") + f": {reply.reason}"
        print(
            f"dashboard: {kind} {what}: {answer} ({(time.monotonic() - t0) * 1e3:.0f} ms, sent at unix {t_wall:.3f})",
            file=sys.stderr,
            flush=True,
        )
        if reply is None:
            self.feedback.content = f"Refused: {error} ({what})"
            return False
        if not reply.accepted:
            self.feedback.content = f"Refused: {reply.reason} ({what})"
            return False
        self.feedback.content = f"Accepted: {what}: {reply.reason}"
        return True

    def _on_edge_toggle(self, event: viser.GuiEvent, pair: tuple[int, int]) -> None:
        if event.client is None:  # set by _sync_controls, not by a user
            return
        j, i = pair
        on = self.edge_boxes[pair].value
        edit = AddEdge(j, i, float(self.edge_weights[pair].value)) if on else RemoveEdge(j, i)
        if not self._submit(edit, f"{'add' if on else 'remove'} edge {j} → {i}") and self.config is not None:
            configured = {(e.from_id, e.to_id) for e in self.config.edges}
            self.edge_boxes[pair].value = pair in configured  # spring back

    def _pick_edge(self, what: str) -> None:
        j, i = int(self.pick_from.value), int(self.pick_to.value)
        weight = float(self.pick_weight.value)
        if what == "Add edge":
            self._submit(AddEdge(j, i, weight), f"add edge {j} → {i}")
        elif what == "Remove edge":
            self._submit(RemoveEdge(j, i), f"remove edge {j} → {i}")
        elif self.config is not None:
            weights = {(e.from_id, e.to_id): e.weight for e in self.config.edges}
            if (j, i) not in weights:
                self._refuse(f"{j} → {i} is not an edge of the graph in force: add it instead")
                return
            self._submit(SetEdges(panels.edges_with_weights(self.config, {(j, i): weight})), f"weight of {j} → {i}")

    def _hears_text(self, snap: Snapshot) -> str:
        only = () if len(self.ids) <= TOGGLES_UP_TO else (int(self.pick_to.value),)
        return panels.hears_markdown(snap.config, snap.edges, self.ids, only=only)

    def _redraw_hears(self) -> None:
        if self._last_text_snap is not None:
            self._set_text("hears", self.hears_md, self._hears_text(self._last_text_snap))

    def _apply_weights(self) -> None:
        if self.config is not None:
            weights = {p: float(n.value) for p, n in self.edge_weights.items()}
            self._submit(SetEdges(panels.edges_with_weights(self.config, weights)), "new weights")

    def _apply_formation(self) -> None:
        form = Formation(
            self.form_kind.value,
            float(self.form_radius.value),
            float(self.form_rate.value),
            float(self.form_phase.value),
            float(self.form_step.value),
            constants_m={**self.constants_m, **{i: tuple(v.value) for i, v in self.form_constants.items()}},
        )
        if self.config is not None and form.kind == "circle":
            form.center_m = panels.formation_of(self.config, self.ids).center_m
        offsets = panels.offsets_of(form, self.ids)
        self._submit(SetOffset(offsets, transition_s=float(self.form_transition.value)), f"{form.kind} formation")

    def _sync_controls(self, snap: Snapshot) -> None:
        """Make the editors show the configuration in force (called when its version changes)."""
        config = snap.config
        weights = {(e.from_id, e.to_id): e.weight for e in config.edges}
        for pair, box in self.edge_boxes.items():
            box.value = pair in weights
            if pair in weights:
                self.edge_weights[pair].value = weights[pair]
        f = panels.formation_of(config, self.ids, snap.t_s or 0.0)
        self.form_kind.value = f.kind
        if f.kind == "circle":
            self.form_radius.value, self.form_rate.value = f.radius_m, round(f.rate_rad_s, 6)
            self.form_phase.value, self.form_step.value = round(f.phase_rad, 6), round(f.phase_step_rad, 6)
        self.constants_m = {i: tuple(round(x, 3) for x in v) for i, v in f.constants_m.items()}
        for i, v in self.form_constants.items():
            v.value = self.constants_m[i]
        if self.constant_uav is not None:
            self._show_constant()

    def _show_constant(self) -> None:
        self.constant_one.value = self.constants_m[int(self.constant_uav.value)]

    def _keep_constant(self, event: viser.GuiEvent) -> None:
        if event.client is not None:  # a user's, not _show_constant's
            self.constants_m[int(self.constant_uav.value)] = tuple(self.constant_one.value)

    # -- drawing (the draw thread) ---------------------------------------------------------------
    def draw(self, snap: Snapshot) -> None:
        """Update the scene and panels from ``snap`` (see :meth:`wants_detail` for what it
        must carry); nothing is sent for a scene that has not moved (a paused run)."""
        self._frame += 1
        new_version = self.config is None or snap.config.version != self.config.version
        key = (snap.t_s, snap.config.version, tuple(sorted(snap.edges.items())), snap.predicted_valid)
        if key != self._scene_key:
            edges_changed = not isinstance(self._scene_key, tuple) or key[1:] != self._scene_key[1:]
            self._scene_key = key
            with self.server.atomic():
                self._draw_poses(snap)
                if snap.trails is not None or edges_changed:
                    self._draw_arrows(snap)
                if snap.trails is not None:
                    self._draw_trails(snap)
        if snap.trails is not None and snap.positions_m:  # (also when paused: the camera may have moved)
            with self.server.atomic():
                self._draw_labels(snap)
        if new_version:
            self.config = snap.config
            self._sync_controls(snap)
            self.faults_tab.sync(snap.config)
            robustness = panels.robustness_markdown(snap.config, self.ids, self.scenario.resilience.f)
            self._set_text("robustness", self.robustness_md, robustness)
            self._set_text("hears", self.hears_md, self._hears_text(snap))
        if snap.processes is not None:
            self._draw_text(snap)
        if snap.history is not None and snap.history_revision != self._history_revision:
            self._history_revision = snap.history_revision
            self._draw_plots(snap.history)

    def _draw_poses(self, snap: Snapshot) -> None:
        every = len(snap.positions_m) == len(self.ids) and len(snap.betas_m) == len(self.ids)
        if not self.batched:
            for i, pos in snap.positions_m.items():
                self.uav_frames[i].position = pos
                self.uav_bodies[i].wxyz = snap.quats_wxyz[i]
                if i in snap.betas_m:
                    self.beta_markers[i].position = snap.betas_m[i]
            self._show(self.beta_markers.values(), bool(snap.betas_m))
        elif every:
            self.bodies.batched_positions = np.array([snap.positions_m[i] for i in self.ids], dtype=float)
            self.bodies.batched_wxyzs = np.array([snap.quats_wxyz[i] for i in self.ids], dtype=float)
            self.betas.points = np.array([snap.betas_m[i] for i in self.ids], dtype=np.float32)
        if self.batched:
            self._show([self.betas], every)
        for i, label in self.uav_labels.items():
            if label.visible and i in snap.positions_m:
                label.position = _above(snap.positions_m[i])
        if snap.mean_beta_m is not None:
            self.mean_marker.position = snap.mean_beta_m
        self._show([self.mean_marker], snap.mean_beta_m is not None)
        pred = snap.predicted_beta_m
        if pred is not None:
            self.predicted_marker.position = tuple(pred)
        self._show([self.predicted_marker], bool(snap.predicted_valid and pred is not None))

    def _camera(self) -> tuple[tuple, tuple[float, float], float]:
        """(camera, canvas size px, vertical fov) of the first browser that says, else the first camera's."""
        for client in sorted(self.server.get_clients().values(), key=lambda c: c.client_id):
            cam = client.camera
            if cam.image_width > 0 and cam.image_height > 0:
                camera = (tuple(cam.position), tuple(cam.look_at), tuple(cam.up_direction))
                return camera, (float(cam.image_width), float(cam.image_height)), float(cam.fov)
        lo, hi = scene.page_box(self.scenario.box.bounds, [u.position for u in self.scenario.uav])
        return scene.initial_camera(lo, hi), CANVAS_PX, scene.CAMERA_FOV_RAD

    def _draw_labels(self, snap: Snapshot) -> None:
        """Show the labels that fit without overlapping (:mod:`corral.dashboard.labels`), seen
        from the first browser's camera: the UAV clicked, the extremes, then by id, and the
        mean and predicted beta where they fit among them."""
        candidates = []
        margins = panels.uav_margins(snap, self.scenario.box.bounds)
        for i in labels.label_priority(self.ids, snap.betas_m, margins, picked=self.picked):
            if i in snap.positions_m:
                candidates.append(labels.Label(i, _above(snap.positions_m[i]), f"UAV {i}"))
        if snap.mean_beta_m is not None:
            candidates.append(
                labels.Label("mean", _plus(snap.mean_beta_m, MEAN_LABEL_AT), "mean β", "top-center", False)
            )
        if snap.predicted_valid and snap.predicted_beta_m is not None:
            at = _plus(snap.predicted_beta_m, PREDICTED_LABEL_AT)
            candidates.append(labels.Label("predicted", at, "predicted β", counted=False))
        camera, size_px, fov_rad = self._camera()
        if self.batched:
            keep = set(labels.pick_labels(candidates, camera, size_px, fov_rad=fov_rad, limit=labels.MAX_UAV_LABELS))
        else:  # a small swarm: every label, as ever (two may meet for a moment as the formation turns)
            keep = {c.key for c in candidates}
        if keep == self._labelled:
            return
        self._labelled = keep
        self._show([self.mean_label], "mean" in keep)
        self._show([self.predicted_label], "predicted" in keep)
        for i in self.ids:
            label = self.uav_labels.get(i)
            if i in keep and label is None:
                self.uav_labels[i] = self.server.scene.add_label(
                    f"/labels/uav{i}", f"UAV {i}", position=_above(snap.positions_m[i]), anchor="bottom-center"
                )
            elif label is not None:
                if i in keep:
                    label.position = _above(snap.positions_m[i])
                self._show([label], i in keep)
        self.labels_md.content = _labelled_text(sorted(k for k in keep if isinstance(k, int)), len(self.ids))

    def _aim_camera(self, what: str) -> None:
        """Point every browser's camera at the box (the first camera) or at the swarm as it is now."""
        lo, hi = scene.page_box(self.scenario.box.bounds, [u.position for u in self.scenario.uav])
        snap = self._last_text_snap
        if what == "the swarm" and snap is not None and snap.positions_m:
            lo, hi = scene.swarm_extent(list(snap.positions_m.values()))
        position, look_at, up = scene.initial_camera(lo, hi)
        for client in self.server.get_clients().values():
            with client.atomic():  # (in this order: viser moves the look-at point with the position)
                client.camera.position = position
                client.camera.look_at = look_at
                client.camera.up_direction = up

    def _on_uav_click(self, event) -> None:
        index = event.instance_index
        if index is None or not 0 <= index < len(self.ids):
            return
        self.picked = self.ids[index]
        self.feedback.content = f"UAV {self.picked} picked: labelled first"

    def _show(self, handles, visible: bool) -> None:
        for h in handles:
            if h.visible != visible:
                h.visible = visible

    def wants_detail(self) -> tuple[bool, bool]:
        """(trails and arrows, text and plots): what the next :meth:`draw` updates besides
        the poses, so the snapshot carries only that."""
        nxt = self._frame + 1
        return nxt % SLOW_EVERY == 0 or self.config is None, nxt % TEXT_EVERY == 0 or self.config is None

    def _set_text(self, key: str, handle: viser.GuiMarkdownHandle, text: str) -> None:
        if self._text.get(key) != text:
            self._text[key] = text
            handle.content = text

    def _redraw_text(self) -> None:
        if self._last_text_snap is not None:
            self._draw_text(self._last_text_snap)

    def _draw_text(self, snap: Snapshot) -> None:
        self._last_text_snap = snap
        bounds = self.scenario.box.bounds
        self._set_text("status", self.status_md, panels.status_markdown(snap, clock=self.clock, swarm=self.swarm))
        self._set_text("swarm", self.swarm_md, panels.swarm_markdown(snap, self.ids, bounds))
        sort, page = ("id", 1) if self.uav_sort is None else (self.uav_sort.value, int(self.uav_page.value))
        self._set_text("uav", self.uav_md, panels.uav_markdown(snap, self.ids, bounds=bounds, sort=sort, page=page))
        self._set_text(
            "process",
            self.process_md,
            panels.processes_markdown(snap.processes, vehicle_on_agent=self.scenario.control.tracking == "agent"),
        )
        self._set_text("hears", self.hears_md, self._hears_text(snap))
        if len(self.ids) > TOGGLES_UP_TO:
            key = (snap.config.version, tuple(sorted(snap.edges.items())))
            if key != self._adjacency_key:
                self._adjacency_key = key
                self.adjacency.image = panels.adjacency_rgb(snap.config, snap.edges, self.ids)
        self.faults_tab.draw_text(snap)

    def _draw_plots(self, history: np.ndarray, max_points: int = 600) -> None:
        step = max(1, math.ceil(len(history) / max_points))
        h = history[::step]
        n = len(self.ids)
        t = h[:, 0]
        self.plot_spread.data = (t, np.log10(np.maximum(h[:, 1], 1e-6)))
        self.plot_margin.data = (t, h[:, 2])
        with self._plots_lock:
            for handle, first in ((self.plot_bx, 3), (self.plot_by, 3 + n)):
                columns = h[:, first : first + n]
                if not self.many:
                    handle.data = (t, *columns.T)
                    continue
                bands = np.percentile(columns, PERCENTILES, axis=1)
                picked = [columns[:, self.ids.index(i)] for i in self.plot_picks]
                handle.data = (t, *bands, *picked)


def _above(position_m) -> tuple[float, float, float]:
    """Where a UAV's label is anchored: :data:`corral.scene.UAV_LABEL_ABOVE_M` above it."""
    return (float(position_m[0]), float(position_m[1]), float(position_m[2]) + scene.UAV_LABEL_ABOVE_M)


def _plus(a, b) -> tuple[float, float, float]:
    return (float(a[0]) + b[0], float(a[1]) + b[1], float(a[2]) + b[2])


def _labelled_text(labelled: list[int], n: int) -> str:
    """The line under the scene's legend: which UAVs carry a label now."""
    if len(labelled) == n:
        return f"Labelled: every UAV ({n})."
    shown = ", ".join(str(i) for i in labelled) or "none"
    return (
        f"Labelled: UAV {shown} ({len(labelled)} of {n}: the labels that fit without overlapping, the UAV nearest "
        "a wall and the one farthest from the mean β first). Click a UAV to label it."
    )

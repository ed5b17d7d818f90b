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
from corral.dashboard import fault_panel, panels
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
FAULT_LABEL_ABOVE_M = 0.06  # a faulty edge's label sits this far above its arrow's middle
SLOW_EVERY, TEXT_EVERY = 3, 15  # frames between trail/arrow updates, text/plot updates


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
        body = scene.quad_body_segments(ARM_M)
        self.uav_frames, self.uav_bodies, self.beta_markers = {}, {}, {}
        for i in self.ids:
            u = next(u for u in self.scenario.uav if u.id == i)
            self.uav_frames[i] = s.add_frame(f"/uav/{i}", show_axes=False, position=tuple(u.position))
            self.uav_bodies[i] = s.add_line_segments(f"/uav/{i}/body", body, self.colours[i], thickness=0.012)
            s.add_label(
                f"/uav/{i}/label", f"UAV {i}", position=(0.0, 0.0, scene.UAV_LABEL_ABOVE_M), anchor="bottom-center"
            )
            self.beta_markers[i] = s.add_icosphere(
                f"/beta/uav{i}", radius=BETA_RADIUS_M, color=self.colours[i], visible=False
            )
        self.mean_marker = s.add_icosphere("/beta/mean", radius=0.07, color=(40, 40, 40), visible=False)
        s.add_label("/beta/mean/label", "mean β", position=(0.0, 0.0, -0.1), anchor="top-center")
        self.predicted_marker = s.add_icosphere(
            "/beta/predicted", radius=0.13, color=(230, 170, 0), wireframe=True, visible=False
        )
        s.add_label("/beta/predicted/label", "predicted β", position=(0.0, 0.0, 0.16), anchor="bottom-center")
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
            self.uav_md = g.add_markdown("")
            self.process_md = g.add_markdown("")
            g.add_markdown(
                "Markers: small spheres are each UAV's β = p − Δ (inside the box); dark sphere: mean β; "
                "gold wire sphere: predicted consensus β. Arrows j → i: green wired, red down, "
                "orange being unwired; thin and purple (labelled): an edge fault acts on it."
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
        self.hears_md = g.add_markdown("")
        names = sorted(self.presets)  # scenario files with the same UAV ids
        if names:
            first = self.scenario.name if self.scenario.name in names else names[0]
            self.preset = g.add_dropdown("preset", names, initial_value=first)
            g.add_button("Apply preset").on_click(
                lambda ev: self._submit(SetEdges(self.presets[self.preset.value]), f"preset {self.preset.value}")
            )
        edges0 = [(e.from_, e.to) for e in self.scenario.edge]
        preset_edges = [[(e.from_id, e.to_id) for e in p] for p in self.presets.values()]
        candidates = panels.candidate_edges(self.ids, edges0, *preset_edges)
        weight0 = {(e.from_, e.to): e.weight for e in self.scenario.edge}
        self.edge_boxes, self.edge_weights = {}, {}
        with g.add_folder("Edges j → i (i hears j)"):
            for j, i in candidates:
                box = self.edge_boxes[(j, i)] = g.add_checkbox(f"{j} → {i}", (j, i) in weight0)
                self.edge_weights[(j, i)] = g.add_number(f"a {j} → {i}", weight0.get((j, i), 1.0), min=0.01, step=0.1)
                box.on_update(lambda ev, pair=(j, i): self._on_edge_toggle(ev, pair))
            g.add_button("Apply weights").on_click(lambda ev: self._apply_weights())
        with g.add_folder("Any edge j → i"):  # every pair, also those without a toggle above
            names = [str(i) for i in self.ids]
            self.pick_from = g.add_dropdown("from j", names, initial_value=names[0])
            self.pick_to = g.add_dropdown("to i", names, initial_value=names[-1])
            self.pick_weight = g.add_number("weight a", 1.0, min=0.01, step=0.1)
            g.add_button("Add edge").on_click(lambda ev: self._pick_edge(add=True))
            g.add_button("Remove edge").on_click(lambda ev: self._pick_edge(add=False))

    def _build_formation(self) -> None:
        g = self.server.gui
        f = panels.formation_of(initial_config(self.scenario), self.ids)
        self.form_kind = g.add_dropdown("formation", ("circle", "constant", "none"), initial_value=f.kind)
        self.form_radius = g.add_number("radius (m)", f.radius_m, min=0.0, step=0.1)
        self.form_rate = g.add_number("rate (rad/s)", round(f.rate_rad_s, 6), step=0.05)
        self.form_phase = g.add_number("phase of the first UAV (rad)", round(f.phase_rad, 6), step=0.1)
        self.form_step = g.add_number("phase step between UAVs (rad)", round(f.phase_step_rad, 6), step=0.1)
        self.form_constants = {
            i: g.add_vector3(f"UAV {i} constant offset (m)", f.constants_m[i], step=0.05) for i in self.ids
        }
        self.form_transition = g.add_number("transition (s)", 2.0, min=0.1, step=0.5)
        g.add_button("Apply formation").on_click(lambda ev: self._apply_formation())

    def _build_plots(self) -> None:
        g = self.server.gui
        empty = tuple(np.zeros(1) for _ in range(1 + len(self.ids)))
        x_axis = {"label": "t (s)"}
        lin = {"x": {"time": False, "auto": True}, "y": {"auto": True}}
        t_series = {"label": "t (s)"}
        axes = (x_axis, {"label": ""})
        one = (np.zeros(1), np.zeros(1))

        def plot(title: str, label: str, stroke: str):
            series = (t_series, {"label": label, "stroke": stroke, "width": 1.5})
            return g.add_uplot(one, series, title=title, scales=lin, height=170, axes=axes)

        self.plot_spread = plot("spread maxᵢ‖βᵢ − mean β‖: log10 of metres", "log10 spread", "#333")
        self.plot_margin = plot("minimum margin of β to the box (m)", "margin (m)", "#2a6")
        series = (
            t_series,
            *({"label": f"UAV {i}", "stroke": scene.hex_colour(self.colours[i]), "width": 1.5} for i in self.ids),
        )
        self.plot_bx = g.add_uplot(empty, series, title="β_x per UAV (m)", scales=lin, height=190, axes=axes)
        self.plot_by = g.add_uplot(empty, series, title="β_y per UAV (m)", scales=lin, height=190, axes=axes)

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

    def _pick_edge(self, *, add: bool) -> None:
        j, i = int(self.pick_from.value), int(self.pick_to.value)
        if add:
            self._submit(AddEdge(j, i, float(self.pick_weight.value)), f"add edge {j} → {i}")
        else:
            self._submit(RemoveEdge(j, i), f"remove edge {j} → {i}")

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
            constants_m={i: tuple(v.value) for i, v in self.form_constants.items()},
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
        for i, v in self.form_constants.items():
            v.value = tuple(round(x, 3) for x in f.constants_m[i])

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
        if new_version:
            self.config = snap.config
            self._sync_controls(snap)
            self.faults_tab.sync(snap.config)
            robustness = panels.robustness_markdown(snap.config, self.ids, self.scenario.resilience.f)
            self._set_text("robustness", self.robustness_md, robustness)
            self._set_text("hears", self.hears_md, panels.hears_markdown(snap.config, snap.edges, self.ids))
        if snap.processes is not None:
            self._draw_text(snap)
        if snap.history is not None and snap.history_revision != self._history_revision:
            self._history_revision = snap.history_revision
            self._draw_plots(snap.history)

    def _draw_poses(self, snap: Snapshot) -> None:
        for i, pos in snap.positions_m.items():
            self.uav_frames[i].position = pos
            self.uav_bodies[i].wxyz = snap.quats_wxyz[i]
            self.beta_markers[i].position = snap.betas_m[i]
        self._show(self.beta_markers.values(), bool(snap.betas_m))
        if snap.mean_beta_m is not None:
            self.mean_marker.position = snap.mean_beta_m
        self._show([self.mean_marker], snap.mean_beta_m is not None)
        pred = snap.predicted_beta_m
        if pred is not None:
            self.predicted_marker.position = tuple(pred)
        self._show([self.predicted_marker], bool(snap.predicted_valid and pred is not None))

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

    def _draw_text(self, snap: Snapshot) -> None:
        self._set_text("status", self.status_md, panels.status_markdown(snap, clock=self.clock, swarm=self.swarm))
        self._set_text("uav", self.uav_md, panels.uav_markdown(snap, self.ids))
        self._set_text(
            "process",
            self.process_md,
            panels.processes_markdown(snap.processes, vehicle_on_agent=self.scenario.control.tracking == "agent"),
        )
        self._set_text("hears", self.hears_md, panels.hears_markdown(snap.config, snap.edges, self.ids))
        self.faults_tab.draw_text(snap)

    def _draw_plots(self, history: np.ndarray, max_points: int = 600) -> None:
        step = max(1, math.ceil(len(history) / max_points))
        h = history[::step]
        n = len(self.ids)
        t = h[:, 0]
        self.plot_spread.data = (t, np.log10(np.maximum(h[:, 1], 1e-6)))
        self.plot_margin.data = (t, h[:, 2])
        self.plot_bx.data = (t, *(h[:, 3 + k] for k in range(n)))
        self.plot_by.data = (t, *(h[:, 3 + n + k] for k in range(n)))

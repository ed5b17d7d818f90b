"""The viser side of the dashboard's Faults tab: edge faults, share ages and process faults.

Edge faults (simulation time, :mod:`corral.faults.edge`): pick an edge of the graph in force (or
every edge), a delay (ms) and a loss probability; "Apply fault" sends one
:class:`corral.messages.SetFaults` edit holding the faults in force with that edge's delay
and loss replaced (:func:`corral.dashboard.fault_panel.with_edge_faults`), "Clear edge" the faults
in force without that edge's, "Clear all faults" none. The fields follow the faults in
force of the chosen edge whenever the configuration changes or another edge is picked.

Below: the faults in force, and per edge the faults acting now and the receiving agent's
share age (its ``Status.share_age_s``), and per agent the largest.

Process faults: pick a process (every agent, the router and recorder when the run has
them) and Kill / Restart / Stop / Continue: one :class:`corral.messages.ProcessFault` to
the supervisor's ``fault/process`` queryable (:mod:`corral.net.process_faults`, the request
``corral fault`` sends); Stop with "stop for (s)" > 0 is continued by the supervisor after
that long. The supervisor validates every request and its reply is what the page shows.

Lies (a folder folded until opened, as is the next: a lighter first page): pick an agent, a
kind (constant, ramp, noise, frozen: ``corral fault lie --kind``), the field its kind needs
(value, rate, sigma and seed), a start ("start at" a simulation time, 0: now) and "force"
(lie where the graph and ``[resilience] f`` do not tolerate it); Lie sends one
:class:`corral.messages.Lie` edit, Honest one :class:`corral.messages.Honest`
(:func:`corral.dashboard.fault_panel.lie_of`); the supervisor's refusals are ``corral
fault``'s. The liars in force show in the Status tab.

Link faults (wall time, on any agent's link): pick an agent, a delay and a jitter (ms each
way), a loss probability and "stall for" (s from now, 0: none); Set link sends one
:class:`corral.faults.link.LinkFault` to the supervisor's ``fault/link`` (``corral link``'s
request: the supervisor starts a proxy for an agent that has none and restarts it behind
it, :mod:`corral.up.link_faults`), Clear link a clean link, Show link only asks.

Everything is sent through the app's ``submit_edit`` / ``submit_fault`` / ``submit_link`` (which show the
reply in the feedback line and log it); a field that is not a number is refused in the
page (``refuse``) and nothing is sent. No Zenoh here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Optional

import viser

from corral.dashboard import fault_panel
from corral.dashboard.state import Snapshot
from corral.faults.edge import MAX_DELAY_MS
from corral.faults.link import LinkFault, LinkRequest
from corral.messages import Config, Edit, Honest, ProcessFault, SetFaults

SubmitEdit = Callable[[Edit, str], bool]
SubmitFault = Callable[[ProcessFault, str], bool]
SubmitLink = Callable[[LinkFault, str], bool]
PROCESS_BUTTONS = (("Kill", "kill"), ("Restart", "restart"), ("Stop", "stop"), ("Continue", "cont"))


class FaultsTab:
    """The tab's controls, built inside the caller's ``with tabs.add_tab(...)``."""

    def __init__(
        self,
        gui: viser.GuiApi,
        ids: Sequence[int],
        config: Config,
        *,
        submit_edit: SubmitEdit,
        submit_fault: SubmitFault,
        submit_link: SubmitLink,
        refuse: Callable[[str], None],
    ) -> None:
        self.ids, self.submit_edit, self.submit_fault = list(ids), submit_edit, submit_fault
        self.submit_link = submit_link
        self.refuse = refuse  # shows a refusal of the page's own (nothing was sent)
        self.config = config
        self._text: dict[str, str] = {}
        g = gui
        with g.add_folder("Edge faults j → i (simulation time)"):
            choices = fault_panel.edge_choices(config)
            self.edge = g.add_dropdown("edge", choices, initial_value=choices[0])
            self.delay = g.add_number("delay (ms)", 0.0, min=0.0, max=MAX_DELAY_MS, step=50.0)
            self.loss = g.add_number("loss probability", 0.0, min=0.0, max=1.0, step=0.05)
            g.add_button("Apply fault").on_click(lambda ev: self._apply())
            g.add_button("Clear edge").on_click(lambda ev: self._clear_edge())
            g.add_button("Clear all faults").on_click(lambda ev: self._edit((), "clear all faults"))
            self.edge.on_update(lambda ev: self._show_fields())
            g.add_markdown(
                "Apply replaces the edge's delay and loss (its jitter, bursts and traces stay); "
                '*every edge* sets the faults of `edge = "*"`. Delay 0 and loss 0 remove them.'
            )
            self.faults_md = g.add_markdown(fault_panel.faults_markdown(config))
        with g.add_folder("Faults acting and share ages"):
            self.edges_md = g.add_markdown("waiting for the agents' statuses…")
        with g.add_folder("Process faults"):
            names = fault_panel.process_choices(self.ids)
            self.process = g.add_dropdown("process", names, initial_value=names[0])
            self.stop_for = g.add_number("stop for (s; 0: until Continue)", 0.0, min=0.0, step=1.0)
            for label, action in PROCESS_BUTTONS:
                g.add_button(label).on_click(lambda ev, a=action: self._process_fault(a))
            g.add_markdown(
                "The supervisor sends the signal: kill is SIGKILL (corral up starts the process again "
                "with --restart on-failure), restart stops it and starts it again at once, stop is "
                "SIGSTOP and continue SIGCONT."
            )
        agents = tuple(f"agent/{i}" for i in self.ids)
        with g.add_folder("Lies (an agent lies on its own share)", expand_by_default=False):
            self.liar = g.add_dropdown("liar", agents, initial_value=agents[0])
            self.lie_kind = g.add_dropdown("kind", fault_panel.LIE_KINDS, initial_value="constant")
            self.lie_value = g.add_vector3("value (m)", (0.0, 0.0, 1.0), step=0.1)
            self.lie_rate = g.add_vector3("rate (m/s)", (0.1, 0.0, 0.0), step=0.05)
            self.lie_sigma = g.add_number("sigma (m)", 0.2, min=0.0, step=0.05)
            self.lie_seed = g.add_number("seed", 0, min=0, step=1)
            self.lie_start = g.add_number("start at (s; 0: now)", 0.0, min=0.0, step=1.0)
            self.lie_force = g.add_checkbox("force (untolerated)", False)
            g.add_button("Lie").on_click(lambda ev: self._lie())
            g.add_button("Honest").on_click(lambda ev: self._honest())
            g.add_markdown(
                "constant claims β = value; ramp its β + rate · t; noise its β + N(0, σ); frozen its share "
                "of the start. The supervisor refuses a lie the graph and [resilience] f do not tolerate "
                "unless forced; the liars in force show in the Status tab."
            )
        with g.add_folder("Link faults (wall time, any agent)", expand_by_default=False):
            self.link_of = g.add_dropdown("link of", agents, initial_value=agents[0])
            self.link_delay = g.add_number("link delay (ms)", 0.0, min=0.0, step=10.0)
            self.link_jitter = g.add_number("link jitter (ms)", 0.0, min=0.0, step=5.0)
            self.link_loss = g.add_number("link loss", 0.0, min=0.0, max=0.5, step=0.01)
            self.link_stall = g.add_number("stall for (s; 0: none)", 0.0, min=0.0, step=0.5)
            g.add_button("Set link").on_click(lambda ev: self._set_link())
            g.add_button("Clear link").on_click(lambda ev: self._link(LinkRequest(clear=True), "clear"))
            g.add_button("Show link").on_click(lambda ev: self._link(LinkRequest(), "show"))
            g.add_markdown(
                "Each way, on every byte of the agent's links (corral link). An agent without a link proxy "
                "gets one and is restarted behind it (a restart: its UAV holds, then flies on)."
            )

    # -- callbacks (viser's threads) -------------------------------------------------------
    def _chosen_edge(self):
        try:
            return fault_panel.parse_choice(self.edge.value)
        except ValueError:
            return None

    def _apply(self) -> None:
        edge, delay_ms, probability = self._chosen_edge(), self.delay.value, self.loss.value
        if edge is None:
            self.refuse(f"no edge chosen ({self.edge.value!r})")
            return
        if (bad := fault_panel.check_fields(delay_ms, probability)) is not None:
            self.refuse(bad)
            return
        faults = fault_panel.with_edge_faults(
            self.config.faults, edge, delay_ms=float(delay_ms), probability=float(probability)
        )
        what = f"fault on {self.edge.value}: delay {float(delay_ms):g} ms, loss {float(probability):g}"
        self._edit(faults, what)

    def _clear_edge(self) -> None:
        edge = self._chosen_edge()
        if edge is not None:
            self._edit(fault_panel.without_edge_faults(self.config.faults, edge), f"clear faults on {self.edge.value}")

    def _edit(self, faults, what: str) -> None:
        self.submit_edit(SetFaults(tuple(faults)), what)

    def _process_fault(self, action: str) -> None:
        target = self.process.value
        for_s: Optional[float] = None
        if action == "stop":
            if (bad := fault_panel.check_fields(0.0, 0.0, stop_for_s=self.stop_for.value)) is not None:
                self.refuse(bad)
                return
            for_s = float(self.stop_for.value) if self.stop_for.value > 0.0 else None
        what = f"{action} {target}" + ("" if for_s is None else f" for {for_s:g} s")
        self.submit_fault(ProcessFault(action, target, for_s), what)

    def _lie(self) -> None:
        target, kind = self.liar.value, self.lie_kind.value
        try:
            lie = fault_panel.lie_of(
                target,
                kind,
                value_m=self.lie_value.value,
                rate_m_s=self.lie_rate.value,
                sigma_m=self.lie_sigma.value,
                seed=self.lie_seed.value,
                start_s=self.lie_start.value,
                force=self.lie_force.value,
            )
        except ValueError as exc:
            self.refuse(str(exc))
            return
        start = "now" if lie.adversary.start_s == 0.0 else f"at {lie.adversary.start_s:g} s"
        self.submit_edit(lie, f"lie {target} {kind} from {start}" + (" (forced)" if lie.force else ""))

    def _honest(self) -> None:
        try:
            uid = fault_panel.agent_id(self.liar.value)
        except ValueError as exc:
            self.refuse(str(exc))
            return
        self.submit_edit(Honest(uid), f"honest {self.liar.value}")

    def _set_link(self) -> None:
        try:
            fault = fault_panel.link_fault_of(
                self.link_of.value,
                delay_ms=self.link_delay.value,
                jitter_ms=self.link_jitter.value,
                loss=self.link_loss.value,
                stall_s=self.link_stall.value,
            )
        except ValueError as exc:
            self.refuse(str(exc))
            return
        r = fault.request
        what = f"link {fault.target}: delay {r.delay_ms:g} ms, jitter {r.jitter_ms:g} ms, loss {r.loss:g}"
        self.submit_link(fault, what + ("" if r.stall_s is None else f", stall {r.stall_s:g} s"))

    def _link(self, request: LinkRequest, what: str) -> None:
        try:
            fault_panel.agent_id(self.link_of.value)
        except ValueError as exc:
            self.refuse(str(exc))
            return
        self.submit_link(LinkFault(self.link_of.value, request), f"{what} link {self.link_of.value}")

    def _show_fields(self) -> None:
        """The chosen edge's delay and loss in force, in the fields (only if they differ, so
        that what a user is typing is not overwritten by the same values)."""
        edge = self._chosen_edge()
        if edge is not None:
            delay_ms, probability = fault_panel.edge_fields(self.config.faults, edge)
            if self.delay.value != delay_ms:
                self.delay.value = delay_ms
            if self.loss.value != probability:
                self.loss.value = probability

    # -- drawing (the draw thread) ------------------------------------------------------------
    def sync(self, config: Config) -> None:
        """Follow a new configuration version: the edge list, the faults in force, the fields."""
        self.config = config
        choices = fault_panel.edge_choices(config)
        if tuple(self.edge.options) != choices:
            self.edge.options = choices  # (keeps the chosen edge if it is still there)
        self._set_text("faults", self.faults_md, fault_panel.faults_markdown(config))
        self._show_fields()

    def draw_text(self, snap: Snapshot) -> None:
        """The per-edge table and the process list (a snapshot with its process rows)."""
        rows = snap.processes or ()
        self._set_text("edges", self.edges_md, fault_panel.edges_markdown(snap.config, rows, snap.alive, snap.t_s))
        names = fault_panel.process_choices(self.ids, {f"{r.role}/{r.ident}" for r in rows})
        if tuple(self.process.options) != names:
            self.process.options = names

    def _set_text(self, key: str, handle: viser.GuiMarkdownHandle, text: str) -> None:
        if self._text.get(key) != text:
            self._text[key] = text
            handle.content = text

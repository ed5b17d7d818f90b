"""Live lies and link faults from the Faults tab and ``fault/link``, their pure parts: the
Lie and LinkFault the tab builds from its fields (corral/dashboard/fault_panel.py), the
status panel's liars, the refusals of a link fault on a target without a proxy
(corral/faults/link.py) and the supervisor's answers (corral/up/link_faults.py) with its
proxies and restarts faked. The page against a real run: tests/browser/test_faults_tab_lies_links.py;
the path through a real ``corral up``: tests/test_link_faults.py."""

from __future__ import annotations

import argparse
import threading

import msgspec
import pytest

from corral.codec import encode_json
from corral.commands import fault as fault_cmd
from corral.config import Refused, apply_edit, initial_config
from corral.dashboard import fault_panel, panels
from corral.dashboard.state import Snapshot
from corral.faults.link import LinkFault, LinkReply, LinkRequest, LinkSettings, is_change, why_no_live_proxy
from corral.messages import Config, Lie, ProcessFaultReply
from corral.net.receive import Counts
from corral.scenario import Adversary, load
from corral.up.link_faults import LinkFaults

from conftest import TOPOLOGIES

PAPER = TOPOLOGIES / "paper-sim.toml"
RUNNING = {"agent/1", "agent/2", "agent/3", "agent/4", "plant/0", "router/0"}


def snap(config: Config) -> Snapshot:
    """A snapshot of nothing but ``config`` (before any state)."""
    return Snapshot(
        0.0, None, None, None, {}, {}, {}, None, None, None, config, {}, frozenset(), frozenset(), None, True, 0
    )


def cli_lie(**flags) -> Lie:
    """The Lie ``corral fault RUN lie agent/2 ...`` sends."""
    args = dict(action="lie", kind=None, value_m=None, rate_m_s=None, sigma_m=None, seed=None, for_s=None)
    args.update({"force": False, "start_s": None, **flags})
    return fault_cmd.lie_of(argparse.Namespace(**args), "agent/2")


def test_the_tabs_lie_is_corral_faults_for_every_kind():
    fields = dict(value_m=(0.0, 0.5, 1.0), rate_m_s=(0.1, 0.0, 0.0), sigma_m=0.2, seed=7)
    assert fault_panel.lie_of("agent/2", "constant", **fields) == cli_lie(kind="constant", value_m=[0.0, 0.5, 1.0])
    assert fault_panel.lie_of("agent/2", "ramp", **fields) == cli_lie(kind="ramp", rate_m_s=[0.1, 0.0, 0.0])
    assert fault_panel.lie_of("agent/2", "noise", **fields) == cli_lie(kind="noise", sigma_m=0.2, seed=7)
    assert fault_panel.lie_of("agent/2", "frozen", **fields, force=True) == cli_lie(kind="frozen", force=True)
    later = fault_panel.lie_of("agent/2", "frozen", start_s=12.5)
    assert later == cli_lie(kind="frozen", start_s=12.5) and later.adversary.start_s == 12.5


@pytest.mark.parametrize(
    ("target", "kind", "fields", "named"),
    [
        ("plant", "frozen", {}, "only an agent"),
        ("agent/2", "lies", {}, "kind must be one of constant, ramp, noise, frozen"),
        ("agent/2", "constant", {"value_m": (0.0, float("nan"), 0.0)}, r"value \(m\) must be a finite number"),
        ("agent/2", "noise", {"sigma_m": None}, r"sigma \(m\) must be a finite number"),
        ("agent/2", "noise", {"seed": 1.5}, "seed must be an integer >= 0"),
        ("agent/2", "frozen", {"start_s": -1.0}, r"start at \(s\) must be >= 0"),
    ],
)
def test_the_tab_refuses_a_lie_whose_fields_are_not_numbers_naming_the_field(target, kind, fields, named):
    with pytest.raises(ValueError, match=named):
        fault_panel.lie_of(target, kind, **fields)


def test_the_supervisor_refuses_the_tabs_untolerated_lie_as_it_refuses_corral_faults_and_takes_it_forced():
    scenario = load(PAPER)  # the ring, f = 0
    config = initial_config(scenario)
    positions = {u.id: tuple(u.position) for u in scenario.uav}
    reasons = []
    for lie in (fault_panel.lie_of("agent/2", "frozen"), cli_lie(kind="frozen")):
        with pytest.raises(Refused) as refused:
            apply_edit(config, lie, scenario=scenario, positions_m=positions, t_s=3.0)
        reasons.append(str(refused.value))
    assert reasons[0] == reasons[1] and "UAV 2 lying would steer the swarm" in reasons[0]
    forced = apply_edit(config, fault_panel.lie_of("agent/2", "frozen", force=True), scenario=scenario,
                        positions_m=positions, t_s=3.0)  # fmt: skip
    assert [(a.id, a.kind, a.start_s) for a in forced.adversaries] == [(2, "frozen", 3.0)]


def test_the_status_panel_names_the_liars_in_force():
    scenario = load(PAPER)
    honest = initial_config(scenario)
    liar = Adversary(id=3, kind="constant", start_s=12.25, value_m=(0.0, 0.0, 1.0))
    lying = msgspec.structs.replace(honest, version=1, adversaries=(liar,))
    assert fault_panel.liars_markdown(honest) == "**liars** none"
    assert fault_panel.liars_markdown(lying) == "**liars** ⚠ UAV 3: constant β = (0.00, 0.00, 1.00) m from 12.2 s"
    noise = Adversary(id=1, kind="noise", sigma_m=0.2, seed=4)
    assert fault_panel.describe_lie(noise) == "UAV 1: noise σ 0.2 m (seed 4) from 0.0 s"
    assert "UAV 3: constant" in panels.status_markdown(snap(lying), clock="realtime", swarm="s")
    assert "**liars** none" in panels.status_markdown(snap(honest), clock="realtime", swarm="s")


def test_set_link_is_corral_links_request_and_the_page_refuses_what_is_not_a_number():
    fault = fault_panel.link_fault_of("agent/3", delay_ms=100, jitter_ms=5.0, loss=0.01)
    assert fault == LinkFault("agent/3", LinkRequest(delay_ms=100.0, jitter_ms=5.0, loss=0.01))
    stalled = fault_panel.link_fault_of("agent/3", delay_ms=0.0, jitter_ms=0.0, loss=0.0, stall_s=2.0)
    assert stalled.request.stall_s == 2.0
    for bad, named in (
        (dict(delay_ms=float("inf"), jitter_ms=0.0, loss=0.0), "link delay"),
        (dict(delay_ms=0.0, jitter_ms="x", loss=0.0), "link jitter"),
        (dict(delay_ms=0.0, jitter_ms=0.0, loss=0.0, stall_s=-1.0), "stall for"),
    ):
        with pytest.raises(ValueError, match=named):
            fault_panel.link_fault_of("agent/3", **bad)
    with pytest.raises(ValueError, match="only an agent"):
        fault_panel.link_fault_of("plant", delay_ms=1.0, jitter_ms=0.0, loss=0.0)
    # the wire: JSON that the supervisor decodes back to the same request
    assert msgspec.json.decode(encode_json(fault), type=LinkFault) == fault


def test_which_targets_can_be_given_a_proxy_during_a_run():
    assert why_no_live_proxy("agent/3", secure=False, running=RUNNING) is None
    assert "not built for --secure" in why_no_live_proxy("agent/3", secure=True, running=RUNNING)
    assert "no process agent/9 in this run" in why_no_live_proxy("agent/9", secure=False, running=RUNNING)
    plant = why_no_live_proxy("plant", secure=False, running=RUNNING)
    assert "only an agent's can be started during a run" in plant and "--link-delay-ms plant=MS" in plant
    assert not is_change(LinkRequest()) and is_change(LinkRequest(clear=True)) and is_change(LinkRequest(stall_s=1))


class FakeProxies:
    """corral.up.proxies.Proxies without processes: what the supervisor's path asks of it."""

    def __init__(self, endpoints=()):
        self.endpoints = {t: "tcp/127.0.0.1:1" for t in endpoints}
        self.started: list[tuple[str, LinkSettings]] = []

    def start_live(self, start, target, settings):
        self.started.append((target, settings))
        self.endpoints[target] = "tcp/127.0.0.1:2"

    def net_args(self, target, argv):
        return [*argv, "--behind", target]


def link_faults(proxies, *, secure=False, restart_ok=True):
    restarts = []

    def restart_with(role, ident, argv_of, why):
        restarts.append((role, ident, argv_of(["agent"]), why))
        return ProcessFaultReply(restart_ok, f"restarted {role}/{ident}: pid 1 -> 2" if restart_ok else "no such")

    lf = LinkFaults(
        proxies,
        restart_with=restart_with,
        start=None,
        running=lambda: RUNNING,
        swarm="s",
        secure=secure,
        stop=threading.Event(),
        counts=Counts(),
    )
    asked: list[tuple[str, LinkRequest]] = []

    def ask_proxy(target, request, timeout_s):
        asked.append((target, request))
        settings = LinkSettings(delay_ms=100.0)
        return LinkReply(True, "accepted", target, settings, 4.0, {"connections": 1})

    lf.ask_proxy = ask_proxy  # type: ignore[method-assign]
    return lf, restarts, asked


def request(target: str, **change) -> bytes:
    return encode_json(LinkFault(target, LinkRequest(**change)))


def test_the_supervisor_starts_a_proxy_for_an_agent_without_one_and_restarts_it_behind_it():
    proxies = FakeProxies()
    lf, restarts, asked = link_faults(proxies)
    shown = lf.handle(request("agent/3"))  # only asked: nothing started
    assert shown.accepted and "no link proxy: its link is clean" in shown.reason and not proxies.started
    reply = lf.handle(request("agent/3", delay_ms=100.0, stall_s=1.5))
    assert reply.accepted, reply.reason
    assert reply.reason.startswith("started a link proxy for agent/3 and restarted agent/3: pid 1 -> 2; agent/3: delay")
    assert proxies.started == [("agent/3", LinkSettings(delay_ms=100.0))]
    assert restarts == [("agent", "3", ["agent", "--behind", "agent/3"], "behind a link proxy")]
    assert asked == [("agent/3", LinkRequest(stall_s=1.5))]  # the stall from now, once it runs
    again = lf.handle(request("agent/3", delay_ms=50.0))  # it has a proxy now: forwarded, no restart
    assert again.accepted and len(restarts) == 1 and asked[-1] == ("agent/3", LinkRequest(delay_ms=50.0))
    assert again.reason.startswith("agent/3: delay 100 ms")  # (the fake proxy's settings)


@pytest.mark.parametrize(
    ("data", "secure", "reason"),
    [
        (b"{", False, "malformed link fault request"),
        (request("agent/x", delay_ms=1.0), False, "a target is agent/<id>"),
        (request("agent/9", delay_ms=1.0), False, "no process agent/9 in this run"),
        (request("plant", delay_ms=1.0), False, "only an agent's can be started during a run"),
        (request("agent/3", delay_ms=1.0), True, "not built for --secure"),
        (request("agent/3", loss=0.9), False, "loss must be a probability 0..0.5"),
        (request("agent/3", delay_ms=-1.0), False, "delay_ms and jitter_ms must be finite numbers >= 0"),
        (request("agent/3", stall_s=0.0), False, "stall_s must be a finite number > 0"),
    ],
)
def test_the_supervisor_refuses_with_the_reason_and_starts_nothing(data, secure, reason):
    proxies = FakeProxies()
    lf, restarts, _ = link_faults(proxies, secure=secure)
    reply = lf.handle(data)
    assert not reply.accepted and reason in reply.reason, reply.reason
    assert not proxies.started and not restarts


def test_a_restart_that_fails_is_a_refusal_that_says_the_proxy_was_started():
    lf, _, _ = link_faults(FakeProxies(), restart_ok=False)
    reply = lf.handle(request("agent/3", delay_ms=10.0))
    assert not reply.accepted and reply.reason == "started a link proxy for agent/3, but no such"


def test_a_run_that_is_ending_takes_no_link_fault():
    lf, restarts, _ = link_faults(FakeProxies())
    lf.stop.set()
    assert lf.handle(request("agent/3", delay_ms=10.0)).reason == "the run is ending" and not restarts

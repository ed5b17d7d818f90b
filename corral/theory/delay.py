"""What constant edge delays do to the consensus point: the delayed invariant J (no I/O).

With a constant delay of d_ij ticks on each edge j -> i (no jitter, no loss, for the whole
run), agent i's Euler update of (3a) at tick k is

    p-bar_d,i[k+1] = p-bar_d,i[k] + h k1_i sum_j a_ij (p-bar_j[k - d_ij] - p-bar_i[k])

(its own p-bar is not delayed; d_ij counts the scenario's ``[clock] share_delay_ticks``, the
delay every lockstep edge has, and the faults' on top). Then, with omega the left eigenvector of diag(k1) L
(sum 1, :func:`corral.graph.omega`), so that omega^T K D = omega^T K A,

    J[k] = omega^T p-bar_d[k] + h sum_i omega_i k1_i sum_j a_ij sum_{m=k-d_ij}^{k-1} p-bar_j[m]

is conserved exactly from the tick every edge carries shares (k >= max d_ij): its step is
h omega^T K (A - D) p-bar[k] = 0. At consensus p-bar = p-bar_d = c on every UAV, so

    c = J / (1 + h sum_i omega_i k1_i sum_j a_ij d_ij)

per axis in p-bar space (the issue's J / (1 + tau sum_i omega_i k1_i d_i) when every
d_ij = d, tau = d h). The yaw reference (3b) works the same way with k2 (no transform).

Start-up (corral's convention, :mod:`corral.agents.lockstep`): before the first share of j has
arrived at i, i leaves j out of its sum. With one delay d on every edge, every reference
therefore holds still for the first d ticks and J at onset is omega^T p-bar_d(0) plus h
omega^T K A times the sum of p-bar over the first d ticks of flight: the delayed point
depends on how the UAVs moved in the first tau = d h, which no check before flight knows.

The theory does not apply (:func:`delays_of` returns None) to jitter, loss, traces,
windows, a dead band or a fixed reference axis: each breaks the conservation. Nor while
the governor scales some UAV's reference rates (agents.governor, part 1): that moves J,
so J is taken from the tick after the last scaling (the summary's ``onset_s``); if the
governor scales until the end, there is no prediction. Pure (numpy).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from corral import graph as g
from corral.faults.edge import DelayFault
from corral.faults.edge_line import delay_ticks
from corral.scenario import Scenario
from corral.theory.prediction import held_point
from corral.transform import beta_of


def delays_of(scenario: Scenario) -> tuple[Optional[dict[tuple[int, int], int]], str]:
    """Per edge (j, i), its constant delay in ticks, when the theory applies; else None
    and why not."""
    if not scenario.fault:
        return None, "no edge faults"
    for fault in scenario.fault:
        if not isinstance(fault, DelayFault):
            return None, f"a {type(fault).__name__} acts (only constant delays keep J)"
        if fault.start_s != 0.0 or fault.end_s is not None:
            return None, "a delay with a time window (only delays for the whole run keep J)"
    if scenario.control.dead_band_m > 0.0:
        return None, "the dead band freezes references"
    if any(scenario.control.fixed_reference.axis(k) is not None for k in range(3)):
        return None, "a fixed reference axis"
    h = scenario.control_period_s
    delays = {}
    for e in scenario.edge:
        ms = sum(f.delay_ms for f in scenario.fault if f.applies_to(e.from_, e.to))
        delays[e.from_, e.to] = delay_ticks(ms, h) + scenario.clock.share_delay_ticks
    return delays, ""


class DelayedInvariant:
    """J of one run, from the p-bar of every UAV at every tick and p-bar_d after every
    tick's commands. ``ids``: the UAVs in the order the arrays use."""

    def __init__(self, scenario: Scenario, delays: dict[tuple[int, int], int], onset_tick: int = 0) -> None:
        self.ids = scenario.ids
        index = {uid: k for k, uid in enumerate(self.ids)}
        edges = [(e.from_, e.to, e.weight) for e in scenario.edge]
        graph = g.Graph.of(self.ids, edges)
        self.h = scenario.control_period_s
        self.onset_tick = max(max(delays.values(), default=0), onset_tick)  # J is conserved from here
        self.axes: dict[str, tuple[np.ndarray, float]] = {}  # "pbar" / "yaw" -> (omega, S)
        self.terms: dict[str, list[tuple[int, int, float]]] = {}  # (j index, d, omega_i k_i a_ij)
        gains = {"pbar": [scenario.gains_of(u).k1 for u in scenario.uav]}
        if scenario.control.yaw_consensus:
            gains["yaw"] = [scenario.gains_of(u).k2 for u in scenario.uav]
        for name, k in gains.items():
            w = g.omega(graph, k)
            if w is None:
                continue
            terms = [(index[j], delays[j, i], w[index[i]] * k[index[i]] * a) for j, i, a in edges]
            self.axes[name] = (w, sum(c * d for _, d, c in terms))
            self.terms[name] = terms

    def series(self, name: str, x: np.ndarray, x_d: np.ndarray) -> np.ndarray:
        """J[k] for k = onset .. end. ``x``: p-bar (ticks, UAVs, axes) at each tick; ``x_d``:
        p-bar_d after each tick's commands, same shape (yaw: axes = 1)."""
        w, _ = self.axes[name]
        first = self.onset_tick
        out = np.einsum("i,kia->ka", w, x_d[first:])
        cum = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])  # cum[k] = sum_{m<k}
        ks = np.arange(first, x.shape[0])
        for j, d, c in self.terms[name]:
            out += self.h * c * (cum[ks, j] - cum[ks - d, j])
        return out

    def point(self, name: str, j_value: np.ndarray) -> np.ndarray:
        """The consensus point J / (1 + h sum omega_i k_i a_ij d_ij), in p-bar (or yaw)."""
        _, s = self.axes[name]
        return j_value / (1.0 + self.h * s)


def fault_theory(
    scenario: Scenario,
    pbar: np.ndarray,
    pbar_d: np.ndarray,
    yaw: np.ndarray,
    yaw_d: np.ndarray,
    shaped_until_tick: int = -1,
) -> dict:
    """The summary's ``fault_theory``: the delays, J at onset and its largest drift after,
    and the predicted consensus (beta, m; yaw, rad), or nulls with the reason it does not
    apply. ``shaped_until_tick``: the last tick the governor scaled some UAV's reference
    rates (-1: never); J is conserved only after it, so the onset is the later of that
    and the longest delay."""
    delays, why = delays_of(scenario)
    if scenario.resilience.f > 0 or scenario.adversary:  # (docs/theory.md#resilient-consensus)
        delays, why = None, "W-MSR's trimming or a lying agent: omega^T p-bar_d is not conserved"
    out: dict = {"applies": False, "why_not": why, "delay_ticks": None, "tau_s": None}
    if delays is None:
        return out
    uniform = set(delays.values())
    out["delay_ticks"] = uniform.pop() if len(uniform) == 1 else {f"{j}-{i}": d for (j, i), d in delays.items()}
    out["tau_s"] = out["delay_ticks"] * scenario.control_period_s if isinstance(out["delay_ticks"], int) else None
    inv = DelayedInvariant(scenario, delays, onset_tick=shaped_until_tick + 1)
    if "pbar" not in inv.axes:
        out["why_not"] = "the graph has no directed spanning tree"
        return out
    if pbar.shape[0] <= inv.onset_tick:
        out["why_not"] = (
            "the governor scaled a reference until the end, which moves omega^T p-bar_d"
            if shaped_until_tick >= 0
            else "the run ended before every edge carried a share"
        )
        return out
    j = inv.series("pbar", pbar, pbar_d)
    bounds = scenario.box.bounds
    c = inv.point("pbar", j[0])
    out |= {
        "applies": True,
        "why_not": None,
        "onset_s": inv.onset_tick * scenario.control_period_s,
        "governor_shaped_until_s": None if shaped_until_tick < 0 else shaped_until_tick * scenario.control_period_s,
        "j_onset": [float(x) for x in j[0]],
        "j_drift": float(np.max(np.abs(j - j[0]))),
        "predicted_consensus_beta_m": [beta_of(float(c[k]), bounds[k]) for k in range(3)],
        "predicted_consensus_yaw_rad": None,
    }
    if "yaw" in inv.axes:
        jy = inv.series("yaw", yaw[:, :, None], yaw_d[:, :, None])
        out["predicted_consensus_yaw_rad"] = float(inv.point("yaw", jy[0])[0])
        out["j_yaw_drift"] = float(np.max(np.abs(jy - jy[0])))
    return out


def held_start_point(scenario: Scenario, delay_ms: float) -> Optional[list[float]]:
    """Before flight: the consensus point (beta, m) under ``delay_ms`` on every edge (on top of
    the scenario's ``[clock] share_delay_ticks``, which every lockstep edge has) if the
    UAVs held still at their initial beta for the first tau (what J at onset is when the
    references hold and the UAVs start at their references); None without a spanning tree.
    The true point depends on how they move in that first tau: this is the estimate
    ``corral check`` and the sweep's theory curve use (exact for one tick of delay: only the
    positions of tick 0 enter J)."""
    return held_point(scenario, delay_ticks(delay_ms, scenario.control_period_s) + scenario.clock.share_delay_ticks)

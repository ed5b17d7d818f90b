"""The graph's robustness (corral/theory/robustness.py): exact on digraphs whose r is derived by hand
here, equal to the 3^n enumeration of every pair of disjoint sets on random digraphs
(hypothesis), monotone in the edges; and what ``corral check`` reports of it and of
``[resilience] f`` (the warning naming the two sets at fault, ``--strict``'s exit 2).

Definitions (LeBlanc et al. 2013, module docstring): S is r-reachable if one of its UAVs
hears r or more UAVs outside S; r-robust: of every pair of nonempty disjoint sets, one is
r-reachable."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from corral import graph as g
from corral.commands import cli
from corral.config import Refused, apply_edit, initial_config
from corral.messages import AddEdge, EdgeWeight, RemoveEdge, SetEdges
from corral.scenario import load
from corral.sim.check import check
from corral.theory import robustness as rb

from conftest import PAPER, TOPOLOGIES, Watcher
from procs import TIMEOUT_S, wait_for


def _graph(n: int, pairs) -> g.Graph:
    return g.Graph.of(range(n), [(j, i, 1.0) for j, i in pairs])


def complete(n: int) -> g.Graph:
    return _graph(n, [(j, i) for i in range(n) for j in range(n) if i != j])


def directed_ring(n: int) -> g.Graph:
    return _graph(n, [(k, (k + 1) % n) for k in range(n)])


def leader_star(n: int) -> g.Graph:
    return _graph(n, [(0, k) for k in range(1, n)])  # UAV 0 is heard by all, hears no one


def circulant(n: int, hops) -> g.Graph:
    """i hears i +- h for every h in ``hops``: an undirected graph, both directions an edge."""
    return _graph(n, {(i, (i + s * h) % n) for i in range(n) for h in hops for s in (1, -1)})


def brute_force(graph: g.Graph) -> int:
    """The definition, over all 3^n assignments (neither / S1 / S2) of the UAVs."""
    best = None
    for where in itertools.product((0, 1, 2), repeat=len(graph.ids)):
        s1 = {u for u, w in zip(graph.ids, where) if w == 1}
        s2 = {u for u, w in zip(graph.ids, where) if w == 2}
        if s1 and s2:
            worst = max(max(rb.outside(graph, s1).values()), max(rb.outside(graph, s2).values()))
            best = worst if best is None else min(best, worst)
    return best


def brute_force_s(graph: g.Graph, r: int) -> int:
    """The largest s (capped at n) for (r, s)-robustness, from the definition: the least
    |X^r_S1| + |X^r_S2| over the pairs where neither X^r_S is all of S."""
    n = len(graph.ids)
    best = n
    for where in itertools.product((0, 1, 2), repeat=n):
        s1 = {u for u, w in zip(graph.ids, where) if w == 1}
        s2 = {u for u, w in zip(graph.ids, where) if w == 2}
        if s1 and s2:
            x1 = sum(k >= r for k in rb.outside(graph, s1).values())
            x2 = sum(k >= r for k in rb.outside(graph, s2).values())
            if x1 < len(s1) and x2 < len(s2):
                best = min(best, x1 + x2)
    return best


@st.composite
def digraphs(draw, max_n: int = 6):
    n = draw(st.integers(2, max_n))
    pairs = [(j, i) for i in range(n) for j in range(n) if i != j]
    return _graph(n, [p for p in pairs if draw(st.booleans())])


# -- digraphs whose robustness is derived by hand --------------------------------------------


@pytest.mark.parametrize(("n", "r"), [(2, 1), (3, 2), (5, 3), (6, 3), (7, 4), (12, 6)])
def test_the_complete_digraph_is_ceil_n_over_2_robust(n, r):
    """In K_n every UAV of S hears the n - |S| UAVs outside S, so reach(S) = n - |S|. Of two
    disjoint sets the smaller has |S| <= floor(n/2), so it is (n - floor(n/2)) = ceil(n/2)-
    reachable: K_n is ceil(n/2)-robust; two halves of floor(n/2) and ceil(n/2) UAVs reach
    only ceil(n/2) and floor(n/2), so it is not (ceil(n/2)+1)-robust, and the witness is two
    such halves."""
    found = rb.robustness(complete(n))
    assert found.r == r
    first, second = found.witness
    assert not set(first) & set(second) and sorted(map(len, found.witness)) == [n // 2, n - n // 2]
    assert not any(rb.is_reachable(complete(n), set(s), r + 1) for s in found.witness)


@pytest.mark.parametrize("n", [3, 4, 7, 12])
def test_a_directed_ring_is_1_robust(n):
    """Each UAV hears one other: a set's reach is at most 1, so no pair is 2-reachable; any
    proper nonempty set has an arc entering it (the ring is strongly connected), so it is
    1-reachable: r = 1."""
    found = rb.robustness(directed_ring(n))
    assert found.r == 1 and not any(rb.is_reachable(directed_ring(n), set(s), 2) for s in found.witness)


@pytest.mark.parametrize("n", [3, 5, 9])
def test_a_leader_star_is_1_robust_and_its_witness_is_the_leader_alone(n):
    """UAV 0 is heard by all and hears no one. {0} reaches 0, so r >= 2 would need every set
    paired with {0} to be 2-reachable, but the followers hear only 0: r = 1 (it has a
    spanning tree, so r >= 1). The pair with nothing 2-reachable must contain {0} or a set
    of followers, which each hear 1 outside."""
    found = rb.robustness(leader_star(n))
    assert found.r == 1
    assert not any(rb.is_reachable(leader_star(n), set(s), 2) for s in found.witness)
    assert rb.upper_bound(leader_star(n)) == 1  # min in-degree 0, yet the spanning tree gives 1


def test_an_undirected_ring_is_1_robust_though_every_uav_hears_two():
    """Two arcs splitting the ring: each has two ends, each end hears one UAV of the other arc,
    so neither is 2-reachable: r = 1, while the in-degree bound says 2."""
    ring = circulant(8, [1])
    assert rb.robustness(ring).r == 1 and rb.upper_bound(ring) == 2


def test_the_circulant_c8_1_2_is_2_robust():
    """i hears i +- 1, i +- 2 on a ring of 8. Not 3-robust: two arcs of 4 UAVs; an end UAV
    hears 2 outside (the next two of the other arc), an inner one 1, so each arc reaches 2.
    2-robust: if S1 is not 2-reachable, a run of S1 of one UAV would hear its 2 ring
    neighbours outside, so runs have 2 or more; an end i of a run (i+1 not in S1) hears i+1
    outside, so i+2 and i-2 must be in S1: every gap of S1 is a single UAV, both of whose
    ring neighbours are in S1. S2 lies in those gaps, so any UAV of S2 hears its 2 ring
    neighbours outside S2: S2 is 2-reachable."""
    c8 = circulant(8, [1, 2])
    found = rb.robustness(c8)
    assert found.r == 2 and rb.upper_bound(c8) == 4
    assert not any(rb.is_reachable(c8, set(s), 3) for s in found.witness)


def test_fewer_than_two_uavs_have_no_pair_and_robustness_0():
    one = _graph(1, [])
    assert rb.robustness(one) == rb.Robust(0, None) and rb.rs_robustness(one, 2) == rb.RSRobust(2, 0, None)
    assert rb.tolerance(one, 0).local_ok  # f = 0 asks only for a spanning tree, which one UAV has
    assert rb.warnings_of(one, rb.tolerance(one, 1)) == [
        "[resilience] f = 1 is not tolerated: a single UAV has no neighbour to outvote a liar"
    ]


def test_the_exact_limit_is_stated_and_above_it_only_the_bound():
    big = complete(rb.EXACT_MAX_UAVS + 1)
    with pytest.raises(ValueError, match=f"up to {rb.EXACT_MAX_UAVS} UAVs"):
        rb.robustness(big)
    t = rb.tolerance(big, 1)
    assert t.robust is None and t.bound == 11 and t.local_ok is None and t.total_ok is None
    assert "not computed above 20 UAVs" in rb.warnings_of(big, t)[0]
    ring = directed_ring(rb.EXACT_MAX_UAVS + 1)  # the bound (in-degree 1) decides: refused
    t = rb.tolerance(ring, 1)
    assert t.local_ok is False and t.total_ok is False and "at most 1-robust" in rb.warnings_of(ring, t)[0]


# -- against the definition, on random digraphs ------------------------------------------------


def test_the_popcount_without_numpy_2_counts_bits(monkeypatch):
    """numpy 1.26 (allowed by pyproject.toml) has no bitwise_count: the fallback must agree,
    and the robustness computed with it too."""
    import numpy as np

    x = np.array([0, 1, 3, 0x80000000, 0xFFFFFFFF, 0x12345678, *range(1000, 1100)], dtype=np.uint32)
    assert rb.swar_popcount(x).tolist() == [bin(int(v)).count("1") for v in x]
    monkeypatch.setattr(rb, "popcount", rb.swar_popcount)
    assert rb.robustness(complete(7)).r == 4 and rb.robustness(circulant(8, [1, 2])).r == 2
    assert rb.rs_robustness(circulant(8, [1, 2]), 2).s == brute_force_s(circulant(8, [1, 2]), 2)


@settings(max_examples=150, deadline=None)
@given(digraphs())
def test_robustness_is_the_3_to_the_n_enumeration_and_its_witness_is_not_reachable(graph):
    found = rb.robustness(graph)
    assert found.r == brute_force(graph)
    first, second = map(set, found.witness)
    assert first and second and not first & second
    assert not rb.is_reachable(graph, first, found.r + 1) and not rb.is_reachable(graph, second, found.r + 1)


@settings(max_examples=80, deadline=None)
@given(digraphs(max_n=5), st.integers(1, 3))
def test_rs_robustness_is_the_enumeration_and_its_witness_breaks_s_plus_1(graph, r):
    found = rb.rs_robustness(graph, r)
    assert found.s == brute_force_s(graph, r)
    if found.witness is not None:
        sets = [set(s) for s in found.witness]
        hearing = [sum(k >= r for k in rb.outside(graph, s).values()) for s in sets]
        assert all(h < len(s) for h, s in zip(hearing, sets)) and sum(hearing) == found.s


@settings(max_examples=150, deadline=None)
@given(digraphs(max_n=8), st.data())
def test_adding_an_edge_never_lowers_r(graph, data):
    """A UAV hearing one more never has fewer in-neighbours outside any set."""
    have = {(j, i) for j, i, _ in graph.edges}
    missing = [(j, i) for i in graph.ids for j in graph.ids if i != j and (j, i) not in have]
    if not missing:
        return
    j, i = data.draw(st.sampled_from(missing))
    more = g.Graph.of(graph.ids, [*graph.edges, (j, i, 1.0)])
    assert rb.robustness(more).r >= rb.robustness(graph).r


@settings(max_examples=150, deadline=None)
@given(digraphs(max_n=8))
def test_1_robust_is_a_spanning_tree_and_the_bound_holds(graph):
    r = rb.robustness(graph).r
    assert (r >= 1) == g.has_spanning_tree(graph)
    assert r <= rb.upper_bound(graph)
    assert (rb.rs_robustness(graph, 1).s >= 1) == (r >= 1)  # (r, 1)-robust is r-robust


# -- what corral check reports ---------------------------------------------------------------------


def test_check_gives_paper_sims_ring_r_1_and_f_0_is_tolerated():
    report = check(load(PAPER), shift=False)
    assert report["robustness"] == 1 and report["robustness_bound"] == 1
    assert report["resilience_f"] == 0 and report["resilience_ok"] is True
    assert report["robustness_rs"]["r"] == 1 and report["robustness_rs"]["s"] >= 1
    assert not any("resilience" in w for w in report["warnings"])


def test_f_1_on_the_ring_is_a_warning_naming_the_two_sets_and_strict_refuses_it(tmp_path, capsys):
    path = tmp_path / "ring-f1.toml"
    path.write_text(PAPER.read_text() + "\n[resilience]\nf = 1\n")
    report = check(load(path), shift=False)
    assert report["resilience_ok"] is False and report["resilience_total_ok"] is False
    first, second = report["robustness_witness"]
    warning = next(w for w in report["warnings"] if w.startswith("[resilience] f = 1"))
    named = "{" + ", ".join(map(str, first)) + "} and {" + ", ".join(map(str, second)) + "}"
    assert "the graph is 1-robust and W-MSR needs 3-robust" in warning and named in warning
    assert cli.main(["check", str(path), "--no-shift"]) == 0  # a warning only
    assert "f = 1: NOT tolerated" in capsys.readouterr().out
    assert cli.main(["check", str(path), "--no-shift", "--strict", "--json"]) == 2
    out, err = capsys.readouterr()
    refusal = "--strict: [resilience] f = 1 is not tolerated: the graph is 1-robust, below 2f+1"
    assert json.loads(out)["errors"] == [refusal]
    assert "argument SCENARIO" in err and "--strict" in err
    assert cli.main(["check", str(PAPER), "--no-shift", "--strict"]) == 0  # f = 0 with a spanning tree


def test_f_1_on_k7_is_tolerated_under_both_models(tmp_path):
    """K_7 is 4-robust >= 2f+1 = 3, so no warning; and (2, 2)-robust (implied)."""
    t = rb.tolerance(complete(7), 1)
    assert t.local_ok and t.total_ok and t.robust.r == 4 and t.rs.s >= 2
    assert rb.warnings_of(complete(7), t) == []


def test_the_f_total_model_can_hold_where_the_f_local_one_does_not():
    """C_8(1,2) is 2-robust, below 3 for f = 1, yet (2, 2)-robust: the warning says both."""
    c8 = circulant(8, [1, 2])
    t = rb.tolerance(c8, 1)
    assert t.local_ok is False and t.total_ok is True
    assert "with at most 1 in all it is: the graph is (2, 2)-robust" in rb.warnings_of(c8, t)[0]


@pytest.mark.parametrize("path", sorted(TOPOLOGIES.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_prints_its_robustness(path, capsys):
    assert cli.main(["check", str(path), "--no-shift"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("robustness:"))
    report = check(load(path), shift=False)
    assert line.strip().startswith(f"robustness: {report['robustness']}-robust")
    assert report["resilience_ok"] is (report["robustness"] >= 2 * report["resilience_f"] + 1)
    if report["resilience_f"] > 0:  # a shipped resilient scenario (W-MSR) is one its graph tolerates
        assert report["resilience_ok"] and not any(w.startswith("[resilience]") for w in report["warnings"])


# -- live edits (corral/config.py apply_edit) --------------------------------------------------


def _swarm(n: int, pairs, f: int, *, first: int = 0) -> str:
    """UAVs ``first`` ... on a circle near the floor, the edges ``pairs`` (j, i): i hears j, and f."""
    uavs = "".join(
        f"[[uav]]\nid = {k}\nposition = [{2.0 * math.cos(k):.3f}, {2.0 * math.sin(k):.3f}, 0.2]\n"
        for k in range(first, first + n)
    )
    edges = "".join(f"[[edge]]\nfrom = {j}\nto = {i}\n" for j, i in pairs)
    return (
        'name = "robust"\nduration_s = 5.0\n[box]\nx = [-3.5, 3.5]\ny = [-3.5, 3.5]\nz = [0.0, 4.0]\n'
        f"[resilience]\nf = {f}\n{uavs}{edges}"
    )


def _edit(config, edit, scenario):
    return apply_edit(config, edit, scenario=scenario, positions_m={}, t_s=0.0)


def test_a_live_edit_that_drops_robustness_below_2f_plus_1_is_refused_unless_forced(make_scenario):
    """K_7 with f = 1 (4-robust). UAV 0 may lose in-neighbours while it still hears 3 (the
    graph stays 3-robust: checked here, not assumed); the 4th removal leaves it hearing 2,
    and r <= the least in-degree: refused, naming {0} (it hears 2 outside) and a set that is
    not 3-reachable either; forced, accepted."""
    k7 = [(j, i) for i in range(7) for j in range(7) if i != j]
    sc = make_scenario(_swarm(7, k7, f=1))
    config = initial_config(sc)
    for j in (1, 2, 3):
        config = _edit(config, RemoveEdge(j, 0), sc)
    left = g.Graph.of(sc.ids, [(e.from_id, e.to_id, e.weight) for e in config.edges])
    assert rb.robustness(left).r == 3  # the three removals kept 2f+1
    with pytest.raises(Refused, match=r"would be 2-robust, below 2f\+1 = 3 for \[resilience\] f = 1") as refused:
        _edit(config, RemoveEdge(4, 0), sc)
    assert "{0} and {" in str(refused.value) and "force to apply anyway" in str(refused.value)
    forced = _edit(config, RemoveEdge(4, 0, force=True), sc)
    assert forced.version == config.version + 1 and (4, 0) not in {(e.from_id, e.to_id) for e in forced.edges}
    ring = tuple(EdgeWeight(k, (k + 1) % 7, 1.0) for k in range(7))
    with pytest.raises(Refused, match="would be 1-robust"):  # a preset: the whole graph at once
        _edit(config, SetEdges(ring), sc)
    # an edit that does not lower r is let through, even below 2f+1 (it drops nothing)
    below = _edit(config, SetEdges(ring, force=True), sc)
    assert _edit(below, AddEdge(3, 5), sc).version == below.version + 1
    assert _edit(_edit(below, AddEdge(3, 5), sc), RemoveEdge(3, 5), sc).version == below.version + 2


def test_with_f_0_only_the_spanning_tree_guards_an_edit(make_scenario):
    k7 = [(j, i) for i in range(7) for j in range(7) if i != j]
    sc = make_scenario(_swarm(7, k7, f=0))
    ring = tuple(EdgeWeight(k, (k + 1) % 7, 1.0) for k in range(7))
    assert _edit(initial_config(sc), SetEdges(ring), sc).edges == ring


def test_corral_edit_refuses_a_removal_that_drops_robustness_and_force_applies_it(up_factory, tmp_path):
    """K_5 (UAVs 1-5) with f = 1 is 3-robust: 2 -> 1 removed leaves it 3-robust (accepted);
    3 -> 1 then leaves UAV 1 hearing 2, so 2-robust, below 2f+1: refused with exit 1 and the
    two sets, {1} and {2, 3, 4, 5}; --force applies it."""
    path = tmp_path / "k5-f1.toml"
    path.write_text(_swarm(5, [(j, i) for i in range(1, 6) for j in range(1, 6) if i != j], f=1, first=1))
    up = up_factory("--clock", "lockstep", "--duration", "600", scenario=path)
    watch = Watcher(up.info["router"], up.info["swarm"], scenario=path)

    def edit(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "corral", "edit", "--run-dir", str(up.run_dir), *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)

    try:
        wait_for(lambda: watch.tick > 10, what="ticks of flight")
        out = edit("remove-edge", "2", "1")
        assert out.returncode == 0 and out.stdout == "accepted: version 1\n", out.stdout + out.stderr
        refused = edit("remove-edge", "3", "1")
        assert refused.returncode == 1, refused.stdout + refused.stderr
        assert refused.stdout.startswith("refused: the graph would be 2-robust, below 2f+1 = 3 for [resilience] f = 1")
        assert "neither of {1} and {2, 3, 4, 5} would be 3-reachable" in refused.stdout
        forced = edit("--force", "remove-edge", "3", "1")
        assert forced.returncode == 0 and forced.stdout == "accepted: version 2\n", forced.stdout + forced.stderr
    finally:
        watch.close()
    code, err = up.interrupt()
    assert code == 130, err

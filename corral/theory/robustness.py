"""Robustness of the communication digraph: how many liars W-MSR survives (LeBlanc et al. 2013).

Conventions (:mod:`corral.graph`'s): an edge j -> i means UAV i hears UAV j, so j is an
in-neighbour of i. A nonempty set S of UAVs is *r-reachable* if some UAV of S has at least
r in-neighbours outside S. The digraph is *r-robust* if of every pair of nonempty disjoint
sets S1, S2 at least one is r-reachable; it is *(r, s)-robust* if of every such pair
(a) every UAV of S1 has r in-neighbours outside S1, or (b) every UAV of S2 has outside S2,
or (c) at least s UAVs of S1 and S2 together have. r-robust is (r, 1)-robust; 1-robust is
"has a directed spanning tree".

W-MSR with parameter f (:class:`corral.scenario.Resilience`) reaches consensus among the
honest UAVs, inside the range of their initial values, if the digraph is (2f+1)-robust and
at most f liars are among any UAV's in-neighbours (the f-local model: sufficient); with at
most f liars in all (the f-total model) (f+1, f+1)-robustness is necessary and sufficient
(LeBlanc, Zhang, Koutsoukos, Sundaram, "Resilient asymptotic consensus in robust
networks", IEEE JSAC 31(4), 2013; for malicious agents, which send every neighbour the
same value, as a share on its own key is).

Exact, not sampled: over the 3^n ordered pairs of disjoint sets, through a subset dynamic
programme of O(n 2^n) on bitmasks (numpy, imported by the functions that need it): the
reach of every subset once, then for each S1 the least reach among the subsets of its
complement ("sum over subsets" with min). Up to :data:`EXACT_MAX_UAVS` UAVs; above, only
:func:`upper_bound`. Each answer carries a witness pair: the deficiency, named. No I/O.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Optional

from corral import graph as g

if TYPE_CHECKING:
    import numpy as np

EXACT_MAX_UAVS = 20  # 2^20 subsets: arrays of tens of MB, under 0.5 s (bench/robustness_speed.py)
_NONE = 255  # "no such set", above every count (at most 19 in-neighbours outside a set of 20)


class Pair(NamedTuple):
    """Two nonempty disjoint sets of UAV ids, each sorted."""

    first: tuple[int, ...]
    second: tuple[int, ...]


class Robust(NamedTuple):
    r: int  # the largest r for which the digraph is r-robust
    witness: Optional[Pair]  # neither set is (r + 1)-reachable (None: fewer than 2 UAVs)


class RSRobust(NamedTuple):
    r: int
    s: int  # the largest s <= n for which the digraph is (r, s)-robust; 0: not even r-robust
    witness: Optional[Pair]  # a pair that breaks (r, s + 1)-robustness (None: none does, s = n)


def in_neighbours(graph: g.Graph) -> dict[int, set[int]]:
    """{i: the ids UAV i hears}."""
    out: dict[int, set[int]] = {uid: set() for uid in graph.ids}
    for j, i, _ in graph.edges:
        out[i].add(j)
    return out


def outside(graph: g.Graph, members: set[int]) -> dict[int, int]:
    """{i in members: how many of i's in-neighbours are outside ``members``}."""
    ins = in_neighbours(graph)
    return {i: len(ins[i] - members) for i in members}


def is_reachable(graph: g.Graph, members: set[int], r: int) -> bool:
    """``members`` is r-reachable: one of them hears r or more UAVs outside it."""
    return any(k >= r for k in outside(graph, members).values())


def upper_bound(graph: g.Graph) -> int:
    """A bound r <= this, for any size: 0 without a spanning tree; else at least 1, and an
    r >= 2 needs every UAV to hear r others (S1 = {i}, S2 = the rest: S2 is at most
    1-reachable) and r <= ceil(n / 2) (two halves: each UAV hears at most n - |half| outside)."""
    n = len(graph.ids)
    if n < 2 or not g.has_spanning_tree(graph):
        return 0
    least_in = min(len(v) for v in in_neighbours(graph).values())
    return max(1, min(least_in, (n + 1) // 2))


def robustness(graph: g.Graph) -> Robust:
    """The largest r for which ``graph`` is r-robust, and a pair of sets neither of which is
    (r + 1)-reachable: min over disjoint pairs of max(reach(S1), reach(S2)), reach(S) = the
    most in-neighbours outside S any UAV of S has. Fewer than 2 UAVs: 0 (no pair, no one to
    hear). Raises ValueError above :data:`EXACT_MAX_UAVS` UAVs."""
    import numpy as np

    n = _size(graph)
    if n < 2:
        return Robust(0, None)
    masks, counts = _outside_counts(graph)
    reach = np.zeros(1 << n, dtype=np.uint8)
    for k in range(n):  # over the subsets holding k: [:, 1, :] of the view split at bit k
        held = reach.reshape(-1, 2, 1 << k)[:, 1, :]
        np.maximum(held, counts[k].reshape(-1, 2, 1 << k)[:, 1, :], out=held)
    reach[0] = _NONE  # the empty set is no S1 or S2
    least, which = _least_over_subsets(reach, n)
    rest = masks ^ np.uint32((1 << n) - 1)
    pair = np.maximum(reach, least[rest])  # S1 = everyone: rest empty, least[0] = _NONE
    s1 = int(np.argmin(pair))
    return Robust(int(pair[s1]), _pair(graph, s1, int(which[rest[s1]])))


def rs_robustness(graph: g.Graph, r: int) -> RSRobust:
    """The largest s for which ``graph`` is (r, s)-robust, and a pair that breaks (r, s + 1):
    min over disjoint pairs where neither set has every UAV hearing r outside it of how many
    UAVs of the two do (``s`` is capped at n, where no pair breaks any s). Fewer than 2 UAVs:
    s = 0. Raises ValueError above :data:`EXACT_MAX_UAVS` UAVs."""
    import numpy as np

    n = _size(graph)
    if n < 2:
        return RSRobust(r, 0, None)
    masks, counts = _outside_counts(graph)
    hearing = np.zeros(1 << n, dtype=np.uint8)  # |X^r_S|: UAVs of S with r in-neighbours outside S
    for k in range(n):
        hearing.reshape(-1, 2, 1 << k)[:, 1, :] += counts[k].reshape(-1, 2, 1 << k)[:, 1, :] >= r
    whole = hearing == popcount(masks)  # X^r_S = S: (a) or (b) holds for this set
    hearing[whole] = _NONE  # (the empty set among them)
    least, which = _least_over_subsets(hearing, n)
    rest = masks ^ np.uint32((1 << n) - 1)
    pair = hearing.astype(np.uint16) + least[rest]
    s1 = int(np.argmin(pair))
    if pair[s1] >= _NONE:
        return RSRobust(r, n, None)
    return RSRobust(r, min(int(pair[s1]), n), _pair(graph, s1, int(which[rest[s1]])))


def _size(graph: g.Graph) -> int:
    n = len(graph.ids)
    if n > EXACT_MAX_UAVS:
        raise ValueError(f"robustness is computed exactly up to {EXACT_MAX_UAVS} UAVs, not {n}")
    return n


def _outside_counts(graph: g.Graph) -> tuple[np.ndarray, list[np.ndarray]]:
    """Every subset as a bitmask over ``graph.ids`` (bit k: ids[k]), and for each k the
    number of k's in-neighbours outside each subset (whether or not k is in it)."""
    import numpy as np

    n = len(graph.ids)
    index = {uid: k for k, uid in enumerate(graph.ids)}
    heard = [0] * n
    for j, i, _ in graph.edges:
        heard[index[i]] |= 1 << index[j]
    masks = np.arange(1 << n, dtype=np.uint32)
    rest = masks ^ np.uint32((1 << n) - 1)
    return masks, [popcount(rest & np.uint32(h)).astype(np.uint8) for h in heard]


def popcount(x: np.ndarray) -> np.ndarray:
    """The set bits of each uint32: numpy's own from 2.0 on, else the same by bit halving
    (pyproject.toml allows numpy 1.26)."""
    import numpy as np

    if hasattr(np, "bitwise_count"):
        return np.bitwise_count(x)
    return swar_popcount(x)


def swar_popcount(x: np.ndarray) -> np.ndarray:
    """The set bits of each uint32, summed in pairs, nibbles, then bytes."""
    import numpy as np

    x = x - ((x >> np.uint32(1)) & np.uint32(0x55555555))
    x = (x & np.uint32(0x33333333)) + ((x >> np.uint32(2)) & np.uint32(0x33333333))
    x = (x + (x >> np.uint32(4))) & np.uint32(0x0F0F0F0F)
    return ((x * np.uint32(0x01010101)) >> np.uint32(24)).astype(np.uint8)


def _least_over_subsets(value: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For every mask M: the least ``value`` over the subsets of M, and a subset with it
    (value[0] must be :data:`_NONE`); one pass per bit, in place on views."""
    import numpy as np

    least = value.copy()
    which = np.arange(1 << n, dtype=np.uint32)
    for k in range(n):
        lo, lw = least.reshape(-1, 2, 1 << k), which.reshape(-1, 2, 1 << k)  # [:, 1, :]: bit k set
        better = lo[:, 0, :] < lo[:, 1, :]
        np.copyto(lo[:, 1, :], lo[:, 0, :], where=better)
        np.copyto(lw[:, 1, :], lw[:, 0, :], where=better)
    return least, which


def _pair(graph: g.Graph, first: int, second: int) -> Pair:
    def ids(mask: int) -> tuple[int, ...]:
        return tuple(sorted(uid for k, uid in enumerate(graph.ids) if mask >> k & 1))

    return Pair(ids(first), ids(second))


class Tolerance(NamedTuple):
    """What the digraph says about ``[resilience] f``: its robustness (exact, or only a
    bound above :data:`EXACT_MAX_UAVS` UAVs) and whether f is tolerated under each model
    (None: not computed, the bound does not decide)."""

    f: int
    robust: Optional[Robust]  # None: not computed
    bound: int  # upper_bound(graph)
    rs: Optional[RSRobust]  # (f + 1, s): the f-total model's; None: not computed
    local_ok: Optional[bool]  # (2f+1)-robust: sufficient with at most f liars among any UAV's in-neighbours
    total_ok: Optional[bool]  # (f+1, f+1)-robust: necessary and sufficient with at most f liars in all


def tolerance(graph: g.Graph, f: int) -> Tolerance:
    """Robustness and ``f`` against it. f = 0 (the paper's law) needs 1-robustness, which
    is a directed spanning tree: known at any size."""
    bound = upper_bound(graph)
    if len(graph.ids) > EXACT_MAX_UAVS:
        if f == 0:
            ok = g.has_spanning_tree(graph)
            return Tolerance(f, None, bound, None, ok, ok)
        # (f+1, f+1)-robust implies (f+1)-robust: a bound below f+1 decides both
        return Tolerance(f, None, bound, None, False if bound < 2 * f + 1 else None, False if bound < f + 1 else None)
    robust = robustness(graph)
    rs = rs_robustness(graph, f + 1)
    if f == 0:
        ok = g.has_spanning_tree(graph)
        return Tolerance(f, robust, bound, rs, ok, ok)
    return Tolerance(f, robust, bound, rs, robust.r >= 2 * f + 1, rs.s >= f + 1)


def describe(pair: Pair) -> str:
    """``{1, 2} and {3, 4}``."""
    return " and ".join("{" + ", ".join(map(str, s)) + "}" for s in pair)


def warnings_of(graph: g.Graph, t: Tolerance) -> list[str]:
    """What ``corral check`` says about ``[resilience] f`` >= 1 that the graph cannot be
    shown to tolerate, naming the deficiency: the two sets that are not reachable (the
    f-local model), the pair that breaks (f+1, f+1)-robustness (the f-total model)."""
    f = t.f
    if f == 0 or t.local_ok:
        return []
    need = 2 * f + 1
    head = f"[resilience] f = {f}"
    if t.robust is None:
        if t.local_ok is None:
            return [
                f"{head}: robustness is not computed above {EXACT_MAX_UAVS} UAVs and its bound, "
                f"{t.bound}-robust at most, does not decide {need}-robustness: f is not checked"
            ]
        return [
            f"{head} is not tolerated: the graph is at most {t.bound}-robust (a UAV hears only "
            f"{min(len(v) for v in in_neighbours(graph).values())} others, or there are too few UAVs), "
            f"and W-MSR needs {need}-robust (2f+1); robustness is not computed exactly above {EXACT_MAX_UAVS} UAVs"
        ]
    if t.robust.witness is None:  # (one UAV)
        return [f"{head} is not tolerated: a single UAV has no neighbour to outvote a liar"]
    assert t.rs is not None
    out = (
        f"{head} is not tolerated with up to {f} liar{'s' if f > 1 else ''} among any UAV's in-neighbours: "
        f"the graph is {t.robust.r}-robust and W-MSR needs {need}-robust (2f+1); "
        f"neither of {describe(t.robust.witness)} is {need}-reachable (no UAV of either hears {need} outside it)"
    )
    if t.total_ok:
        return [out + f"; with at most {f} in all it is: the graph is ({f + 1}, {f + 1})-robust"]
    assert t.rs.witness is not None  # (s < f + 1 <= n: some pair breaks it)
    return [
        out + f"; nor with at most {f} in all: ({f + 1}, {f + 1})-robustness fails at {describe(t.rs.witness)} "
        f"(not every UAV of either hears {f + 1} outside it, and {t.rs.s} of them together do, fewer than {f + 1})"
    ]

"""Graph analysis of the communication topology: Laplacian, spanning tree, omega, rate.

Conventions (the paper's): an edge j -> i means UAV i hears UAV j, a_ij > 0; the
Laplacian is l_ii = sum_j a_ij, l_ij = -a_ij. 0 is a simple eigenvalue of L iff the digraph
has a directed spanning tree (Ren & Beard 2005); then omega^T L = 0, sum omega = 1,
omega >= 0 with omega_i > 0 exactly on the root strongly connected component, and
p-bar_d(t) -> 1 omega^T p-bar_d(0) for L-bar = diag(k1) L. No I/O.

The structure (reachability, roots, spanning tree) is plain Python; numpy is imported by
the three functions that build matrices, so that an agent process, which checks structure
only, does not load it (13 MB of resident memory per agent).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, Optional

if TYPE_CHECKING:
    import numpy as np


class Graph(NamedTuple):
    ids: tuple[int, ...]  # node ids, in the order of the matrices' rows
    edges: tuple[tuple[int, int, float], ...]  # (from j, to i, weight a_ij)

    @classmethod
    def of(cls, ids: Sequence[int], edges: Sequence[tuple[int, int, float]]) -> Graph:
        return cls(tuple(ids), tuple((int(j), int(i), float(w)) for j, i, w in edges))


def laplacian(graph: Graph) -> np.ndarray:
    """L, shape (n, n), rows and columns in ``graph.ids`` order."""
    import numpy as np

    index = {uid: k for k, uid in enumerate(graph.ids)}
    lap = np.zeros((len(graph.ids), len(graph.ids)))
    for j, i, w in graph.edges:
        lap[index[i], index[j]] -= w
        lap[index[i], index[i]] += w
    return lap


def reachable_from(graph: Graph, source: int) -> set[int]:
    """Ids reachable from ``source`` along directed edges j -> i (source included)."""
    out: dict[int, list[int]] = {uid: [] for uid in graph.ids}
    for j, i, _ in graph.edges:
        out[j].append(i)
    seen, stack = {source}, [source]
    while stack:
        for nxt in out[stack.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return seen


def roots(graph: Graph) -> list[int]:
    """Ids with a directed path to every node: the root component (empty: no spanning tree)."""
    everyone = set(graph.ids)
    return [uid for uid in graph.ids if reachable_from(graph, uid) == everyone]


def has_spanning_tree(graph: Graph) -> bool:
    return bool(roots(graph))


def leader_groups(graph: Graph) -> list[list[int]]:
    """The groups that hear no one outside themselves (each a strongly connected set no edge
    enters): one is the root component of a spanning tree; two or more are why there is none,
    each leading whom it reaches and none the others."""
    reach = {uid: reachable_from(graph, uid) for uid in graph.ids}
    groups: list[list[int]] = []
    for uid in graph.ids:
        group = sorted(v for v in reach[uid] if uid in reach[v])
        entered = any(j not in group and i in group for j, i, _ in graph.edges)
        if not entered and group not in groups:
            groups.append(group)
    return groups


def no_spanning_tree_reason(graph: Graph) -> str:
    """Why a graph without a spanning tree cannot reach consensus, one phrase."""
    groups = leader_groups(graph)
    named = "; ".join("UAV " + ", ".join(map(str, g)) if len(g) > 1 else f"UAV {g[0]}" for g in groups)
    return f"the graph has no directed spanning tree: {len(groups)} groups hear no one else ({named})"


def omega(graph: Graph, k1: Sequence[float]) -> Optional[np.ndarray]:
    """Left eigenvector of L-bar = diag(k1) L for eigenvalue 0 with sum 1, or None if the
    graph has no spanning tree (then 0 is not simple and there is no single omega)."""
    import numpy as np

    root_ids = roots(graph)
    if not root_ids:
        return None
    lbar = np.diag(np.asarray(k1, dtype=float)) @ laplacian(graph)
    n = lbar.shape[0]
    # omega^T L-bar = 0 and 1^T omega = 1: n + 1 equations of rank n; solve in least squares.
    system = np.vstack([lbar.T, np.ones((1, n))])
    rhs = np.zeros(n + 1)
    rhs[-1] = 1.0
    w, *_ = np.linalg.lstsq(system, rhs, rcond=None)
    root_set = set(root_ids)
    for k, uid in enumerate(graph.ids):  # exact zeros off the root component
        if uid not in root_set:
            w[k] = 0.0
    return w / w.sum()


def rate_bound(graph: Graph, k1: Sequence[float]) -> Optional[float]:
    """min Re(lambda) over the nonzero eigenvalues of L-bar, 1/s: the slowest consensus
    mode. None for one node or no spanning tree (then a second zero eigenvalue exists)."""
    import numpy as np

    if len(graph.ids) < 2 or not has_spanning_tree(graph):
        return None
    lbar = np.diag(np.asarray(k1, dtype=float)) @ laplacian(graph)
    eig = np.linalg.eigvals(lbar)
    eig = np.delete(eig, int(np.argmin(np.abs(eig))))  # the one zero eigenvalue
    return float(np.min(eig.real))

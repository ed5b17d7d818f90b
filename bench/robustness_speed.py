"""Benchmark: what ``corral check``'s exact robustness costs, N = 8 ... 20 UAVs.

For each N, three digraphs: the complete one (K_N), a random one (each ordered pair an edge
with probability 0.6, seeded) and a directed ring; per digraph the median over
``--repeats`` of the wall time of :func:`corral.theory.robustness.robustness` (the largest r) and
of :func:`corral.theory.robustness.rs_robustness` with r = 2 (the (f+1, f+1) check for f = 1).
Each pair of sets the definition ranges over is 3^N; the programme costs O(N 2^N). Prints
one JSON line per row, then a table::

    python bench/robustness_speed.py [--repeats 5] [--n 8,12,16,20]
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.table import print_table  # noqa: E402
from corral import graph as g  # noqa: E402
from corral.theory import robustness as rb  # noqa: E402


def digraphs(n: int) -> dict[str, g.Graph]:
    ids = range(n)
    rnd = random.Random(n)
    pairs = [(j, i) for i in ids for j in ids if i != j]
    return {
        "complete": g.Graph.of(ids, [(j, i, 1.0) for j, i in pairs]),
        "random p=0.6": g.Graph.of(ids, [(j, i, 1.0) for j, i in pairs if rnd.random() < 0.6]),
        "directed ring": g.Graph.of(ids, [(k, (k + 1) % n, 1.0) for k in ids]),
    }


def median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(sizes: list[int], repeats: int) -> list[dict]:
    rb.robustness(digraphs(4)["complete"])  # numpy's import, outside the figures
    rows = []
    for n in sizes:
        for name, graph in digraphs(n).items():
            found = rb.robustness(graph)
            rows.append(
                {
                    "n_uav": n,
                    "graph": name,
                    "r": found.r,
                    "s_for_r_2": rb.rs_robustness(graph, 2).s,
                    "pairs": 3**n,
                    "r_median_s": median_s(lambda graph=graph: rb.robustness(graph), repeats),
                    "rs_median_s": median_s(lambda graph=graph: rb.rs_robustness(graph, 2), repeats),
                    "repeats": repeats,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--n", default="8,12,16,20", help="comma-separated swarm sizes, at most 20")
    args = parser.parse_args()
    rows = main([int(x) for x in args.n.split(",")], args.repeats)
    print_table(
        "exact robustness (median wall time)",
        rows,
        "N=n_uav:d | graph=graph:>14 | r=r:d | s for r 2=s_for_r_2:d | pairs 3^N=pairs:.2e | "
        "r (s)=r_median_s:.4f | (2, s) (s)=rs_median_s:.4f",
    )

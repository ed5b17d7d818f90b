"""``corral new``: a scenario of N UAVs of every graph and offset kind loads, has a directed
spanning tree, keeps every UAV inside its box, is the same for the same arguments, and
``corral check`` finds the robustness a circulant promises; the file is never replaced
without ``--force``."""

from __future__ import annotations

import json

import pytest

from corral.commands import cli
from corral.new_scenario import GRAPHS, OFFSETS, edges_of, scenario_text
from corral.scenario import decode


@pytest.mark.parametrize("graph", GRAPHS)
@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("n", [2, 5, 12])
def test_every_kind_loads_with_a_spanning_tree_inside_its_box(graph, offset, n, tmp_path, capsys):
    path = tmp_path / "s.toml"
    argv = ["new", str(n), "--graph", graph, "--offset", offset, "--out", str(path)]
    assert cli.main(argv + (["--degree", "1"] if graph == "circulant" and n < 5 else [])) == 0
    scenario = decode(path.read_text(), source=str(path))
    assert list(scenario.ids) == list(range(1, n + 1))
    for u in scenario.uav:
        for axis, (lo, hi) in enumerate(scenario.box.bounds):
            assert lo < u.position[axis] < hi, (u.id, axis)
    capsys.readouterr()
    assert cli.main(["check", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["spanning_tree"] is True and report["n_uav"] == n
    assert report["n_edge"] == len(scenario.edge) and all(e.from_ != e.to for e in scenario.edge)


def test_a_circulant_is_as_robust_as_its_degree(tmp_path, capsys):
    path = tmp_path / "c.toml"
    assert cli.main(["new", "12", "--graph", "circulant", "--degree", "2", "--out", str(path)]) == 0
    capsys.readouterr()
    assert cli.main(["check", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["robustness"] >= 2, report["robustness"]
    assert len(edges_of(12, "circulant", degree=2)) == 12 * 4  # two on each side, each UAV


def test_the_same_arguments_give_the_same_file_and_another_seed_another_graph():
    assert scenario_text(20, graph="random", seed=3) == scenario_text(20, graph="random", seed=3)
    assert edges_of(20, "random", seed=3) != edges_of(20, "random", seed=4)
    ring = set(edges_of(20, "ring"))
    assert ring <= set(edges_of(20, "random", seed=3)) and len(ring) == 20  # (a spanning tree whatever the draw)


def test_without_out_it_prints_and_an_existing_file_is_kept_unless_forced(tmp_path, capsys):
    assert cli.main(["new", "4", "--name", "four"]) == 0
    printed = capsys.readouterr().out
    assert decode(printed, source="stdout").name == "four"
    path = tmp_path / "mine.toml"
    path.write_text("mine")
    assert cli.main(["new", "4", "--out", str(path)]) == 2
    assert "--out" in capsys.readouterr().err and path.read_text() == "mine"
    assert cli.main(["new", "4", "--name", "four", "--out", str(path), "--force"]) == 0
    assert path.read_text() == printed

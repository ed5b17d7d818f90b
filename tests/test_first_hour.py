"""What a newcomer meets in the first hour: the README's tour runs as printed in a fresh shell,
``make demo`` ends quietly on Ctrl-C, a graph without a directed spanning tree is said first and
named as the cause of no consensus."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading

import pytest

from conftest import PAPER, ROOT
from procs import TIMEOUT_S, wait_for


@pytest.mark.process
def test_make_demo_ends_quietly_on_ctrl_c():
    """Ctrl-C in a terminal is SIGINT to the whole foreground process group: make, its shell,
    corral up; make must not call that an error."""
    proc = subprocess.Popen(
        ["make", "-s", "demo"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        wait_for(
            lambda: any(x.startswith("dashboard: http://") for x in lines) or proc.poll() is not None,
            timeout_s=120.0,
            what="the demo's dashboard",
        )
        assert proc.poll() is None, "".join(lines)
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    reader.join(TIMEOUT_S)
    out = "".join(lines)
    assert proc.returncode == -signal.SIGINT, out  # (make itself ends by the signal, as Ctrl-C asks: no message)
    assert "make: ***" not in out and "interrupted by SIGINT" in out.splitlines()[-1], out


# -- a graph without a directed spanning tree: said first, and named as the cause ---------------


def _two_pairs(tmp_path):
    """paper-sim with edges 1 -> 2 and 3 -> 4 only: no directed spanning tree."""
    text = PAPER.read_text()
    text = text[: text.index("[[edge]]")] + "[[edge]]\nfrom = 1\nto = 2\n\n[[edge]]\nfrom = 3\nto = 4\n"
    path = tmp_path / "two-pairs.toml"
    path.write_text(text)
    return path


def test_leader_groups_are_the_sets_no_edge_enters():
    from corral.graph import Graph, leader_groups, no_spanning_tree_reason

    assert leader_groups(Graph.of([1, 2, 3, 4], [(1, 2, 1.0), (3, 4, 1.0)])) == [[1], [3]]
    ring = Graph.of([1, 2, 3], [(1, 2, 1.0), (2, 3, 1.0), (3, 1, 1.0)])
    assert leader_groups(ring) == [[1, 2, 3]]  # (one: the root component of a spanning tree)
    assert no_spanning_tree_reason(Graph.of([1, 2, 3], [(1, 2, 1.0), (2, 1, 1.0)])) == (
        "the graph has no directed spanning tree: 2 groups hear no one else (UAV 1, 2; UAV 3)"
    )


def test_check_says_first_that_the_graph_has_no_spanning_tree_and_its_verdict_is_no_consensus(tmp_path, capsys):
    from corral.commands import cli

    path = _two_pairs(tmp_path)
    assert cli.main(["check", str(path)]) == 0  # (an analysis that succeeded; --strict refuses it)
    lines = capsys.readouterr().out.splitlines()
    why = "2 groups hear no one else (UAV 1; UAV 3)"
    assert lines[1] == f"  directed spanning tree: NO: {why}: consensus is impossible"
    (verdict,) = [x for x in lines if x.startswith("  verdict: ")]
    assert verdict.startswith(f"  verdict: no consensus: the graph has no directed spanning tree: {why} (the start: ")
    assert cli.main(["check", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["spanning_tree"] is False and report["verdict"].startswith("no consensus: ")


@pytest.mark.process
def test_sim_warns_before_it_flies_and_its_verdict_names_the_graph(tmp_path):
    path = _two_pairs(tmp_path)
    argv = [sys.executable, "-m", "corral", "sim", str(path), "--duration", "2", "--summary", str(tmp_path / "s.json")]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    err, (last,) = done.stderr.splitlines(), done.stdout.splitlines()  # (the warning on stderr, the result on stdout)
    why = "the graph has no directed spanning tree: 2 groups hear no one else (UAV 1; UAV 3)"
    assert err[0] == f"corral sim: warning: {why}: consensus is impossible"
    assert " NO CONSENSUS: 0 violations, no consensus within 2.0 s" in last and last.endswith(why), last
    assert json.loads((tmp_path / "s.json").read_text())["no_consensus_because"] == why


@pytest.mark.process
def test_up_says_so_too(up_factory, tmp_path):
    up = up_factory("--clock", "lockstep", "--duration", "2", scenario=_two_pairs(tmp_path))
    code, err = up.finish()
    assert code == 0, err
    last = err.splitlines()[-1]
    assert last.startswith("corral up: 2.0 s simulated; NO CONSENSUS: "), last
    assert last.endswith("(UAV 1; UAV 3)") and "corral up: warning: the graph has no directed spanning tree" in err


# -- the README's tour, as printed, in a fresh shell after make setup ---------------------------

README = ROOT / "README.md"
FRESH_ENV = {
    "PATH": "/usr/local/bin:/usr/bin:/bin",
    "LANG": "C.UTF-8",
}  # (no venv on it: the README's step puts it there)


def _tour() -> tuple[list[str], str]:
    """The corral commands of the README's tour in its order, and the Watch step's command."""
    text = README.read_text()
    start = text.index("## A five-minute tour")
    tour = text[start : text.index("\n## ", start)]
    assert "`make setup` and then `source .venv/bin/activate` put `corral` on the PATH" in tour
    blocks = re.findall(r"```(?:sh)?\n(.*?)```", tour, re.S)
    lines = [line for block in blocks for line in block.splitlines() if line.startswith("corral ")]
    watch = re.search(
        r"`(corral up topologies/paper-sim\.toml --clock realtime --duration 3600\s+--run-dir runs/demo)`", tour
    )
    assert watch is not None
    return lines, " ".join(watch.group(1).split())


def _shell(line: str, home) -> subprocess.Popen:
    """``line`` as a newcomer types it: a fresh bash, the README's activation first."""
    env = {**FRESH_ENV, "HOME": str(home)}
    argv = ["bash", "--noprofile", "--norc", "-c", f"source .venv/bin/activate && {line}"]
    return subprocess.Popen(
        argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _ran(line: str, home, timeout_s: float = 300.0) -> tuple[str, str]:
    proc = _shell(line, home)
    out, err = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, (line, err[-2000:])
    return out, err


@pytest.mark.process
def test_the_readme_tour_runs_as_printed_in_a_fresh_shell(tmp_path):
    lines, watch = _tour()
    home = tmp_path / "home"
    home.mkdir()
    live = [x for x in lines if x.startswith(("corral edit --run-dir runs/demo", "corral fault runs/demo"))]
    before = lines[: lines.index(live[0])]
    after = lines[lines.index(live[-1]) + 1 :]
    assert [x.split()[1] for x in before] == ["check", "sim"] and len(live) == 5, lines
    _ran(before[0], home)
    out, _ = _ran(before[1], home)
    assert "ok: 0 violations, consensus at 6.46 s (spread 0.001 cm), 0.001 m from the predicted point" in out
    run_json = ROOT / "runs" / "demo" / "run.json"
    run_json.unlink(missing_ok=True)
    demo = _shell(watch, home)  # the Watch step, and the edits and faults while it flies
    try:
        wait_for(lambda: run_json.exists() or demo.poll() is not None, timeout_s=60.0, what="the demo's run.json")
        assert demo.poll() is None, demo.communicate()[1][-2000:]
        for line in live:
            out, _ = _ran(line, home, timeout_s=60.0)
            assert out.startswith("accepted") or line.startswith("corral fault"), (line, out)
        os.killpg(demo.pid, signal.SIGINT)  # (Ctrl-C)
        out, err = demo.communicate(timeout=TIMEOUT_S)
        assert demo.returncode == 130 and "interrupted by SIGINT" in out.splitlines()[-1], err[-2000:]
    finally:
        if demo.poll() is None:
            os.killpg(demo.pid, signal.SIGKILL)
            demo.wait()
    up, record, plot = after
    out, err = _ran(up, home)
    assert out.splitlines()[-1].startswith("corral up: 15.0 s simulated; ok: 0 violations, failsafe "), err[-500:]
    _ran(record, home)
    _ran(plot, home)
    for name in ("positions_3d.png", "beta_x.png", "beta_y.png", "spread_margin.png"):
        assert (ROOT / "runs" / "plots" / name).stat().st_size > 0, name


# -- a reference in metres ------------------------------------------------------------------------


def _with_reference(line: str) -> str:
    return PAPER.read_text().replace("reference = [-0.4, -0.1, 2.1]", line)


def test_a_reference_in_metres_is_the_transformed_reference_the_law_flies(capsys, tmp_path):
    from corral.commands import cli
    from corral.scenario import decode
    from corral.theory.prediction import predicted_consensus_beta
    from corral.transform import pbar_of

    scenario = decode(_with_reference("reference_m = [0.5, -0.25, 2.0]"), source="m.toml")
    box = scenario.box.bounds
    assert scenario.uav[0].reference == tuple(pbar_of(x, b) for x, b in zip((0.5, -0.25, 2.0), box))
    assert scenario.uav[0].reference_m is None  # (one reference, in p-bar, as the law takes it)
    same = "\n".join(x for x in PAPER.read_text().splitlines() if not x.startswith("reference = "))
    same = same.replace("[[uav]]\nid = ", "[[uav]]\nreference_m = [0.0, 0.0, 2.0]\nid = ")
    alike = decode(same, source="alike.toml")  # every UAV's reference at beta [0, 0, 2] m: consensus there
    assert predicted_consensus_beta(alike) == pytest.approx([0.0, 0.0, 2.0], abs=1e-12)
    path = tmp_path / "m.toml"
    path.write_text(_with_reference("reference_m = [0.5, -0.25, 2.0]"))
    assert cli.main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "  UAV 1: reference p-bar [0.2877, -0.1431, 0.0000] = beta [0.5000, -0.2500, 2.0000] m" in out
    assert "  UAV 2: reference p-bar [-0.3000, 0.2000, 2.4000] = beta [-0.5211, 0.3488, 3.6673] m" in out


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (
            "reference = [0.0, 0.0, 2.0]\nreference_m = [0.0, 0.0, 2.0]",
            "give reference (p-bar) or reference_m (beta, m), not both",
        ),
        ("reference_m = [0.0, 0.0, 4.0]", "must be strictly inside the box, z is not (p-bar is infinite at a wall)"),
        ("reference_m = [-9.0, 0.0, 1.0]", "must be strictly inside the box, x is not (p-bar is infinite at a wall)"),
    ],
)
def test_a_reference_in_metres_that_cannot_be_is_refused_naming_it(line, reason):
    from corral.scenario import ScenarioError, decode

    with pytest.raises(ScenarioError) as info:
        decode(_with_reference(line), source="m.toml")
    assert info.value.problems == [("$.uav[id=1].reference_m", reason)]


# -- a bridge's run lasts until Ctrl-C -----------------------------------------------------------


@pytest.mark.process
def test_up_with_foxglove_and_no_duration_says_so_and_flies_past_the_scenarios_end(tmp_path):
    from conftest import Watcher
    from procs import free_port

    argv = [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--clock", "lockstep"]
    argv += ["--foxglove", str(free_port()), "--run-dir", str(tmp_path / "run")]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()
        assert first == "corral up: --foxglove without --duration: flies until Ctrl-C (at most 24 h)\n", first
        wait_for(lambda: (tmp_path / "run" / "run.json").exists(), what="run.json")
        info = json.loads((tmp_path / "run" / "run.json").read_text())
        watcher = Watcher(info["router"], info["swarm"])
        try:  # past the scenario's 20 s (lockstep: a few seconds of wall time)
            wait_for(lambda: watcher.tick > 2500 or proc.poll() is not None, timeout_s=120.0, what="25 s flown")
        finally:
            watcher.close()
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=TIMEOUT_S)
        assert proc.returncode == 130, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# -- progress on a terminal ----------------------------------------------------------------------


@pytest.mark.process
def test_a_realtime_up_on_a_terminal_shows_its_progress_and_off_one_nothing(tmp_path):
    import pty

    leader, follower = pty.openpty()  # (stderr a terminal, as a user's shell gives it)
    argv = [sys.executable, "-m", "corral", "up", str(PAPER), "--headless", "--clock", "realtime", "--duration", "3"]
    proc = subprocess.Popen(
        [*argv, "--run-dir", str(tmp_path / "tty")], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=follower
    )
    os.close(follower)
    seen = b""
    try:
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # (the child closed the terminal: it ended)
                break
            if not chunk:
                break
            seen += chunk
    finally:
        proc.wait(TIMEOUT_S)
        os.close(leader)
    text = seen.decode(errors="replace")
    assert proc.returncode == 0, text
    drawn = [x for x in text.replace("\r\n", "\n").split("\r") if x.startswith("corral up paper-sim  [")]
    assert drawn, text
    assert re.search(r"/ 3\.00 s .*spread \d+\.\d cm, margin \d\.\d\d m, failsafe 0", drawn[-1]), drawn[-1]
    off = subprocess.run(
        [*argv, "--run-dir", str(tmp_path / "pipe")], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert off.returncode == 0 and "\r" not in off.stderr and len(off.stderr.splitlines()) == 1, (
        off.stderr
    )  # (its start)
    assert off.stdout.startswith("corral up: 3.0 s simulated; ") and len(off.stdout.splitlines()) == 1, off.stdout

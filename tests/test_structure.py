"""The package's structure holds (docs/design.md#layers): no import circle anywhere in
``corral/``, deferred imports (inside a function) included, and the finder does find one put
back; the layer contract fails when a layer is broken; every package's ``__init__.py``
says what it offers; no folder holds more than a quarter of the package's lines; every
subcommand module but the shell is short; no function is longer than 100 lines but the
law's fused hot path."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGE = ROOT / "corral"
FOLDER_SHARE_MAX = 0.25  # of corral/'s lines, per folder (the core's own modules count as one)
COMMAND_LINES_MAX = 250  # a subcommand module parses, calls a package and prints
FUNCTION_LINES_MAX = 100
# The one documented exception: the law's fused hot path, run by Controller.command every
# tick of every UAV (corral/agents/controller.py's docstring; bench/law_speed.py times it).
HOT_PATH = ("corral/agents/controller.py", "_track")


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the modules of ``corral`` it imports anywhere in its file (at the top, in a
    function, under ``TYPE_CHECKING``), for the package ``root/corral``."""
    files = {_module_name(root, p): p for p in (root / "corral").rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name in files}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    found.add(full if full in files else base)
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every set of modules that import each other round (strongly connected, 2 or more),
    each sorted (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            nxt = next(edges, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def _copy_tree(tmp_path: Path) -> Path:
    for name in ("pyproject.toml",):
        shutil.copy(ROOT / name, tmp_path / name)
    shutil.copytree(PACKAGE, tmp_path / "corral", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def test_no_import_circle_anywhere_deferred_imports_included():
    assert circles(import_graph(ROOT)) == []


def test_the_circle_finder_finds_one_put_back(tmp_path):
    """``corral/flags/options.py`` imports ``corral/flags/args.py``; a deferred import back
    (as the flag modules once took ``dest`` from options) is a circle."""
    root = _copy_tree(tmp_path)
    _append(root / "corral/flags/args.py", "\n\ndef _back():\n    from corral.flags import options  # noqa\n")
    found = circles(import_graph(root))
    assert any({"corral.flags.args", "corral.flags.options"} <= set(c) for c in found), found


@pytest.mark.process
def test_the_layer_contract_fails_when_a_layer_is_broken(tmp_path):
    """lint-imports on a copy of the tree: it holds as shipped, and a deferred import from
    the core up to corral up's supervisor breaks the layers, named in the report."""
    root = _copy_tree(tmp_path)
    lint = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    assert lint is not None

    def check() -> subprocess.CompletedProcess:
        env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(root)}
        return subprocess.run([lint, "--no-cache"], cwd=root, env=env, capture_output=True, text=True, timeout=120)

    kept = check()
    assert kept.returncode == 0, kept.stdout[-3000:] + kept.stderr[-2000:]
    _append(root / "corral/scenario.py", "\n\ndef _up():\n    from corral.up import process  # noqa\n")
    broken = check()
    assert broken.returncode != 0
    assert "BROKEN" in broken.stdout and "corral.scenario -> corral.up.process" in broken.stdout, broken.stdout[-3000:]


def test_every_package_says_what_it_offers():
    for init in sorted(PACKAGE.rglob("__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc.split()) >= 10, f"{init.relative_to(ROOT)} has no docstring saying what it offers"


def _lines(paths) -> int:
    return sum(len(p.read_text().splitlines()) for p in paths)


def test_no_folder_holds_more_than_a_quarter_of_the_lines():
    total = _lines(PACKAGE.rglob("*.py"))
    folders = {PACKAGE} | {p.parent for p in PACKAGE.rglob("__init__.py")}
    shares = {f.relative_to(ROOT).as_posix(): _lines(f.glob("*.py")) / total for f in folders}
    assert max(shares.values()) <= FOLDER_SHARE_MAX, sorted(shares.items(), key=lambda kv: -kv[1])[:3]


def test_every_subcommand_module_but_the_shell_is_short():
    long = {
        p.name: n
        for p in (PACKAGE / "commands").glob("*.py")
        if p.name != "cli.py" and (n := len(p.read_text().splitlines())) > COMMAND_LINES_MAX
    }
    assert long == {}


def test_no_function_over_100_lines_but_the_hot_path():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > FUNCTION_LINES_MAX and (rel, node.name) != HOT_PATH:
                    long.append((rel, node.name, n))
    assert long == []

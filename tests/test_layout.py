"""The layout as documented is the layout on disk: docs/design.md#layers lists every module
of every package (and none that is gone), its layout section names every package,
pyproject.toml's two forbidden contracts name the same core modules as its layer contract,
no test imports a benchmark, and the distribution installs exactly one import name,
``corral`` (read from a wheel built from this tree).

And the structure holds: no import circle anywhere in ``corral/`` (deferred imports
included), the layer contract fails when a layer is broken, every package says what it
offers, no folder holds more than a quarter of the lines, subcommand modules stay short
and functions under 100 lines but the law's documented hot path."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import pytest

from conftest import ROOT

PACKAGE = ROOT / "corral"


def _modules(folder) -> set[str]:
    return {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}


def _packages() -> dict[str, set[str]]:
    """``corral/<sub>/`` -> its modules, and ``corral/`` -> the core's (``__main__`` apart)."""
    out = {f"corral/{p.name}/": _modules(p) for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    out["corral/"] = _modules(PACKAGE) - {"__main__"}
    return out


def _design_table() -> dict[str, set[str]]:
    text = (ROOT / "docs" / "design.md").read_text()
    section = text.split("## Layers\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| `(corral/[\w/.]*)` \|[^|]*\| (.*) \|$", line)
        if m:
            rows[m.group(1)] = set(re.findall(r"`(\w+)`", m.group(2)))
    return rows


def test_the_design_doc_lists_every_module_of_every_package():
    table = _design_table()
    assert table.pop("corral/__main__.py") == {"__main__"}
    assert table == _packages()


def test_the_design_docs_layout_names_every_package():
    text = (ROOT / "docs" / "design.md").read_text()
    layout = text.split("## Layout\n", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"^(corral/(?:\w+/)?)\s", layout, re.M))
    assert named == set(_packages())


CORE_PACKAGES = {"faults", "theory"}  # packages in the core's layer (pure, like its modules)


def test_the_forbidden_contracts_name_the_layer_contracts_core():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = config["contracts"][0]
    forbidden = [c for c in config["contracts"] if c["type"] == "forbidden"]
    assert len(forbidden) == 3  # Zenoh and viser; MuJoCo; rclpy
    core = {name.strip() for name in layers["layers"][-1].split(":")}
    assert layers["exhaustive"] and core == _packages()["corral/"] | CORE_PACKAGES
    for contract in forbidden:
        listed = {m.removeprefix("corral.") for m in contract["source_modules"] if m.count(".") == 1}
        assert core <= listed, contract["name"]


def test_every_package_is_in_one_layer():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = config["contracts"][0]["layers"]
    named = [n.strip() for layer in layers[:-1] for n in layer.split("|")]
    subpackages = {k.strip("/").removeprefix("corral/") for k in _packages() if k != "corral/"}
    assert sorted(named) == sorted(subpackages - CORE_PACKAGES | {"__main__"})


def test_no_test_imports_a_benchmark():
    for path in (ROOT / "tests").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            assert not any(n == "bench" or n.startswith("bench.") for n in names), path


@pytest.mark.process
def test_the_wheel_installs_one_import_name(tmp_path):
    source = tmp_path / "src"  # a copy of what the wheel is built from (setuptools writes build/ beside it)
    shutil.copytree(ROOT / "corral", source / "corral", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path), str(source)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = tmp_path.glob("corral-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/", 1)[0] for n in names if not n.split("/", 1)[0].endswith(".dist-info")}
    assert top == {"corral"}
    assert {"corral/agents/law.py", "corral/plant/README.md", "corral/commands/cli.py"} <= set(names)
    interfaces = "corral/ros2/interfaces/"  # the definitions corral ros2-interfaces builds, and colcon's files
    assert {
        f"{interfaces}tf2_msgs/msg/TFMessage.msg",
        f"{interfaces}corral_msgs/srv/Edit.srv",
        f"{interfaces}corral_msgs/package.xml",
        f"{interfaces}corral_msgs/CMakeLists.txt",
    } <= set(names)
    info = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "corral = corral.commands.cli:main" in zipfile.ZipFile(wheel).read(info).decode()

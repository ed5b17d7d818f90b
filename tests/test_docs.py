"""The documentation: the README is a front door, the command-line reference is the parser,
and the site's build fails on a broken link.

- ``reference/cli.md`` is rendered from the parser by ``docs/cli_page.py`` when the site is
  built; the page is read back here (its command headings, and the option strings and names
  of its argument tables) and compared with a walk of the parser written here, every
  subcommand filled: the same commands, nested ones included, and for each exactly the same
  flags and positionals. Every argument has a ``help=``, so the page and ``--help`` say
  something for each.
- ``docs/hooks.py`` maps links written for GitHub to the site's pages; its rewrite is pure.
- The strict build itself runs in ``make docs`` (and so in ``make test``); the process test
  here runs ``make docs`` on a copy of the tree with one broken link and one broken anchor
  and checks that it fails naming exactly those two.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from corral.commands import cli

from conftest import ROOT

DOCS = ROOT / "docs"


def _load(name: str):
    """A module of docs/ (not a package; mkdocs loads these by path, with docs/ on sys.path)."""
    sys.path.insert(0, str(DOCS))
    try:
        spec = importlib.util.spec_from_file_location(f"docs_{name}", DOCS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(DOCS))


cli_page = _load("cli_page")


# -- the parser, walked here ----------------------------------------------------------------------


def _filled() -> argparse.ArgumentParser:
    top = cli.parser()
    (commands,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
    for name, sub in commands.choices.items():
        cli.fill(name, sub)
    return top


def _arguments(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]


def _tree(parser: argparse.ArgumentParser) -> dict[str, dict[str, set[str]]]:
    """prog -> {"flags": every option string, "positionals": every positional's name, as
    ``--help`` shows it}, for every command below ``parser``, nested ones included."""
    out = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                flags = {o for a in _arguments(sub) for o in a.option_strings}
                names = {a.metavar or a.dest for a in _arguments(sub) if not a.option_strings}
                out[sub.prog] = {"flags": flags, "positionals": {str(n) for n in names}}
                out.update(_tree(sub))
    return out


# -- the page, read back ----------------------------------------------------------------------------


def _page_tree(page: str) -> dict[str, dict[str, set[str]]]:
    """prog -> its flags and positionals, as the page's headings and table rows show them."""
    out: dict[str, dict[str, set[str]]] = {}
    current = None
    for line in page.splitlines():
        heading = re.match(r"^#{2,} (corral(?: [\w-]+)+)$", line)
        if heading:
            current = out.setdefault(heading.group(1), {"flags": set(), "positionals": set()})
            continue
        row = re.match(r"^\| (.+?) \| .* \| .* \|$", line)
        if current is None or not row or row.group(1) in ("argument", "---"):
            continue
        for span in re.findall(r"`([^`]+)`", row.group(1)):
            word = span.split()[0]
            current["flags" if word.startswith("-") else "positionals"].add(word)
    return out


def _differences(page: dict, parser: dict) -> list[str]:
    out = [f"{p}: not on the page" for p in parser.keys() - page.keys()]
    out += [f"{p}: on the page, not in the parser" for p in page.keys() - parser.keys()]
    for prog in page.keys() & parser.keys():
        for kind in ("flags", "positionals"):
            out += [f"{prog}: {kind[:-1]} {x} not on the page" for x in sorted(parser[prog][kind] - page[prog][kind])]
            out += [f"{prog}: {kind[:-1]} {x} not in the parser" for x in sorted(page[prog][kind] - parser[prog][kind])]
    return out


def test_the_cli_page_lists_every_subcommand_and_flag_of_the_parser():
    parser = _tree(_filled())
    page = _page_tree(cli_page.page())  # what the docs build writes as reference/cli.md
    assert _differences(page, parser) == []
    assert {"corral sim", "corral up", "corral edit add-edge", "corral edit fault"} <= page.keys()
    assert {"--link-stall", "--secure", "--foxglove"} <= page["corral up"]["flags"]
    assert {"--connect", "--router", "--listen"} <= page["corral agent"]["flags"]
    assert page["corral edit offset"]["positionals"] == {"ID"}


def test_the_comparison_sees_a_flag_the_page_lacks_and_one_it_has_too_many():
    top = _filled()
    stale = cli_page.render(top)
    sim = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction)).choices["sim"]
    sim.add_argument("--brand-new", help="added after the page was rendered")
    assert _differences(_page_tree(stale), _tree(top)) == ["corral sim: flag --brand-new not on the page"]
    extra = stale.replace("| `--quiet` |", "| `--quiet`, `--hush` |", 1)
    assert "corral sim: flag --hush not in the parser" in _differences(_page_tree(extra), _tree(top))
    gone = re.sub(r"(?ms)^### corral edit pause$.*?(?=^### )", "", stale)
    assert _differences(_page_tree(gone), _tree(_filled())) == ["corral edit pause: not on the page"]


def test_every_argument_of_every_command_has_help():
    """A good --help serves both: no row of the page, no line of ``--help`` without a word."""
    missing = []

    def visit(parser):
        for a in _arguments(parser):
            if isinstance(a, argparse._SubParsersAction):
                helps = {c.dest: c.help for c in a._choices_actions}
                missing.extend(f"{parser.prog} {n}" for n in a.choices if not helps.get(n))
                for sub in a.choices.values():
                    visit(sub)
            elif not a.help:
                missing.append(f"{parser.prog} {a.option_strings[0] if a.option_strings else a.metavar or a.dest}")

    visit(_filled())
    assert missing == []


def test_help_text_on_the_page_is_escaped():
    """``agent/<id>`` stays text (not an HTML tag), ``[J-I=]`` no link, ``|`` no cell break."""
    assert cli_page.text("agent/<id> [J-I=]MS a|b *x*") == r"agent/&lt;id&gt; \[J-I=\]MS a\|b \*x\*"
    page = cli_page.page()
    assert "agent/&lt;id&gt;" in page and "agent/<id>" not in page


# -- the README and the site's links --------------------------------------------------------------


def test_the_readme_is_a_front_door_with_the_dashboard_on_it():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 180, len(lines)
    shot = "![the dashboard mid-flight](docs/figures/dashboard.png)"
    assert shot in lines[:15]
    assert any(x.startswith("make demo ") for x in lines) and any(x.startswith("make test ") for x in lines)


def _absent_page() -> str:
    """The name of a page that docs/ does not have (for the links that must stay broken)."""
    name = "absent-page"
    assert not (DOCS / f"{name}.md").exists()
    return name


def test_links_written_for_github_go_to_the_sites_pages():
    hooks = _load("hooks")
    gone = _absent_page()
    readme = (
        "[faults](docs/faults.md#link-faults-wall-time) ![shot](docs/figures/dashboard.png) "
        f"[scenarios](topologies/README.md) [compose](docker-compose.yml) [gone](docs/{gone}.md) "
        "[web](https://example.org/x.md) [here](#figures)\n```\n[kept](docs/faults.md)\n```\n"
    )
    assert hooks.rewrite(readme, "README.md", "index.md") == (
        "[faults](faults.md#link-faults-wall-time) ![shot](figures/dashboard.png) "
        f"[scenarios](scenarios.md) compose [gone]({gone}.md) "
        "[web](https://example.org/x.md) [here](#figures)\n```\n[kept](docs/faults.md)\n```\n"
    )  # (the page that is not there: mkdocs reports it, as a page of the site that is missing)
    plant = "[design](../../docs/design.md#wrenches-not-actuators) [bad](../docs/design.md)"
    assert hooks.rewrite(plant, "corral/plant/README.md", "vehicle.md") == (
        "[design](design.md#wrenches-not-actuators) [bad](../docs/design.md)"
    )
    page = "[v](../corral/plant/README.md#cost) [cli](reference/cli.md) [t](theory.md#notation)"
    assert (
        hooks.rewrite(page, "docs/design.md", "design.md")
        == "[v](vehicle.md#cost) [cli](reference/cli.md) [t](theory.md#notation)"
    )
    assert hooks.rewrite("[s](../scenarios.md)", "docs/api/law.md", "api/law.md") == "[s](../scenarios.md)"


@pytest.mark.process
def test_a_broken_link_or_anchor_fails_make_docs(tmp_path):
    """A copy of what the site is built from, with one link to a page that is not there and
    one to an anchor that is not there: ``make docs``, the recipe ``make test`` runs, fails,
    and the warnings it names are exactly those two (so the tree as it is builds clean).
    Through make, not mkdocs directly: ``mkdocs build --strict --quiet`` drops the warnings
    before ``--strict`` counts them and passes."""
    tree = tmp_path / "tree"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(DOCS, tree / "docs", ignore=ignore)
    shutil.copytree(ROOT / "corral", tree / "corral", ignore=ignore)  # the API pages' sources
    shutil.copytree(ROOT / "topologies", tree / "topologies")
    for path in ROOT.iterdir():  # Makefile, mkdocs.yml, README.md and the files the pages name
        if path.is_file():
            shutil.copy(path, tree / path.name)
    page, gone = tree / "docs" / "faults.md", _absent_page()
    page.write_text(page.read_text() + f"\nSee [the tolerances]({gone}.md) and [the sweep](design.md#the-sweep).\n")
    venv = Path(sys.executable).parent.parent  # the one running the tests; -o setup: not set up again
    done = subprocess.run(
        ["make", "-o", "setup", "docs", f"VENV={venv}"], cwd=tree, capture_output=True, text=True, timeout=300
    )
    out = done.stdout + done.stderr
    warnings = [x for x in out.splitlines() if x.startswith("WARNING")]
    assert done.returncode == 2, out[-3000:]  # make's code for a recipe that failed
    assert len(warnings) == 2, "\n".join(warnings)
    assert f"'faults.md' contains a link '{gone}.md', but the target is not found" in warnings[0] + warnings[1]
    assert "the doc 'design.md' does not contain an anchor '#the-sweep'" in warnings[0] + warnings[1]
    assert "Aborted with 2 warnings in strict mode!" in out

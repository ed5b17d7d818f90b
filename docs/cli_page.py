"""The command-line reference page, rendered from the parser itself so that it cannot drift.

:func:`page` is what the docs build writes as ``reference/cli.md`` (docs/hooks.py): every
subcommand of ``corral`` with its parser filled (:func:`corral.commands.cli.fill`), nested
subcommands (``corral edit add-edge``) included, each with its usage and one table row per
argument: its option strings or name, its ``help=`` and its default. :func:`render` is the
pure part, a parser in and Markdown out; tests/test_docs.py holds the page to the parser.
"""

from __future__ import annotations

import argparse
import html
import re
from collections.abc import Iterator

USAGE_WIDTH = 96  # columns of the usage blocks (argparse's terminal width would make the page depend on it)

INTRO = """\
# Command line

This page is generated from `corral`'s own parser when the site is built
(`docs/cli_page.py`), so it lists every subcommand and every flag with its `--help` text;
`corral COMMAND --help` prints the same. What the commands print, their exit codes and the
summary they write are in [Commands](../commands.md).
"""


def subcommands(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    """The parser's subcommands action, if it has one."""
    found = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return found[0] if found else None


def walk(parser: argparse.ArgumentParser) -> Iterator[tuple[argparse.ArgumentParser, str]]:
    """Every subcommand's parser below ``parser``, depth first, with its one-line help."""
    action = subcommands(parser)
    if action is None:
        return
    helps = {a.dest: a.help or "" for a in action._choices_actions}
    for name, sub in action.choices.items():
        yield sub, helps.get(name, "")
        yield from walk(sub)


def anchor(prog: str) -> str:
    """The heading id of a command's section: ``corral edit add-edge`` -> ``corral-edit-add-edge``."""
    return prog.replace(" ", "-")


def text(s: str) -> str:
    """Help text as Markdown: HTML and Markdown's own characters escaped (``agent/<id>``
    stays visible, ``[J-I=]`` is no link, ``|`` splits no table cell)."""
    s = html.escape(" ".join(s.split()), quote=False)
    return re.sub(r"([\\`*_\[\]|])", r"\\\1", s)


def code(s: str) -> str:
    """``s`` as a code span, in a table cell."""
    return f"`{s}`".replace("|", "\\|")


def invocation(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    """An argument as ``--help`` shows it: ``--connect ENDPOINT, --router ENDPOINT``, ``SCENARIO``,
    ``--plant {mujoco,ideal}``; each option string in its own code span."""
    if not action.option_strings:
        return code(formatter._metavar_formatter(action, action.dest)(1)[0])
    if action.nargs == 0:
        return ", ".join(code(o) for o in action.option_strings)
    args = formatter._format_args(action, formatter._get_default_metavar_for_optional(action))
    return ", ".join(code(f"{o} {args}") for o in action.option_strings)


def default_of(action: argparse.Action) -> str:
    if action.required and action.option_strings:
        return "required"
    d = action.default
    if d is None or d is argparse.SUPPRESS or isinstance(d, bool) or isinstance(action, argparse._SubParsersAction):
        return ""
    return code(str(d))


def help_of(action: argparse.Action, formatter: argparse.HelpFormatter) -> str:
    if isinstance(action, argparse._SubParsersAction):
        names = ", ".join(f"[`{n}`](#{anchor(s.prog)})" for n, s in action.choices.items())
        return f"one of {names}"
    return text(formatter._expand_help(action)) if action.help else ""


def section(parser: argparse.ArgumentParser, line: str, depth: int) -> str:
    """One command's section: heading, its help line, usage, a table per argument group."""
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups, prefix="")
    usage = formatter.format_help().strip("\n")
    out = [f"{'#' * depth} {parser.prog}", ""]
    if line:
        out += [text(line), ""]
    if parser.description:
        out += [text(parser.description), ""]
    out += ["```text", usage, "```", ""]
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if not isinstance(a, argparse._HelpAction)]
        if not actions:
            continue
        out += [f"**{text(group.title or 'arguments')}**", "", "| argument | what | default |", "|---|---|---|"]
        out += [f"| {invocation(a, formatter)} | {help_of(a, formatter)} | {default_of(a)} |" for a in actions]
        out.append("")
    for group in parser._mutually_exclusive_groups:
        flags = " | ".join(code(a.option_strings[0]) for a in group._group_actions)
        out += [f"{'One of' if group.required else 'At most one of'} {flags}.", ""]
    return "\n".join(out)


def render(top: argparse.ArgumentParser) -> str:
    """The reference page of ``top``, whose subcommands' parsers are filled."""
    out = [INTRO, "| command | what |\n|---|---|"]
    commands = list(walk(top))
    out += [f"| [`{s.prog}`](#{anchor(s.prog)}) | {text(line)} |" for s, line in commands]
    out.append("")
    for sub, line in commands:
        out.append(section(sub, line, depth=1 + sub.prog.count(" ")))
    return "\n".join(out).rstrip("\n") + "\n"


def filled_parser() -> argparse.ArgumentParser:
    """``corral``'s parser with every subcommand's arguments added (they are added lazily
    when the command line is parsed: :func:`corral.commands.cli.fill`)."""
    from corral.commands import cli

    top = cli.parser()
    for name, sub in subcommands(top).choices.items():
        cli.fill(name, sub)
    return top


def page() -> str:
    """The page the docs build writes: corral's whole command line."""
    return render(filled_parser())

"""The readable table every bench prints after its JSON: one row per dict, right-aligned."""

from __future__ import annotations

from collections.abc import Sequence


def print_table(title: str, rows: Sequence[dict], columns: str) -> None:
    """Print ``title``, a header line and one line per row. ``columns`` is
    ``"header=key:format | ..."`` (e.g. ``"N=n_uav:d | up RTF=up_rtf:.2f"``; ``=key`` may be
    left out when the header is the key, ``:format`` when plain ``str`` will do). A column
    is as wide as its header (at least 6); None prints as "-"."""
    specs = []
    for item in columns.split("|"):
        head, _, fmt = item.strip().partition(":")
        header, _, key = head.partition("=")
        specs.append((header, key or header, fmt, max(6, len(header))))
    print(f"\n{title}")
    print(" ".join(f"{header:>{w}}" for header, _, _, w in specs))
    for row in rows:
        print(" ".join(f"{'-' if row[k] is None else format(row[k], fmt):>{w}}" for _, k, fmt, w in specs))

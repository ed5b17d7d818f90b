"""The docs build's hooks (mkdocs.yml ``hooks:``): the generated pages and the links to them.

- The home page is ``README.md``, the scenario format ``topologies/README.md`` and the
  vehicle model ``corral/plant/README.md``: each stays beside what it documents (the plant's
  ships in the wheel, next to the code whose numbers it sources) and the site's page of it
  (:data:`INCLUDED`), a one-line pointer in ``docs/``, gets its text when the site is built.
- The command-line reference (:data:`CLI_PAGE`, a pointer in ``docs/`` too) gets the page
  rendered from the parser (``docs/cli_page.py``).
- Links are written to work on GitHub, relative to the file they are in; in the site, a link
  to an included file goes to its page, one into ``docs/`` to that page, and one to a file of
  the repository that the site does not have (``docker-compose.yml``, a module) becomes its
  text. Nothing that is not there is hidden: a link into ``docs/`` is mapped to its page
  whether the page exists or not, and a link to any other file that does not exist is left
  as written, so that mkdocs reports either (and ``--strict`` fails the build).
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

import cli_page  # docs/cli_page.py: mkdocs has docs/ on sys.path while it loads this file

ROOT = Path(__file__).resolve().parent.parent
INCLUDED = {  # a file of the repository outside docs/ -> its page in the site
    "README.md": "index.md",
    "topologies/README.md": "scenarios.md",
    "corral/plant/README.md": "vehicle.md",
}
CLI_PAGE = "reference/cli.md"
_LINK = re.compile(r"(!?)\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(([^()\s]+)\)")
_FENCE = re.compile(r"^\s*(```|~~~)")


def on_page_markdown(markdown, page, config, files):
    uri = page.file.src_uri
    if uri == CLI_PAGE:
        return cli_page.page()
    source = {v: k for k, v in INCLUDED.items()}.get(uri)
    if source is not None:  # the pointer's place: the text of the file it points to
        markdown = (ROOT / source).read_text()
    return rewrite(markdown, source or f"docs/{uri}", uri)


def rewrite(markdown: str, source: str, page: str) -> str:
    """``markdown`` of the repository's file ``source`` with its links as page ``page`` of the
    site needs them (fenced code left alone)."""
    out, fenced = [], False
    for line in markdown.splitlines(keepends=True):
        if _FENCE.match(line):
            fenced = not fenced
        out.append(line if fenced else _LINK.sub(lambda m: _link(m, source, page), line))
    return "".join(out)


def _link(m: re.Match, source: str, page: str) -> str:
    bang, label, target = m.groups()
    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
        return m.group(0)  # a URL, an anchor on the page, an absolute path: as written
    path, _, fragment = target.partition("#")
    where = posixpath.normpath(posixpath.join(posixpath.dirname(source), path))
    if where in INCLUDED:
        site = INCLUDED[where]
    elif where.startswith("docs/"):
        site = where.removeprefix("docs/")
    elif not where.startswith("../") and (ROOT / where).is_file() and not bang:
        return label  # a file of the repository that the site has not: its name, unlinked
    else:
        return m.group(0)  # not there: mkdocs says so
    relative = posixpath.relpath(site, posixpath.dirname(page) or ".")
    return f"{bang}[{label}]({relative}{'#' + fragment if fragment else ''})"

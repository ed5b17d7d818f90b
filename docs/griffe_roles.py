"""A griffe extension for the API pages (mkdocs.yml): the docstrings' Sphinx roles,
``:func:`load```, ``:class:`~corral.scenario.Scenario```, as the code spans they mean
(Markdown has no roles, and would show the role's name as text)."""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:mod|func|class|meth|attr|data|obj|exc|const):`~?([^`]+)`")


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(r"``\1``", obj.docstring.value)

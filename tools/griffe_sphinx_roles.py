"""A griffe extension for the API reference (``mkdocs.yml``): the docstrings' Sphinx
roles (``:class:`X```, ``:func:`~a.b.c```) become plain code spans (``X``, ``c``), which
the Markdown of mkdocstrings renders; the Google-style sections are left as they are."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|exc|obj|const):`(~?)([^`]+)`")


def plain_roles(text: str) -> str:
    """``text`` with each Sphinx role replaced by a code span of its target (the last
    dotted part for a ``~`` target)."""
    return ROLE.sub(lambda m: f"`{m.group(2).split('.')[-1] if m.group(1) else m.group(2)}`", text)


class SphinxRoles(griffe.Extension):
    """Rewrites the docstring of every object griffe loads (:func:`plain_roles`)."""

    def on_instance(self, *, obj: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain_roles(obj.docstring.value)

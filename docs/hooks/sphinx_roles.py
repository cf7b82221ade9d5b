"""A Griffe extension for the API reference: the docstrings' Sphinx roles read as code.

The docstrings cross-reference with Sphinx roles (``:class:`~torchrl_novelty.app.trainer.Trainer```),
which ``help()`` and IDEs show as they are but mkdocstrings' Google style would print literally.
This turns each into inline code: the last name with ``~`` (``Trainer``), else the whole target.

Example:
    >>> plain_roles("see :class:`~torchrl_novelty.app.trainer.Trainer` and :func:`torch.manual_seed`")
    'see `Trainer` and `torch.manual_seed`'
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|func|meth|attr|data|mod|obj|exc|const):`(~?)([^`]+)`")


def plain_roles(text: str) -> str:
    """``text`` with every Sphinx role replaced by inline code of its target."""
    return ROLE.sub(lambda match: f"`{match[2].rsplit('.', 1)[-1] if match[1] else match[2]}`", text)


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring Griffe loads (mkdocs.yml: ``extensions: [docs/hooks/sphinx_roles.py]``)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain_roles(obj.docstring.value)

"""Griffe extension for the API reference: the docstrings' reStructuredText roles as Markdown.

The sources write ``:class:`~navkit.planning.PathPlan``` and ``:func:`navkit.sim.run_episode```
(Sphinx roles) and ``::`` before literal blocks; mkdocstrings renders docstrings as Markdown,
so this extension rewrites each role to inline code (the last component after a leading
``~``, as Sphinx shows it), ``::`` to ``:`` and simple tables to fenced blocks before
rendering.
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc|const):`(~?)([^`]+)`")


def _role(m: re.Match[str]) -> str:
    target = m.group(2)
    return f"`{target.rsplit('.', 1)[-1]}`" if m.group(1) else f"`{target}`"


_RULE = re.compile(r"^\s*=+(?:\s+=+)+\s*$")


def _tables(text: str) -> str:
    """reStructuredText simple tables (between ``===  ===`` rules) as fenced text blocks."""
    out: list[str] = []
    rules = 0
    for line in text.split("\n"):
        if _RULE.match(line):
            if rules == 0:
                out.append("```text")
            rules += 1
            out.append(line)
            if rules == 3:
                out.append("```")
                rules = 0
            continue
        out.append(line)
    if rules:  # an unterminated table: close the fence
        out.append("```")
    return "\n".join(out)


def markdown(text: str) -> str:
    """``text`` with Sphinx roles as inline code, ``::`` literal-block markers as ``:`` and
    simple tables as fenced blocks."""
    text = _ROLE.sub(_role, text)
    text = re.sub(r"(?<=\S)::(\s*\n)", r":\1", text)
    return _tables(text)


class RstRoles(Extension):
    def on_instance(self, *, obj: Any, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)

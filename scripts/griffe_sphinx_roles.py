"""A griffe extension for the documentation site: Sphinx roles in docstrings become links.

The docstrings cross-reference with Sphinx roles (``:func:`simulate```, ``:class:`~a.b.C```,
``:data:`LAWS```), which Markdown would print as they are. Loaded by mkdocstrings (see
``mkdocs.yml``), this rewrites each role into a mkdocs-autorefs reference to the object it
names, resolved from the docstring's own scope as Sphinx would: ``~`` keeps the last part as
the title, ``title <target>`` sets it. A reference to a formationlab object must resolve (an
unknown target is a warning, so an error under ``mkdocs build --strict``); one to a private
object or another package (numpy, matplotlib…) links nowhere and is shown as code. The reST
literal-block marker ``::`` at the end of a line becomes ``:`` (the indented block after it
is code in Markdown too).

It changes only the docstrings griffe hands to mkdocstrings, never the source files.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|data|attr|mod|obj|exc|const):`([^`]+)`")
TITLED = re.compile(r"^(?P<title>.*?)\s*<(?P<target>[^>]+)>$")
LITERAL_MARKER = re.compile(r"(?<=\S)::$", flags=re.M)
PACKAGE = "formationlab"


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles into autorefs in every docstring of the loaded package."""

    def on_object(self, *, obj: griffe.Object, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if obj.is_alias or obj.docstring is None:
            return
        text = ROLE.sub(lambda m: _autoref(obj, m.group(1)), obj.docstring.value)
        obj.docstring.value = LITERAL_MARKER.sub(":", text)


def _autoref(obj: griffe.Object, text: str) -> str:
    explicit = TITLED.match(text)
    target = explicit["target"] if explicit else text
    short = target.startswith("~")
    target = target.lstrip("~.")
    title = explicit["title"] if explicit else target.rsplit(".", 1)[-1] if short else target
    identifier = _resolve(obj, target)
    parts = identifier.split(".")
    public = parts[0] == PACKAGE and not any(part.startswith("_") for part in parts)
    optional = "" if public else " optional"  # private objects have no page to link to
    return (
        f'<autoref identifier="{html.escape(identifier)}"{optional}>'
        f"<code>{html.escape(title)}</code></autoref>"
    )


def _resolve(obj: griffe.Object, target: str) -> str:
    """The full path of ``target`` seen from ``obj``: itself if already full or unknown."""
    head, _, rest = target.partition(".")
    if head == PACKAGE:
        return target
    try:
        base = obj.resolve(head)  # obj's scope, then its parents' (as Sphinx looks names up)
    except griffe.NameResolutionError:
        return target
    return f"{base}.{rest}" if rest else base

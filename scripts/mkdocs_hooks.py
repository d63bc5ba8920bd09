"""mkdocs hooks of the documentation site (``hooks:`` in ``mkdocs.yml``).

``docs/cli.md`` holds the marker :data:`CLI_MARKER`; the build replaces it with the reference
of every ``formationlab`` command, read from the command line itself (click's help records of
the typer app: arguments, options, defaults), so the page can never fall behind the code.
A Sphinx role naming a formationlab object in any page (``:mod:`formationlab.formations```)
becomes a link to its API page.
"""

from __future__ import annotations

import html
import re
from typing import Any

CLI_MARKER = "<!-- cli-reference -->"
CLI_PAGE = "cli.md"


#: A Sphinx role in a page (docs/scenarios.md is generated from docstrings that use them).
ROLE = re.compile(r":(?:class|func|meth|data|attr|mod|obj|exc):`~?(formationlab[\w.]*)`")


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    markdown = ROLE.sub(lambda m: f"[`{m[1]}`][{m[1]}]", markdown)  # an autorefs link
    if page.file.src_uri != CLI_PAGE:
        return markdown
    if CLI_MARKER not in markdown:
        from mkdocs.exceptions import PluginError

        raise PluginError(f"docs/{CLI_PAGE} lost its marker {CLI_MARKER}")
    return markdown.replace(CLI_MARKER, cli_reference())


def _text(text: str) -> str:
    """Help text as Markdown: HTML and emphasis characters escaped, paragraphs kept."""
    return re.sub(r"([*_\[\]`])", r"\\\1", html.escape(text, quote=False))


def cli_reference() -> str:
    """Markdown for every command of the ``formationlab`` app: usage, arguments, options."""
    import click
    import typer.main

    from formationlab.cli import app

    group = typer.main.get_command(app)
    root = click.Context(group, info_name="formationlab")
    out: list[str] = []
    for name in group.list_commands(root):
        command = group.get_command(root, name)
        if command is None or command.hidden:
            continue
        ctx = click.Context(command, info_name=name, parent=root)
        usage = " ".join(["formationlab", name, *command.collect_usage_pieces(ctx)])
        out += [f"### `formationlab {name}`", "", _text(command.help or ""), ""]
        out += ["```console", f"$ {usage}", "```", ""]
        for kind, title in (("argument", "Arguments"), ("option", "Options")):
            records = [
                param.get_help_record(ctx)
                for param in command.get_params(ctx)
                if param.param_type_name == kind and param.name != "help"
            ]
            records = [record for record in records if record is not None]
            if not records:
                continue
            out += [f"**{title}**", ""]
            for flags, meaning in records:
                out += [f"`{flags}`", f":   {_text(meaning) or '—'}", ""]
    return "\n".join(out)

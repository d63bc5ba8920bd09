"""Reading YAML that a user wrote: scenario files and ``--set``/``--vary`` values.

PyYAML's safe loader is the base (plain data only: no Python tags), hardened against input
that would otherwise crash or stall a run:

* files are UTF-8, with or without a byte-order mark; UTF-16/32, Latin-1 and binary files are
  refused with a :class:`~formationlab.errors.ConfigError` saying which encoding is expected
  (never a ``UnicodeDecodeError``);
* a file is at most :data:`MAX_BYTES` (10 MB);
* aliases may add at most :data:`MAX_ALIAS_NODES` nodes when expanded, and a node may not
  contain itself: an "alias bomb" (nine levels of ``b: &b [*a, *a, …]``) is refused in
  milliseconds instead of filling the memory when the scenario is validated;
* nesting is at most :data:`MAX_DEPTH` levels;
* a key given twice in one mapping is refused with its path and both line numbers (PyYAML
  silently keeps the last one); a merge key ``<<`` may still be overridden;
* an empty document (an empty file, or only comments) is refused when a document is
  required: write ``{}`` for "all defaults".

Syntax errors keep the form ``FILE: got 'invalid YAML at line L, column C', expected valid
YAML (problem)``.

Examples
--------
>>> load_text("law: {kg: 2}")
{'law': {'kg': 2}}
>>> load_text("law: {kg: 2, kg: 3}", source="--set law")
Traceback (most recent call last):
...
formationlab.yamlio.InputError: --set law: law.kg: got a second 'kg' at line 1, column 14, \
expected each key once in a mapping (the first is at line 1, column 7)
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from formationlab.errors import ConfigError

__all__ = [
    "MAX_ALIAS_NODES",
    "MAX_BYTES",
    "MAX_DEPTH",
    "InputError",
    "YAMLSyntaxError",
    "key_path",
    "load_file",
    "load_text",
]

#: Largest YAML file read, in bytes.
MAX_BYTES = 10 * 1024 * 1024
#: Most nodes that aliases may add to a document when expanded.
MAX_ALIAS_NODES = 100_000
#: Deepest nesting of sequences and mappings.
MAX_DEPTH = 100

_UTF8 = "UTF-8 text, with or without a byte-order mark"
_MERGE = "tag:yaml.org,2002:merge"
_NESTING = f"at most {MAX_DEPTH} levels of nested lists and mappings"
_BOMS = (  # longest first: the UTF-32 LE mark starts with the UTF-16 LE one
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


class InputError(ConfigError):
    """A :class:`ConfigError` in a document; the message starts with the document's name.

    Examples
    --------
    >>> print(InputError("team.yaml", "robots", 1, "a mapping"))
    team.yaml: robots: got 1, expected a mapping
    >>> try:
    ...     load_text("{law: {kg: 1}, law: {kg: 2}}", source="team.yaml")
    ... except InputError as err:
    ...     print(err.field)
    law
    """

    def __init__(
        self, source: str | None, field: str, value: Any, expected: str, hint: str | None = None
    ):
        super().__init__(field, value, expected, hint)
        self.source = source
        if source:
            self.args = (f"{source}: {self.args[0]}",)

    def __str__(self) -> str:
        return self.args[0]


class YAMLSyntaxError(ConfigError):
    """The text is not valid YAML (or uses a tag the safe loader refuses).

    Examples
    --------
    >>> try:
    ...     load_text("law: [1,", source="--set law")
    ... except YAMLSyntaxError as err:
    ...     print(err.field, "|", err.value)
    --set law | invalid YAML at line 1, column 9
    """


class _Text:
    """A value printed as is (not quoted) in a ConfigError message."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self) -> str:
        return self.text


def load_file(path: str | os.PathLike[str], *, field: str = "scenario") -> Any:
    """The data of a YAML file, checked as described in the module docstring.

    Parameters
    ----------
    path : path-like
    field : str
        Names the file in the error for a file that cannot be read.

    Returns
    -------
    object
        Plain data (never None: an empty document is an error).

    Raises
    ------
    ConfigError
        One line naming the file, what was found and what was expected.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "team.yaml"
    >>> _ = path.write_text("robots: {count: 3}", encoding="utf-8")
    >>> load_file(path)
    {'robots': {'count': 3}}
    >>> _ = path.write_text("", encoding="utf-8")
    >>> try:
    ...     load_file(path)
    ... except ConfigError as err:
    ...     print(err.expected)
    a mapping of sections
    >>> tmp.cleanup()
    """
    path = Path(path)
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(field, str(path), "a readable YAML file", exc.strerror) from None
    if len(raw) > MAX_BYTES:
        raise ConfigError(
            str(path), _Text(f"more than {MAX_BYTES} bytes"), f"a file of at most {_mb()} MB"
        )
    text = decode(raw, str(path))
    return load_text(text, source=str(path), allow_empty=False)


def decode(raw: bytes, source: str) -> str:
    """UTF-8 bytes (a leading byte-order mark is dropped) as text, or a clear ConfigError."""
    for mark, name in _BOMS:
        if raw.startswith(mark):
            raise ConfigError(
                source,
                _Text(f"{name} text (it starts with a {name} byte-order mark)"),
                _UTF8,
                "save the file as UTF-8",
            )
    raw = raw.removeprefix(b"\xef\xbb\xbf")
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise ConfigError(
            source,
            _Text(f"binary data (a NUL byte at {_place(raw, nul)})"),
            _UTF8,
            "is it a YAML file? UTF-16 without a byte-order mark looks like this too",
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        byte = raw[exc.start]
        raise ConfigError(
            source,
            _Text(f"byte 0x{byte:02X} at {_place(raw, exc.start)} (not UTF-8)"),
            _UTF8,
            "Latin-1 or Windows-1252 text? save the file as UTF-8",
        ) from None


def _place(raw: bytes, offset: int) -> str:
    line = raw.count(b"\n", 0, offset) + 1
    column = offset - (raw.rfind(b"\n", 0, offset) + 1) + 1
    return f"line {line}, column {column}"


def _mb() -> str:
    return f"{MAX_BYTES / (1024 * 1024):g}"


def load_text(text: str, *, source: str | None = None, allow_empty: bool = True) -> Any:
    """The data of one YAML document, checked as described in the module docstring.

    Parameters
    ----------
    text : str
    source : str, optional
        Where the text comes from (a file name, ``--set law.kg``), first in every message.
    allow_empty : bool, default True
        Whether an empty document (None) is accepted.

    Raises
    ------
    ConfigError
        For invalid YAML (with line and column), a duplicate key, too many aliases, too deep
        nesting, a too long text or, unless allowed, an empty document.

    Examples
    --------
    >>> load_text("law: {name: saturated, kg: 2}")
    {'law': {'name': 'saturated', 'kg': 2}}
    >>> load_text("") is None, load_text("[1, 2]")
    (True, [1, 2])
    """
    if len(text) > MAX_BYTES:
        raise InputError(
            source, "document", _Text(f"{len(text)} characters"), f"at most {MAX_BYTES} characters"
        )
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is not None:
            _Checker(source).check(node)
        data = None if node is None else loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise _syntax_error(exc, source) from None
    except RecursionError:
        raise InputError(source, "document", _Text("deeper nesting"), _NESTING) from None
    finally:
        loader.dispose()
    if data is None and not allow_empty:
        raise ConfigError(
            source or "document",
            _Text("an empty document"),
            "a mapping of sections",
            "it holds nothing but blank lines, comments or null: write {} to use every default",
        )
    return data


def _syntax_error(exc: yaml.YAMLError, source: str | None) -> YAMLSyntaxError:
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return YAMLSyntaxError(source or "document", f"invalid YAML at {where}", "valid YAML", problem)


def _at(node: Node) -> str:
    return f"line {node.start_mark.line + 1}, column {node.start_mark.column + 1}"


def _path_text(path: tuple) -> str:
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part + 1}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "document"


class _Checker:
    """One pass over the composed node graph (aliases are shared nodes, each visited once)."""

    def __init__(self, source: str | None):
        self.source = source
        self.sizes: dict[int, int] = {}  # id(node) → nodes once every alias is expanded
        self.active: set[int] = set()

    def check(self, root: Node) -> None:
        expanded = self.size(root, (), 0)
        added = expanded - len(self.sizes)
        if added > MAX_ALIAS_NODES:
            raise InputError(
                self.source,
                "document",
                _Text(f"aliases that expand to {expanded} nodes from {len(self.sizes)}"),
                f"aliases adding at most {MAX_ALIAS_NODES} nodes",
                "an alias bomb? write the repeated values out",
            )

    def size(self, node: Node, path: tuple, depth: int) -> int:
        key = id(node)
        if key in self.sizes:
            return self.sizes[key]
        if key in self.active:
            where = _Text(f"an alias at {_at(node)}")
            expected = "an alias of a node that does not contain it"
            raise InputError(self.source, _path_text(path), where, expected)
        if depth > MAX_DEPTH:
            where = _Text(f"deeper nesting at {_at(node)}")
            raise InputError(self.source, _path_text(path), where, _NESTING)
        self.active.add(key)
        total = 1
        if isinstance(node, SequenceNode):
            for k, child in enumerate(node.value):
                total += self.size(child, (*path, k), depth + 1)
        elif isinstance(node, MappingNode):
            first: dict[tuple[str, str], Node] = {}
            for key_node, value_node in node.value:
                name: Any = "<<"
                if isinstance(key_node, ScalarNode) and key_node.tag != _MERGE:
                    name = key_node.value
                    ident = (key_node.tag, key_node.value)
                    if ident in first:
                        raise InputError(
                            self.source,
                            _path_text((*path, name)),
                            _Text(f"a second {name!r} at {_at(key_node)}"),
                            "each key once in a mapping",
                            f"the first is at {_at(first[ident])}",
                        )
                    first[ident] = key_node
                total += self.size(key_node, path, depth + 1)
                total += self.size(value_node, (*path, name), depth + 1)
        self.active.discard(key)
        self.sizes[key] = total
        return total


_ITEM = re.compile(r"\[(\d+)\]")
_KEY_PATH = "a key path like law.kg or world.walls[1].doors[1].width (items numbered from 1)"


def key_path(text: str, field: str = "--set") -> str:
    """A ``--set``/``--vary`` key in the dotted form the scenario uses.

    Error messages print list items as ``walls[1]`` (1-based); ``--set`` accepts that form as
    well as ``walls.1``, so a field can be copied from a message.

    Examples
    --------
    >>> key_path("world.walls[1].doors[2].width"), key_path("robots.3.m"), key_path(" law.kg ")
    ('world.walls.1.doors.2.width', 'robots.3.m', 'law.kg')
    """
    key = text.strip()
    dotted = _ITEM.sub(r".\1", key)
    if not key or "[" in dotted or "]" in dotted or not all(p.strip() for p in dotted.split(".")):
        raise ConfigError(field, text, _KEY_PATH)
    return dotted

"""Reference documentation of the scenario schema, generated from the pydantic models.

Also documents every registered path primitive (:data:`formationlab.reference.PRIMITIVES`) from
its declared parameters, and every registered law's gains.
"""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from formationlab.laws import LAWS
from formationlab.reference import Parameter, PathItem, primitive_kinds, primitive_parameters
from formationlab.reference.schema import summary
from formationlab.scenario import inner_model

__all__ = ["scenario_reference"]


def _type_name(annotation: Any) -> str:
    """A short human name for a type annotation (``number``, ``list of (number, number)``)."""
    if annotation == PathItem:
        return "[path primitive](#path-primitives)"
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_name(args[0])
    if origin is typing.Literal:
        return " / ".join(f"`{a}`" for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if origin is list:
        return f"list of {_type_name(args[0])}"
    if origin is tuple:
        return "(" + ", ".join(_type_name(a) for a in args) + ")"
    if origin is dict:
        return f"mapping {_type_name(args[0])} → {_type_name(args[1])}"
    names = {float: "number", int: "integer", str: "string", bool: "true/false",
             type(None): "null", Any: "any"}  # fmt: skip
    if annotation in names:
        return names[annotation]
    return getattr(annotation, "__name__", str(annotation))


def _default(field: Any) -> str:
    if field.default is not PydanticUndefined:
        value = field.default
    elif field.default_factory is not None:
        value = field.default_factory()
    else:
        return "required"
    if isinstance(value, BaseModel):
        return "see below"
    if isinstance(value, list) and value and isinstance(value[0], BaseModel):
        return f"{len(value)} × defaults"
    return f"`{value!r}`"


def _rows(model: type[BaseModel], prefix: str, out: list[str], seen: set[str]) -> None:
    nested = []
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        sub = inner_model(field.annotation)
        kind = sub.__name__ if sub else _type_name(field.annotation)
        if sub and typing.get_origin(field.annotation) is list:
            kind = f"list of {sub.__name__}"
        elif sub and typing.get_origin(field.annotation) in (typing.Union, types.UnionType):
            kind = _type_name(field.annotation)  # e.g. plan: list of Switch or `auto` or …
        meaning = (field.description or "").replace("|", "/")
        out.append(f"| `{path}` | {kind} | {_default(field)} | {meaning} |")
        if sub is not None and sub.__name__ not in seen:
            seen.add(sub.__name__)
            nested.append((sub, path + ("[k]." if "list" in kind else ".")))
    for sub, path in nested:
        doc = (sub.__doc__ or "").strip().splitlines()[0] if sub.__doc__ else ""
        out.append("")
        out.append(f"### `{path.rstrip('.')}` — {sub.__name__}")
        out.append("")
        if doc:
            out.append(doc)
            out.append("")
        out.append("| field | type | default | meaning |")
        out.append("| --- | --- | --- | --- |")
        _rows(sub, path, out, seen)


#: The example of the path primitives section (a test checks that it is a valid path).
PATH_EXAMPLE = """\
motion:
  kind: path
  cruise_speed: 0.5
  path:
  - {kind: forward, distance: 10}
  - {kind: turn_left, radius: 4, angle_deg: 90}
  - {kind: wait, duration: 2}
  - {kind: waypoints, points: [[4, 24], [14, 24]], corner_length: 2}
"""

_BOUNDS = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤"}


def _accepted(p: Parameter) -> str:
    """The declared bounds of a parameter, ``> 0, ≤ 360``."""
    parts = [f"{_BOUNDS[k]} {v:g}" for k, v in p.bounds.items() if k in _BOUNDS]
    if "min_length" in p.bounds:
        parts.append(f"at least {p.bounds['min_length']:g} item(s)")
    return ", ".join(parts) or "any"


def primitive_reference() -> list[str]:
    """Markdown lines documenting every registered path primitive and its parameters."""
    out = [
        "## Path primitives",
        "",
        "`motion.path` (with `motion.kind: path`) is a list of primitives driven one after the",
        "other, each from rest to rest with a smooth speed profile (limited by",
        "`motion.cruise_speed` and `motion.max_accel`) and each starting where the previous one",
        "ended. An item is a mapping: `kind`, then the primitive's parameters. More kinds can be",
        "added from Python with `formationlab.reference.register_primitive`.",
        "",
        "```yaml",
        *PATH_EXAMPLE.rstrip().splitlines(),
        "```",
        "",
    ]
    for kind, cls in primitive_kinds().items():
        out += [f"### `{kind}` — {summary(cls).replace('``', '`')}", "",
                "| parameter | type | unit | default | accepted | meaning |",
                "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
        for p in primitive_parameters(cls):
            default = "required" if p.required else f"`{p.default!r}`"
            unit = p.unit or "—"
            meaning = p.meaning.replace("|", "/")
            out.append(
                f"| `{p.name}` | {_type_name(p.annotation)} | {unit} | {default} | "
                f"{_accepted(p)} | {meaning} |"
            )
        out.append("")
    return out


def scenario_reference() -> str:
    """Markdown reference of every scenario field: type, default, unit and meaning.

    Examples
    --------
    What ``scripts/make_scenario_docs.py`` writes to docs/scenarios.md:

    >>> text = scenario_reference()
    >>> text.splitlines()[0]
    '# Scenario files'
    >>> next(line for line in text.splitlines() if "`law.name`" in line)
    "| `law.name` | string | `'coupled'` | a registered law (docs/laws.md) |"
    """
    from formationlab.scenario import Scenario

    out = [
        "# Scenario files",
        "",
        "Generated by `python scripts/make_scenario_docs.py` from the schema in",
        "`formationlab/scenario.py`; `formationlab schema` prints the same schema as JSON Schema.",
        "Units are SI (m, s, rad, kg, N, N·m); robots are numbered from 1. Unknown keys are",
        'errors (with "did you mean"). `robots` also accepts the shorthand',
        "`{count: N, m: …, J: …, L: …, radius: …, overrides: {3: {m: 12}}}`.",
        "",
        "| field | type | default | meaning |",
        "| --- | --- | --- | --- |",
    ]
    _rows(Scenario, "", out, {"Scenario"})
    out += ["", *primitive_reference()]
    out += ["## Law gains", ""]
    out += ["Gains go next to `name` in the `law` section; a scalar `s` stands for `s·I`.", ""]
    for name, law in LAWS.items():
        out += [f"### `{name}` ({law.equation}) — {law.description}", "",
                "| gain | default | kind | meaning |", "| --- | --- | --- | --- |"]  # fmt: skip
        for g in law.gains:
            kind = ("2×2 or scalar, " if g.matrix else "scalar, ") + g.require
            kind += "" if g.tunable else ", not tuned by default"
            out.append(f"| `law.{g.name}` | `{g.default!r}` | {kind} | {g.doc} |")
        out.append("")
    out += _model_reference()
    return "\n".join(out).rstrip() + "\n"


def _model_reference() -> list[str]:
    """Every registered robot model's own parameters (the ``model`` section)."""
    from formationlab.models import MODELS

    out = ["## Robot models", "",
           "The `model` section names the robot dynamics (docs/models.md) and takes the "
           "model's own parameters next to `name`; `robots` and `limits` apply to every model.",
           ""]  # fmt: skip
    for name, model in MODELS.items():
        out += [f"### `{name}` — {model.description}", "",
                f"State ({', '.join(model.state_columns)}), inputs {', '.join(model.inputs)}.",
                ""]  # fmt: skip
        fields = model.params.model_fields
        if not fields:
            out += ["No parameters of its own.", ""]
            continue
        out += ["| parameter | type | default | meaning |", "| --- | --- | --- | --- |"]
        for key, info in fields.items():
            out.append(
                f"| `model.{key}` | {_type_name(info.annotation)} | {_default(info)} | "
                f"{(info.description or '').replace('|', chr(92) + '|')} |"
            )
        out.append("")
    return out

"""The typed schema of ``motion.path``: one pydantic model per registered path primitive.

``Motion.path`` of :mod:`formationlab.scenario` is a ``list[PathItem]``.

Why not a static discriminated union
------------------------------------
:data:`~formationlab.reference.base.PRIMITIVES` is dynamic: :func:`register_primitive` may run
after :mod:`formationlab.scenario` was imported, while a pydantic model's validator is fixed
when its class is built. A union built at import would miss those primitives, and pydantic's
messages (``"a number > 0"``) would replace the primitives' own (``"a finite distance > 0 m
(a zero-length path cannot be traversed; use Wait to stay in place)"``). So the two halves of a
schema are made on demand, from the registry as it is at that moment:

* **validation**: a path item is a mapping (as before); :func:`path_errors` then builds every
  item with :func:`~formationlab.reference.base.make_primitive` — the registry lookup (unknown
  kinds get did-you-mean) and the primitive's own checks — so messages and field paths are the
  primitives' (``motion.path[2].distance: got 0, expected …``). ``Motion`` reports all of them;
* **JSON schema**: ``PathItem`` generates, each time a JSON schema is asked for, the
  discriminated union on ``kind`` of :func:`primitive_model` of every registered class (each
  model's fields carry the declared units, defaults, meanings and bounds), so
  ``formationlab schema`` and the generated docs list every primitive.

The models only describe: validation stays with the primitives, and a test checks that the
declared bounds agree with what the primitives accept.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Union

from pydantic import Field, GetCoreSchemaHandler, GetJsonSchemaHandler, TypeAdapter, create_model
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema

from formationlab._schema import Strict
from formationlab.errors import ConfigError
from formationlab.reference.base import (
    Parameter,
    Primitive,
    make_primitive,
    primitive_kinds,
    primitive_parameters,
)

__all__ = ["PathItem", "describe", "path_errors", "path_union", "primitive_model"]


def describe(p: Parameter) -> str:
    """The one-line description of a parameter: its meaning and unit, ``"… [m]"``.

    Examples
    --------
    >>> describe(primitive_parameters("forward")[0])
    'length of the straight [m]'
    """
    return f"{p.meaning} [{p.unit}]" if p.unit else p.meaning


def summary(cls: type[Primitive]) -> str:
    """The first line of a primitive class's docstring."""
    return (cls.__doc__ or cls.kind).strip().splitlines()[0]


def primitive_model(kind: str | type[Primitive]) -> type[Strict]:
    """A strict pydantic model of one primitive's parameters (for schemas and documentation).

    Parameters
    ----------
    kind : str or type
        A registered kind or a primitive class.

    Returns
    -------
    type
        A model named like the class, with a ``kind`` literal and one field per declared
        parameter (description ``"meaning [unit]"``, default, bounds).

    Examples
    --------
    >>> model = primitive_model("turn_left")
    >>> model.model_validate({"kind": "turn_left", "radius": 2}).angle_deg
    90.0
    >>> model.model_json_schema()["properties"]["angle_deg"]["description"]
    'turning angle [°]'
    """
    cls = primitive_kinds().get(kind) if isinstance(kind, str) else kind
    return _model(cls)


@functools.cache
def _model(cls: type[Primitive]) -> type[Strict]:
    definitions: dict[str, Any] = {
        "kind": (Literal[cls.kind], Field(description="the primitive")),
    }
    for p in primitive_parameters(cls):
        kind = Annotated[p.annotation, Field(**p.bounds)]  # type: ignore[call-overload]
        default = ... if p.required else p.default
        definitions[p.name] = (kind, Field(default, description=describe(p)))
    return create_model(cls.__name__, __base__=Strict, __doc__=summary(cls), **definitions)


def path_union() -> Any:
    """The discriminated union (on ``kind``) of the models of every registered primitive.

    Built anew on every call from the registry as it is then.

    Examples
    --------
    >>> from pydantic import TypeAdapter
    >>> TypeAdapter(path_union()).validate_python({"kind": "wait", "duration": 2})
    Wait(kind='wait', duration=2.0)
    """
    models = tuple(primitive_model(cls) for _, cls in primitive_kinds().items())
    if len(models) == 1:
        return models[0]
    return Annotated[Union[models], Field(discriminator="kind")]  # noqa: UP007


def path_errors(items: Sequence[Any], field: str) -> list[ConfigError]:
    """The problems of every item of a path, built as :class:`PathMotion` builds them.

    Checks what does not depend on the start pose (kinds, parameter names, values); whether
    :class:`~formationlab.reference.Waypoints` corners fit is checked when the motion is built.

    Parameters
    ----------
    items : sequence
        The path primitives (mappings with a ``kind``, or primitives).
    field : str
        Path of the list in error messages; item ``k`` is ``field[k]`` (from 1).

    Returns
    -------
    list of ConfigError
        Empty if every item is valid; at most one per item.

    Examples
    --------
    >>> path = [{"kind": "forward", "distance": 2}, {"kind": "turn_lft", "radius": 1}]
    >>> [str(e) for e in path_errors(path, "motion.path")]  # doctest: +NORMALIZE_WHITESPACE
    ["motion.path[2].kind: got 'turn_lft', expected one of backward, forward, turn_left,
    turn_right, wait, waypoints (did you mean 'turn_left' or 'turn_right'?)"]
    """
    errors = []
    for k, item in enumerate(items):
        try:
            make_primitive(item, f"{field}[{k + 1}]")
        except ConfigError as error:
            errors.append(error)
    return errors


class _PathItemSchema:
    """Marks ``PathItem``: validated as a mapping, JSON schema made from the registry."""

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return handler(source)

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        union = TypeAdapter(path_union()).core_schema
        out = handler(union)
        out["description"] = "a path primitive: `kind` and its parameters"
        return out


#: One item of ``motion.path``: a mapping with a ``kind`` (see the module docstring).
PathItem = Annotated[dict[str, Any], _PathItemSchema()]

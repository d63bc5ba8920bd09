"""JSON Schema for the parts of a scenario whose keys come from registries.

The law's gains depend on ``law.name`` and the robot model's parameters on ``model.name``, and
both registries can grow after import; ``robots`` also takes a ``count`` shorthand that is
expanded before validation. Pydantic cannot see any of that from the annotations, so these
markers (``Annotated[..., marker]``) give the JSON Schema by hand-off to pydantic: validation
stays the scenario's own (with its messages), the schema is built from the registries each time
one is asked for (``formationlab schema``), as ``reference.schema.PathItem`` does for paths.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Field, GetCoreSchemaHandler, GetJsonSchemaHandler, TypeAdapter, create_model
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema

from formationlab._schema import Strict

__all__ = ["GainsSchema", "ModelParamsSchema", "TeamOrListSchema"]

_BOUNDS = {
    "pd": {"gt": 0},
    "positive": {"gt": 0},
    "psd": {"ge": 0},
    "nonnegative": {"ge": 0},
    "hurwitz": {"lt": 0},
}
_MATRIX_RULE = {
    "pd": "symmetric positive definite",
    "positive": "symmetric positive definite",
    "psd": "symmetric positive semidefinite",
    "nonnegative": "symmetric positive semidefinite",
    "hurwitz": "Hurwitz (eigenvalues with negative real parts)",
}
Matrix2 = Annotated[
    list[Annotated[list[float], Field(min_length=2, max_length=2)]],
    Field(min_length=2, max_length=2),
]


def _union(models: list[type]) -> Any:
    if len(models) == 1:
        return models[0]
    return Annotated[Union[tuple(models)], Field(discriminator="name")]  # noqa: UP007


def _name(name: str, default: str, description: str) -> tuple[Any, Any]:
    """The discriminating ``name``: optional (defaulted) only for the section's default."""
    if name == default:
        return (Literal[name], Field(name, description=description))
    return (Literal[name], Field(description=description))


def law_union(default: str) -> Any:
    """One model per registered law: ``name``, ``feedforward`` and its gains (with bounds)."""
    from formationlab.laws import LAWS

    models = []
    for name, law in LAWS.items():
        fields: dict[str, Any] = {
            "name": _name(name, default, f"{law.description} ({law.equation})"),
            "feedforward": (bool, Field(True, description="add ḧ^d, damp the error velocity")),
        }
        for g in law.gains:
            scalar = Annotated[float, Field(**_BOUNDS[g.require])]
            kind: Any = scalar | Matrix2 if g.matrix else scalar
            doc = g.doc + (f"; a 2×2 matrix must be {_MATRIX_RULE[g.require]}" if g.matrix else "")
            fields[g.name] = (kind, Field(g.default, description=doc))
        for d in law.derived:
            fields[d] = (Matrix2 | None, Field(None, description="derived; recomputed"))
        models.append(create_model(f"Law_{name}", __base__=Strict, **fields))
    return _union(models)


def model_union(default: str) -> Any:
    """One model per registered robot model: ``name`` and its parameters."""
    from formationlab.models import MODELS

    models = []
    for name, model in MODELS.items():
        fields: dict[str, Any] = {"name": _name(name, default, model.description)}
        for key, info in model.params.model_fields.items():
            fields[key] = (info.annotation, info)
        models.append(create_model(f"Model_{name}", __base__=Strict, **fields))
    return _union(models)


class _Marker:
    """Validate as the annotated type; give the JSON Schema of :meth:`schema_type`."""

    def schema_type(self) -> Any:  # pragma: no cover - overridden
        raise NotImplementedError

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return handler(source)

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        return handler(TypeAdapter(self.schema_type()).core_schema)


class GainsSchema(_Marker):
    """Marks the ``law`` section: its JSON Schema is the union of every registered law."""

    def __init__(self, default: str):
        self.default = default

    def schema_type(self) -> Any:
        return law_union(self.default)


class ModelParamsSchema(_Marker):
    """Marks the ``model`` section: the union of every registered robot model."""

    def __init__(self, default: str):
        self.default = default

    def schema_type(self) -> Any:
        return model_union(self.default)


class TeamOrListSchema(_Marker):
    """Marks ``robots``: a list of robots, or the ``count``/``overrides`` shorthand."""

    def __init__(self, robot: type, team: type):
        self.robot = robot
        self.team = team

    def schema_type(self) -> Any:
        return list[self.robot] | self.team  # type: ignore[name-defined]

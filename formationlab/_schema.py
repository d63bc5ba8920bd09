"""Shared building blocks of the scenario schema (strict pydantic models, SI-unit numbers).

Strict means what a scenario file says is what it gets: numbers must be numbers (``"2"`` and
``true`` are not numbers), booleans must be ``true``/``false`` (not ``"yes"`` or ``1``), whole
numbers must be whole, unknown keys are errors, and a validated section cannot be changed in
place (``with_overrides`` makes a new scenario).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["Finite", "NonNegFloat", "Point", "PosFloat", "Strict", "StrictBool", "StrictInt"]

PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False, strict=True)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False, strict=True)]
Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]
StrictInt = Annotated[int, Field(strict=True)]
StrictBool = Annotated[bool, Field(strict=True)]
Point = tuple[Finite, Finite]


class Strict(BaseModel):
    """Unknown keys are errors; defaults are validated too; instances are immutable."""

    model_config = ConfigDict(extra="forbid", validate_default=True, frozen=True)

    def __eq__(self, other: object) -> bool:
        # Fields and extras only: private caches (e.g. parsed gains, the compiled scenario) are
        # derived from them and must not make two equal documents differ.
        return (
            type(self) is type(other)
            and self.__dict__ == other.__dict__
            and self.__pydantic_extra__ == other.__pydantic_extra__  # type: ignore[attr-defined]
        )

    __hash__ = None  # type: ignore[assignment]  (sections hold lists: not hashable)

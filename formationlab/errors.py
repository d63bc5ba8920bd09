"""Exceptions of formationlab.

Every error caused by user input is a :class:`ConfigError` (a ``ValueError``) whose message
names the offending field, the value received and what was expected, on one line, so that the
command line can print it as is.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

__all__ = [
    "ConfigError",
    "DuplicateNameError",
    "FormationLabError",
    "UnknownNameError",
    "did_you_mean",
    "did_you_mean_hint",
]


class FormationLabError(Exception):
    """Base class of every exception raised on purpose by formationlab.

    Examples
    --------
    >>> import formationlab as fl
    >>> try:
    ...     fl.get_law("coupld")
    ... except FormationLabError as err:  # every error formationlab raises on purpose
    ...     print(type(err).__name__, isinstance(err, ValueError))
    UnknownNameError True
    """


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ConfigError(FormationLabError, ValueError):
    """A parameter has a value formationlab cannot use.

    Parameters
    ----------
    field : str
        Dotted path of the parameter, e.g. ``"law.kg"`` or ``"robots[2].m"``.
    value : object
        The value received.
    expected : str
        What would have been accepted, e.g. ``"a number > 0"``.
    hint : str, optional
        Extra advice appended to the message.

    Examples
    --------
    >>> str(ConfigError("robots[1].m", -1.0, "a mass > 0 kg"))
    'robots[1].m: got -1.0, expected a mass > 0 kg'
    """

    def __init__(self, field: str, value: Any, expected: str, hint: str | None = None):
        self.field = field
        self.value = value
        self.expected = expected
        self.hint = hint
        message = f"{field}: got {_short(value)}, expected {expected}"
        if hint:
            message += f" ({hint})"
        super().__init__(message)


def did_you_mean(name: str, choices: Iterable[str]) -> list[str]:
    """Return the known names closest to ``name``, best first (at most three).

    Examples
    --------
    >>> did_you_mean("wedgee", ["wedge", "line", "vee"])
    ['wedge']
    >>> did_you_mean("zzz", ["wedge", "line"])
    []
    """
    return difflib.get_close_matches(str(name), sorted(choices), n=3, cutoff=0.5)


def did_you_mean_hint(name: str, choices: Iterable[str]) -> str | None:
    """``"did you mean 'a' or 'b'?"`` for the closest known names, None if none is close.

    Examples
    --------
    >>> did_you_mean_hint("kgg", ["kg", "kf", "dg"])
    "did you mean 'kg'?"
    """
    close = did_you_mean(str(name), choices)
    return "did you mean " + " or ".join(repr(c) for c in close) + "?" if close else None


class UnknownNameError(ConfigError):
    """A name (law, shape, scenario, key, …) is not registered.

    Examples
    --------
    >>> print(UnknownNameError("law.name", "coupld", ["coupled", "saturated"]))
    law.name: got 'coupld', expected one of coupled, saturated (did you mean 'coupled'?)
    """

    def __init__(self, field: str, value: Any, choices: Iterable[str]):
        choices = sorted(choices)
        self.choices = choices
        super().__init__(
            field, value, "one of " + ", ".join(choices), did_you_mean_hint(value, choices)
        )


class DuplicateNameError(FormationLabError, ValueError):
    """A name is registered twice in the same registry.

    Examples
    --------
    >>> from formationlab.registry import Registry
    >>> shapes = Registry("shape")
    >>> _ = shapes.register("line", 1)
    >>> try:
    ...     shapes.register("line", 2)
    ... except DuplicateNameError as err:
    ...     print(err)
    shape 'line' is already registered
    """

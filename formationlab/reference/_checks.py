"""Validation helpers shared by the primitives and the motions (one-line ConfigErrors)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from formationlab.errors import ConfigError


def _real(value: Any, field: str, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(field, value, expected)
    return float(value)


def _positive(value: Any, field: str, what: str, unit: str, hint_zero: str | None = None) -> float:
    expected = f"a finite {what} > 0 {unit}"
    x = _real(value, field, expected)
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigError(field, value, expected, hint_zero if x == 0.0 else None)
    return x


def _finite(value: Any, field: str, what: str) -> float:
    expected = f"a finite {what}"
    x = _real(value, field, expected)
    if not math.isfinite(x):
        raise ConfigError(field, value, expected)
    return x


def _vector(value: Any, size: int, field: str, what: str) -> tuple[float, ...]:
    expected = f"{what} ({size} finite numbers)"
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ConfigError(field, value, expected)
    items = list(value)
    if len(items) != size:
        raise ConfigError(field, value, expected)
    out = []
    for item in items:
        if isinstance(item, bool) or not isinstance(item, numbers.Real):
            raise ConfigError(field, value, expected)
        if not math.isfinite(float(item)):
            raise ConfigError(field, value, expected)
        out.append(float(item))
    return tuple(out)


def _sibling(field: str, name: str) -> str:
    """The path of parameter ``name`` next to the primitive list called ``field``."""
    parent, dot, _ = field.rpartition(".")
    return f"{parent}{dot}{name}"


def _as_times(t: Any) -> np.ndarray:
    times = np.asarray(t, dtype=np.float64)
    if times.ndim == 0:
        times = times[None]
    if times.ndim != 1:
        raise ConfigError("t", f"array of shape {times.shape}", "a 1-D array of times")
    if np.isnan(times).any():
        raise ConfigError("t", "an array containing NaN", "times that are numbers (±inf is fine)")
    return times


def _wrap(angle: float) -> float:
    """Angle in (−π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))

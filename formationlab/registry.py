"""Registries keyed by name (laws, shapes, scenarios, …) with duplicate checks."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from formationlab.errors import DuplicateNameError, UnknownNameError

T = TypeVar("T")

__all__ = ["Registry"]


class Registry(Generic[T]):
    """A mapping from names to objects of one kind.

    Parameters
    ----------
    kind : str
        What the registry holds, used in error messages (``"law"``, ``"shape"``).
    field : str, optional
        The parameter path an unknown name is reported under (default ``kind``).

    Examples
    --------
    >>> shapes = Registry("shape")
    >>> shapes.register("line", 1)
    1
    >>> shapes.get("line")
    1
    >>> try:
    ...     shapes.get("lnie")
    ... except UnknownNameError as exc:
    ...     print(exc)
    shape: got 'lnie', expected one of line (did you mean 'line'?)
    """

    def __init__(self, kind: str, field: str | None = None):
        self.kind = kind
        self.field = field or kind
        self._items: dict[str, T] = {}

    def register(self, name: str, item: T) -> T:
        """Add ``item`` under ``name``; a name already taken raises DuplicateNameError."""
        if name in self._items:
            raise DuplicateNameError(f"{self.kind} {name!r} is already registered")
        self._items[name] = item
        return item

    def decorator(self, name: str) -> Callable[[T], T]:
        """Register the decorated object under ``name``."""

        def wrap(item: T) -> T:
            return self.register(name, item)

        return wrap

    def get(self, name: str, field: str | None = None) -> T:
        """Return the item called ``name``; an unknown name says which ones exist."""
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise UnknownNameError(field or self.field, name, self._items) from None

    def names(self) -> list[str]:
        """All registered names, in registration order."""
        return list(self._items)

    def items(self) -> list[tuple[str, T]]:
        return list(self._items.items())

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

"""Registries keyed by name (laws, shapes, scenarios, …) with duplicate checks.

Every :class:`Registry` ever created is tracked (weakly) by the class, so code that must put
all of them back as they were — the test suite does after every test — finds them without a
hand-written list: :meth:`Registry.instances`, :meth:`Registry.snapshot_all`.
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, ClassVar, Generic, TypeVar

from formationlab.errors import DuplicateNameError, UnknownNameError

T = TypeVar("T")

__all__ = ["Registry", "RegistrySnapshot"]


class RegistrySnapshot(Generic[T]):
    """The contents of one registry at one moment (see :meth:`Registry.snapshot`).

    Opaque: only :meth:`Registry.restore` of the same registry reads it.

    Examples
    --------
    >>> shapes = Registry("shape")
    >>> _ = shapes.register("line", 1)
    >>> token = shapes.snapshot()
    >>> token
    <RegistrySnapshot of shape: line>
    >>> _ = shapes.register("ring", 2)
    >>> shapes.restore(token)
    >>> shapes.names()
    ['line']
    """

    __slots__ = ("_items", "_owner")

    def __init__(self, owner: Registry[T], items: dict[str, T]):
        self._owner = owner
        self._items = dict(items)

    def __repr__(self) -> str:
        return f"<RegistrySnapshot of {self._owner.kind}: {', '.join(self._items) or 'empty'}>"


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

    A snapshot puts back exactly what was registered when it was taken:

    >>> token = shapes.snapshot()
    >>> shapes.register("ring", 2)
    2
    >>> shapes.unregister("line")
    1
    >>> shapes.names()
    ['ring']
    >>> shapes.restore(token)
    >>> shapes.names()
    ['line']
    >>> with shapes.temporarily():
    ...     _ = shapes.register("star", 3)
    ...     "star" in shapes
    True
    >>> "star" in shapes
    False
    """

    _instances: ClassVar[weakref.WeakSet[Registry[Any]]] = weakref.WeakSet()
    _created: ClassVar[Iterator[int]] = itertools.count()

    def __init__(self, kind: str, field: str | None = None):
        self.kind = kind
        self.field = field or kind
        self._items: dict[str, T] = {}
        self._serial = next(Registry._created)
        Registry._instances.add(self)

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

    def unregister(self, name: str, field: str | None = None) -> T:
        """Remove the item called ``name`` and return it.

        Parameters
        ----------
        name : str
            A registered name.
        field : str, optional
            The parameter path an unknown name is reported under (default ``self.field``).

        Returns
        -------
        object
            The item that was registered under ``name``.

        Raises
        ------
        UnknownNameError
            For a name that is not registered, exactly as :meth:`get` raises it.
        """
        item = self.get(name, field)
        del self._items[name]
        return item

    def snapshot(self) -> RegistrySnapshot[T]:
        """The current contents, for :meth:`restore` (later changes do not alter it)."""
        return RegistrySnapshot(self, self._items)

    def restore(self, token: RegistrySnapshot[T]) -> None:
        """Put back exactly the names and items of ``token``, in their registration order.

        Raises
        ------
        ValueError
            If ``token`` was taken from another registry.
        """
        if not isinstance(token, RegistrySnapshot) or token._owner is not self:
            raise ValueError(f"not a snapshot of this {self.kind} registry: {token!r}")
        self._items.clear()  # in place: code holding the mapping sees the restored one
        self._items.update(token._items)

    @contextmanager
    def temporarily(self) -> Iterator[Registry[T]]:
        """Context manager: whatever is registered or unregistered inside is undone on exit."""
        token = self.snapshot()
        try:
            yield self
        finally:
            self.restore(token)

    @classmethod
    def instances(cls) -> list[Registry[Any]]:
        """Every registry still alive (the package's and any created since), oldest first."""
        return sorted(cls._instances, key=lambda r: r._serial)

    @classmethod
    def snapshot_all(cls) -> list[RegistrySnapshot[Any]]:
        """A snapshot of every live registry; :meth:`restore_all` puts them all back."""
        return [registry.snapshot() for registry in cls.instances()]

    @staticmethod
    def restore_all(tokens: list[RegistrySnapshot[Any]]) -> None:
        """Restore every registry of a :meth:`snapshot_all` (registries created since are
        left as they are)."""
        for token in tokens:
            token._owner.restore(token)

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

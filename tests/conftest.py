"""Shared test set-up: every registry of the package is put back as it was after each test.

A test may register a law, a shape or anything else registrable; :func:`restore_registries`
undoes it, so no test can change the outcome of another depending on the order (or the xdist
worker) they run in. The registries are found generically: every :class:`Registry` is tracked
by the class (:meth:`Registry.instances`), and every module of formationlab is imported once
here so that a registry created at import time — wherever a new one is added — exists before
the first snapshot.
"""

from __future__ import annotations

import contextlib
import importlib
import pkgutil
from collections.abc import Iterator

import pytest

import formationlab
from formationlab.registry import Registry


def _import_every_module() -> None:
    for info in pkgutil.walk_packages(formationlab.__path__, "formationlab."):
        if info.name.rsplit(".", 1)[-1] == "__main__":
            continue  # runs the command line
        # a module that fails to import fails the tests that use it, with its own traceback
        with contextlib.suppress(Exception):
            importlib.import_module(info.name)


_import_every_module()


@pytest.fixture(autouse=True)
def restore_registries() -> Iterator[None]:
    """Snapshot every live registry before the test and restore each one after it."""
    saved = Registry.snapshot_all()
    yield
    Registry.restore_all(saved)


#: Doctests that take more than a few seconds (a decorator cannot reach them).
SLOW_DOCTESTS = {"formationlab.analysis.tune"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if isinstance(item, pytest.DoctestItem) and item.name in SLOW_DOCTESTS:
            item.add_marker(pytest.mark.slow)

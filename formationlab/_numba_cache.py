"""numba's on-disk cache, made to notice when a compiled function's dependencies change.

numba keys each cached function by its own source file only. A compiled function that calls,
inlines or reads a constant of another module keeps that module's code as it was when it was
compiled: after ``git pull`` (or an edit) changes ``laws/coupled.py`` and not ``lanes.py``, the
lanes' cached kernels would go on running the old law, silently. :func:`install` makes every
function of a package keyed by its own file *and* every file of the package its module
imports, directly or not; a changed dependency then means a recompile, as a changed file does.

Only numba's choice of the stamp is wrapped: where the cache lives (``NUMBA_CACHE_DIR``, the
``__pycache__`` beside the source, …) stays numba's, and functions outside the package are
left to numba's own locators.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from pathlib import Path
from typing import Any

__all__ = ["dependency_files", "install"]


def install(package: str, root: str | os.PathLike[str]) -> bool:
    """Key numba's cached functions of ``package`` (whose sources are under ``root``) by
    their module's file and the package files it depends on (:func:`dependency_files`).

    Call it before the package's first ``@njit(cache=True)`` runs. It returns False, and
    changes nothing, when this numba's cache has not the structure it was written for (the
    caches then work as numba's own do).

    Examples
    --------
    ``formationlab`` installs it for itself on import:

    >>> import formationlab
    >>> from numba.core.caching import CacheImpl
    >>> any(getattr(c, "package", None) == "formationlab" for c in CacheImpl._locator_classes)
    True
    """
    from numba.core import caching

    # CacheImpl was _CacheImpl in older numba
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    _CacheLocator = getattr(caching, "_CacheLocator", None)
    classes = getattr(impl, "_locator_classes", None)
    if _CacheLocator is None or not isinstance(classes, list):  # pragma: no cover
        return False  # another layout of numba's cache
    if any(getattr(c, "package", None) == package for c in classes):
        return True
    defaults = [c for c in classes if getattr(c, "package", None) is None]
    base = os.path.normcase(os.path.realpath(root)) + os.sep

    @functools.cache
    def depends(module: str) -> str:  # once per module and process: its functions share it
        return _digest(tuple(sorted(dependency_files(module, package, root))))

    class PackageLocator(_CacheLocator):  # numba asks it first; it answers for the package
        def __init__(self, inner: Any, module: str):
            self._inner = inner
            self._module = module

        def ensure_cache_path(self) -> None:
            self._inner.ensure_cache_path()

        def get_cache_path(self) -> str:
            return self._inner.get_cache_path()

        def get_disambiguator(self) -> str:
            return self._inner.get_disambiguator()

        def get_source_stamp(self) -> Any:
            return self._inner.get_source_stamp(), depends(self._module)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            where = os.path.normcase(os.path.realpath(py_file))
            if not where.startswith(base):
                return None
            for default in defaults:  # where numba would cache it
                inner = default.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner, py_func.__module__)
            return None

    PackageLocator.package = package  # type: ignore[attr-defined]
    classes.insert(0, PackageLocator)
    return True


def dependency_files(module: str, package: str, root: str | os.PathLike[str]) -> set[str]:
    """The source files under ``root`` of ``package``'s modules that ``module`` imports at its
    top level (``import package.x``, ``from package.x import …``), transitively; its own
    file excluded.

    Read from the sources, not from the modules' namespaces: a compiled function freezes the
    constants it reads (``from formationlab.layout import LOG_F``) into its code, and an
    integer does not say where it came from. Imports inside functions are not followed (a
    compiled function cannot import).

    Examples
    --------
    >>> from pathlib import Path
    >>> import formationlab
    >>> root = Path(formationlab.__file__).parent
    >>> files = dependency_files("formationlab.lanes", "formationlab", root)
    >>> sorted(Path(f).name for f in files if Path(f).name in ("coupled.py", "layout.py"))
    ['coupled.py', 'layout.py']
    """
    own = _module_file(module, package, root)
    seen: set[str] = set()
    todo = [own] if own else []
    while todo:
        path = todo.pop()
        for name in _top_imports(path):
            if not _inside(name, package):
                continue
            found = _module_file(name, package, root)
            if found and found not in seen and found != own:
                seen.add(found)
                todo.append(found)
    return seen


_IMPORT = re.compile(
    r"^(?:from[ \t]+([\w.]+)[ \t]+import[ \t]+(?:\(([^)]*)\)|([\w \t,]*))|import[ \t]+([\w.]+))",
    re.M,
)


@functools.cache  # once per process, as the compiled code in memory is
def _top_imports(path: str) -> tuple[str, ...]:
    """The modules a file imports at its top level (``from a import b`` gives ``a`` and
    ``a.b``: b may be a module)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ()
    names: list[str] = []
    for origin, grouped, listed, plain in _IMPORT.findall(text):
        if plain:
            names.append(plain)
            continue
        names.append(origin)
        for entry in (grouped or listed).split(","):
            words = entry.split()  # "name" or "name as alias"
            if words:
                names.append(f"{origin}.{words[0]}")
    return tuple(names)


def _module_file(name: str, package: str, root: str | os.PathLike[str]) -> str | None:
    """The source file of module ``name`` of ``package`` under ``root`` (None: not one)."""
    parts = name.split(".")[1:]
    if not parts:  # the package itself: its __init__ holds no compiled code
        return None
    base = Path(root).joinpath(*parts)
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return os.path.realpath(candidate)
    return None  # a name imported from a module, not a module


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _digest(files: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for path in files:
        h.update(path.encode())
        h.update(_file_hash(path))
    return h.hexdigest()


@functools.cache  # a file many modules import is read once
def _file_hash(path: str) -> bytes:
    return hashlib.sha256(Path(path).read_bytes()).digest()

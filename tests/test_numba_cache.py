"""The on-disk kernel cache notices changed dependencies (formationlab._numba_cache).

numba keys a cached function by its own file: a compiled function that inlines another
module's function, or freezes its constants, would go on running their old code after they
change. Each case runs a small package of its own in fresh processes, as a user's next
``python`` after ``git pull`` would.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import formationlab
from formationlab._numba_cache import dependency_files

ROOT = Path(formationlab.__file__).parent
SOURCE = str(ROOT / "_numba_cache.py")


def _package(tmp_path: Path, scale: str) -> Path:
    pkg = tmp_path / "cachepkg"
    pkg.mkdir(exist_ok=True)
    # the module alone, from its file: importing formationlab would compile its eager kernels
    # into this test's empty cache in every process
    (pkg / "__init__.py").write_text(
        textwrap.dedent(
            f"""
            import importlib.util
            from pathlib import Path

            spec = importlib.util.spec_from_file_location("_cache", {SOURCE!r})
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            module.install(__name__, Path(__file__).parent)
            """
        )
    )
    (pkg / "consts.py").write_text(f"SCALE = {scale}\n")
    (pkg / "inner.py").write_text(
        textwrap.dedent(
            """
            import numba as nb

            from cachepkg.consts import SCALE


            @nb.njit(cache=True)
            def f(x):
                return x * SCALE
            """
        )
    )
    (pkg / "outer.py").write_text(
        textwrap.dedent(
            """
            import numba as nb

            from cachepkg.inner import f


            @nb.njit(cache=True)
            def g(x):
                return f(x) + 1.0
            """
        )
    )
    return pkg


def _run(tmp_path: Path) -> tuple[float, int]:
    """g(1.0) in a new process, and how many of g's signatures it took from the cache."""
    code = "import cachepkg.outer as o; v = o.g(1.0); print(v, sum(o.g.stats.cache_hits.values()))"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    value, hits = out.stdout.split()
    return float(value), int(hits)


def test_a_changed_constant_of_an_imported_module_recompiles_its_users(tmp_path):
    _package(tmp_path, "2.0")
    assert _run(tmp_path) == (3.0, 0)  # compiled, and cached
    assert _run(tmp_path) == (3.0, 1)  # the same sources: taken from the cache
    consts = tmp_path / "cachepkg" / "consts.py"
    consts.write_text("SCALE = 5.0\n")  # neither inner.py nor outer.py changes
    os.utime(consts, (1e9, 1e9))  # a different mtime, whatever the clock's resolution
    assert _run(tmp_path) == (6.0, 0)  # numba alone would answer 3.0, from the cache
    assert _run(tmp_path) == (6.0, 1)


def test_a_changed_function_of_an_imported_module_recompiles_its_callers(tmp_path):
    pkg = _package(tmp_path, "2.0")
    assert _run(tmp_path)[0] == 3.0
    inner = pkg / "inner.py"
    inner.write_text(inner.read_text().replace("x * SCALE", "x * SCALE * 10.0"))
    assert _run(tmp_path) == (21.0, 0)


@pytest.mark.parametrize(
    ("module", "needs"),
    [
        ("formationlab.lanes", {"engine.py", "layout.py", "coupled.py", "unicycle.py"}),
        ("formationlab.solo", {"lanes.py", "engine.py", "layout.py", "coupled.py", "unicycle.py"}),
        ("formationlab.summaries", {"metrics.py", "world.py", "layout.py", "engine.py"}),
        ("formationlab.metrics", {"layout.py"}),
    ],
)
def test_the_kernels_depend_on_what_they_inline(module, needs):
    names = {Path(f).name for f in dependency_files(module, "formationlab", ROOT)}
    assert needs <= names
    assert f"{module.rsplit('.', 1)[1]}.py" not in names  # its own file is numba's stamp
    assert "app.py" not in names  # the dashboard's shell is no kernel's dependency

"""The documentation site (mkdocs.yml, docs/, docs/api/) builds cleanly and covers the API.

- ``mkdocs build --strict`` succeeds with no warning (as ``make docs`` and CI run it);
- every page of the nav exists, and every public module has its API page;
- every public function and class (a name in a public module's ``__all__``, defined there)
  has a numpydoc docstring with an Examples section, and that example is a collected doctest.

A module is public when no part of its dotted name starts with ``_``. Its public names are its
``__all__``; a module without one exports every name without a leading underscore that it
defines. The commands of the typer app in :mod:`formationlab.cli` are not API: their
docstrings are the ``--help`` text (an example would print there), and docs/cli.md is
generated from them.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import griffe
import pytest
import yaml

import formationlab

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
API = DOCS / "api"


def public_modules() -> list[str]:
    names = ["formationlab"]
    names += [m.name for m in pkgutil.walk_packages(formationlab.__path__, "formationlab.")]
    return sorted(n for n in names if not any(part.startswith("_") for part in n.split(".")))


def _cli_commands() -> set[str]:
    from formationlab.cli import app

    return {f"formationlab.cli.{c.callback.__name__}" for c in app.registered_commands}


def public_objects() -> dict[str, object]:
    """Every public function and class, by qualified name (numba dispatchers included)."""
    commands = _cli_commands()
    out: dict[str, object] = {}
    for module_name in public_modules():
        module = importlib.import_module(module_name)
        names = getattr(module, "__all__", None)
        if names is None:
            names = [n for n in vars(module) if not n.startswith("_")]
        for name in names:
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isroutine(obj)):
                continue
            if getattr(obj, "__module__", None) != module_name:
                continue  # a re-export: checked where it is defined
            # under its own name (``clothoid_corner = smooth_corner`` is ``smooth_corner``)
            qualified = f"{module_name}.{getattr(obj, '__name__', name)}"
            if qualified not in commands:
                out[qualified] = obj
    return out


def example_problem(obj: object) -> str | None:
    """Why ``obj``'s docstring is not a numpydoc docstring with an example (None: it is)."""
    doc = inspect.getdoc(obj)
    if not doc:
        return "no docstring"
    sections = griffe.Docstring(doc, parser="numpy").parse(warnings=False)
    examples = [s for s in sections if s.kind is griffe.DocstringSectionKind.examples]
    if not examples:
        return "no Examples section"
    if not any(
        kind is griffe.DocstringSectionKind.examples for s in examples for kind, _ in s.value
    ):
        return "an Examples section without a >>> example"
    return None


def test_every_public_function_and_class_has_a_numpydoc_example():
    objects = public_objects()
    assert len(objects) > 250  # the walk found the package
    missing = {}
    for name, obj in objects.items():
        problem = example_problem(obj)
        if problem is not None:
            missing[name] = problem
    assert not missing, "add an Examples section (numpydoc, >>>) to:\n" + "\n".join(
        f"  {name}: {why}" for name, why in sorted(missing.items())
    )


def test_every_example_is_a_collected_doctest():
    """``pytest --doctest-modules`` finds each example (numba dispatchers included)."""
    finder = doctest.DocTestFinder()
    found: set[str] = set()
    for module_name in public_modules():
        module = importlib.import_module(module_name)
        found |= {test.name for test in finder.find(module) if test.examples}
    with_example = [n for n, obj in public_objects().items() if example_problem(obj) is None]
    lost = sorted(n for n in with_example if n not in found)
    assert not lost, f"examples that doctest does not collect: {lost}"
    # and pytest collects the doctests of the package (pyproject's pytest options)
    options = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    pytest_options = options["tool"]["pytest"]["ini_options"]
    assert "--doctest-modules" in pytest_options["addopts"]
    assert "formationlab" in pytest_options["testpaths"]


def _nav_pages(nav: object) -> list[str]:
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, list):
        return [page for item in nav for page in _nav_pages(item)]
    if isinstance(nav, dict):
        return [page for value in nav.values() for page in _nav_pages(value)]
    raise TypeError(nav)


def _config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def test_every_nav_page_exists_and_every_page_is_in_the_nav():
    pages = _nav_pages(_config()["nav"])
    assert len(pages) == len(set(pages)), "a page is listed twice in the nav"
    missing = sorted(p for p in pages if not (DOCS / p).is_file())
    assert not missing, f"pages in mkdocs.yml's nav but not in docs/: {missing}"
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert not sorted(on_disk - set(pages)), "pages in docs/ missing from mkdocs.yml's nav"


def test_every_public_module_has_an_api_page():
    pages = {p.stem for p in API.glob("formationlab*.md")}
    modules = set(public_modules())
    assert not sorted(modules - pages), "create docs/api/<module>.md (`::: <module>`) for these"
    assert not sorted(pages - modules), "API pages of modules that do not exist"
    nav = set(_nav_pages(_config()["nav"]))
    assert not sorted(f"api/{m}.md" for m in modules if f"api/{m}.md" not in nav)
    for module in modules:
        text = (API / f"{module}.md").read_text(encoding="utf-8")
        assert text.startswith(f"::: {module}\n"), module


def test_package_pages_link_every_export():
    """A page rendered with ``members: false`` lists (links) each name its package exports."""
    for page in sorted(API.glob("formationlab*.md")):
        text = page.read_text(encoding="utf-8")
        if "members: false" not in text or page.stem == "formationlab.cli":
            continue
        module = importlib.import_module(page.stem)
        unlinked = [n for n in module.__all__ if f"[`{n}`][" not in text]
        assert not unlinked, f"{page.name} does not link {unlinked}"


@pytest.mark.slow
def test_site_builds_strict_without_warnings(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "MPLBACKEND": "Agg"}
    start = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", "mkdocs.yml", "-d", tmp_path],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    log = run.stdout + run.stderr
    warnings = [line for line in log.splitlines() if "WARNING" in line or "ERROR" in line]
    assert run.returncode == 0 and not warnings, log
    assert time.perf_counter() - start < 300
    for page in ("index.html", "api/formationlab.simulation/index.html", "cli/index.html"):
        assert (tmp_path / page).is_file(), page
    cli = (tmp_path / "cli" / "index.html").read_text(encoding="utf-8")
    assert "formationlab run" in cli and "cli-reference" not in cli  # the marker was replaced


def test_the_landing_page_python_example_runs(tmp_path, monkeypatch, capsys):
    text = (DOCS / "index.md").read_text(encoding="utf-8")
    code = re.search(r"The same from Python:\n\n```python\n(.*?)```", text, flags=re.S).group(1)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/index.md", "exec"), {})
    assert capsys.readouterr().out.splitlines()[0] == "True False"  # as the page says
    assert (tmp_path / "runs" / "line-saturated" / "trajectory.parquet").is_file()

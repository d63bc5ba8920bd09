"""Built-in scenarios shipped inside the package (``formationlab/scenarios/*.yaml``)."""

from __future__ import annotations

from importlib import resources

import yaml

from formationlab.errors import UnknownNameError
from formationlab.scenario import Scenario, parse_scenario

__all__ = ["get_scenario", "scenario_data", "scenario_names"]


def _files() -> dict[str, resources.abc.Traversable]:
    folder = resources.files("formationlab") / "scenarios"
    return {
        entry.name.removesuffix(".yaml"): entry
        for entry in sorted(folder.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".yaml")
    }


def scenario_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return list(_files())


def scenario_data(name: str) -> dict:
    """The built-in scenario ``name`` as plain data."""
    files = _files()
    if name not in files:
        raise UnknownNameError("scenario", name, files)
    return yaml.safe_load(files[name].read_text(encoding="utf-8"))


def get_scenario(name: str) -> Scenario:
    """The built-in scenario ``name``, validated.

    Examples
    --------
    >>> get_scenario("line-forward").formation.shape
    'line'
    """
    return parse_scenario(scenario_data(name), source=f"built-in scenario {name!r}")

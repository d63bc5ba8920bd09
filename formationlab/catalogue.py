"""Built-in scenarios shipped inside the package (``formationlab/scenarios/*.yaml``).

A built-in scenario is a YAML file; its name is the file name without ``.yaml``. Every file
has a one-line ``description``. Most are generated from the builders of
:mod:`formationlab.paper` by ``scripts/make_catalogue.py`` (a test keeps them equal):

- ``door-crossing[-passivity|-saturated]`` — paper Fig. 5, one per law;
- ``obstacle-avoidance[-passivity|-saturated]`` — paper Fig. 6, one per law;
- ``<shape>-<behaviour>`` for the shapes line, column, diamond, wedge and the behaviours
  forward, backward, turn-left, turn-right (coupled law; ``line-forward`` is hand-written);
- ``large-team`` — 200 robots in a line;
- ``latency-oscillation`` — latency just below the delay bound: a ringing, slowly decaying
  team (see :func:`formationlab.paper.latency_oscillation`).

Examples
--------
>>> "door-crossing" in scenario_names(), len(scenario_names()) >= 24
(True, True)
>>> scenario_descriptions()["line-forward"][:28]
'Five robots in a line, coupl'
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml

from formationlab.errors import UnknownNameError
from formationlab.scenario import Scenario, parse_scenario

__all__ = ["get_scenario", "scenario_data", "scenario_descriptions", "scenario_names"]


def _files() -> dict[str, resources.abc.Traversable]:
    folder = resources.files("formationlab") / "scenarios"
    found = {
        entry.name.removesuffix(".yaml"): entry
        for entry in folder.iterdir()
        if entry.name.endswith(".yaml")
    }
    return dict(sorted(found.items()))  # by name: "door-crossing" before "door-crossing-…"


def scenario_names() -> list[str]:
    """Names of the built-in scenarios, sorted.

    Examples
    --------
    >>> names = scenario_names()
    >>> len(names), names[:2], "door-crossing" in names
    (25, ['column-backward', 'column-forward'], True)
    """
    return list(_files())


def scenario_data(name: str) -> dict[str, Any]:
    """The built-in scenario ``name`` as plain data (a fresh copy on every call).

    Raises
    ------
    UnknownNameError
        For a name that is not built in (field ``scenario``, with "did you mean").

    Examples
    --------
    >>> data = scenario_data("line-forward")
    >>> data["formation"], data["robots"]["count"]
    ({'shape': 'line', 'spacing': 2.0}, 5)
    >>> from formationlab.errors import UnknownNameError
    >>> try:
    ...     scenario_data("line-forwrd")
    ... except UnknownNameError as err:
    ...     print(err.hint)
    did you mean 'line-forward' or 'column-forward' or 'diamond-forward'?
    """
    files = _files()
    if name not in files:
        raise UnknownNameError("scenario", name, files)
    return yaml.safe_load(files[name].read_text(encoding="utf-8"))


def scenario_descriptions() -> dict[str, str]:
    """``{name: description}`` of every built-in scenario, sorted by name (nothing validated).

    Examples
    --------
    >>> scenario_descriptions()["line-forward"]
    "Five robots in a line, coupled law, move forward 24 m (the paper's line-formation run)"
    """
    return {name: str(scenario_data(name).get("description", "")) for name in scenario_names()}


def get_scenario(name: str) -> Scenario:
    """The built-in scenario ``name``, validated.

    Examples
    --------
    >>> get_scenario("line-forward").formation.shape
    'line'
    >>> try:
    ...     get_scenario("door-crosing")
    ... except UnknownNameError as exc:
    ...     print(exc.field, exc.hint)
    scenario did you mean 'door-crossing' or 'door-crossing-saturated' or 'door-crossing-passivity'?
    """
    return parse_scenario(scenario_data(name), source=f"built-in scenario {name!r}")

"""formationlab: decentralized formation control of multi-robot teams.

Examples
--------
>>> import formationlab as fl
>>> res = fl.simulate({"robots": {"count": 4}, "initial": {"offset": [0.2, 0.1]},
...                    "integration": {"duration": 12.0}})
>>> res.metrics()["team"]["final_error_m"] < 1e-3
True
"""

from pathlib import Path as _Path

from formationlab import _numba_cache

# before the first compiled function: its cache must be keyed by what it depends on
_numba_cache.install(__name__, _Path(__file__).parent)

from formationlab.catalogue import get_scenario, scenario_names
from formationlab.compiled import CompiledScenario, compile_scenario
from formationlab.errors import ConfigError, FormationLabError, UnknownNameError
from formationlab.laws import LAWS, get_law, law_names, register_law
from formationlab.models import MODELS, get_model, model_names, register_model
from formationlab.result import BatchResult, SimulationResult
from formationlab.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from formationlab.simulation import simulate, simulate_batch

__all__ = [
    "LAWS",
    "MODELS",
    "BatchResult",
    "CompiledScenario",
    "ConfigError",
    "FormationLabError",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "UnknownNameError",
    "compile_scenario",
    "get_law",
    "get_model",
    "get_scenario",
    "law_names",
    "load_scenario",
    "model_names",
    "parse_scenario",
    "register_law",
    "register_model",
    "scenario_names",
    "simulate",
    "simulate_batch",
]

__version__ = "0.1.0"

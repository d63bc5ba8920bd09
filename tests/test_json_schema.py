"""`formationlab schema` describes every documented form: each built-in scenario file and each
resolved scenario validates against it, and it rejects what the scenario parser rejects in
the registries' parts (unknown gains, a gain of the wrong sign, an unknown robot model)."""

from __future__ import annotations

import json

import jsonschema
import pytest
from typer.testing import CliRunner

import formationlab as fl
from formationlab.catalogue import scenario_data, scenario_names
from formationlab.cli import app


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    result = CliRunner().invoke(app, ["schema"])
    assert result.exit_code == 0, result.output
    schema = json.loads(result.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(validator, data) -> list[str]:
    return [e.message for e in validator.iter_errors(data)]


@pytest.mark.parametrize("name", scenario_names())
def test_every_built_in_scenario_file_and_its_resolved_form_validate(validator, name):
    data = scenario_data(name)  # the file as it is shipped
    assert _errors(validator, data) == []
    assert _errors(validator, fl.get_scenario(name).resolved()) == []


@pytest.mark.parametrize(
    "data",
    [
        {},
        {"robots": {"count": 3, "overrides": {2: {"m": 4.0}}}},
        {"robots": [{"m": 2.0}, {}, {"L": -0.3}]},
        {"law": {"kg": 2.0}},
        {"law": {"name": "passivity", "A": [[-5, 1], [0, -4]], "Q": 50}},
        {"law": {"name": "saturated", "k": 2.0}},
        {"model": {"name": "diff_drive", "wheel_radius": 0.1}},
        {"motion": {"kind": "path", "path": [{"kind": "forward", "distance": 5}]}},
    ],
)
def test_documented_forms_validate(validator, data):
    assert _errors(validator, data) == []
    fl.parse_scenario(data)  # and the parser agrees


@pytest.mark.parametrize(
    "data",
    [
        {"law": {"kgg": 2.0}},
        {"law": {"kg": -1.0}},
        {"law": {"name": "saturated", "dg": 1.0}},
        {"law": {"kg": "2"}},
        {"model": {"name": "tank"}},
        {"robots": {"count": 1}},
        {"motion": {"kind": "path", "path": [{"kind": "forward", "distance": 5, "x": 1}]}},
    ],
)
def test_what_the_parser_rejects_the_schema_rejects(validator, data):
    assert _errors(validator, data)
    with pytest.raises(fl.ConfigError):
        fl.parse_scenario(data)

"""Bad scenarios fail with the project's own exceptions, whose messages name the field, the
value received and what was expected; and the resolved scenario is a faithful round trip with
the fixed keys other tools read (docs/scenarios.md).
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from formationlab.errors import ConfigError, UnknownNameError
from formationlab.laws.passivity import solve_p
from formationlab.scenario import ScenarioError, load_scenario, parse_scenario
from formationlab.simulation import simulate


def scenario_error(data) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    exc = info.value
    assert exc.errors and all(str(e).count(": got ") == 1 for e in exc.errors)
    return exc


def assert_message(exc: Exception, *needles: str) -> None:
    text = str(exc)
    for needle in needles:
        assert needle in text, f"{needle!r} not in {text!r}"


# (data, field: got value, expected …) — every message is "<field>: got <value>, expected <…>"
BAD = {
    "mass zero": ({"robots": [{"m": 0.0}, {}]}, "robots[1].m: got 0.0", "> 0"),
    "mass negative": ({"robots": [{}, {"m": -2.5}]}, "robots[2].m: got -2.5", "> 0"),
    "inertia zero": ({"robots": [{"J": 0}, {}]}, "robots[1].J: got 0", "> 0"),
    "inertia negative": ({"robots": [{}, {}, {"J": -1.0}]}, "robots[3].J: got -1.0", "> 0"),
    "hand distance zero": ({"robots": [{}, {"L": 0}]}, "robots[2].L: got 0", "L ≠ 0"),
    "team hand distance zero": ({"robots": {"count": 3, "L": 0.0}}, "robots[1].L: got 0.0",
                                "L ≠ 0"),
    "radius zero": ({"robots": [{"radius": 0}, {}]}, "robots[1].radius: got 0", "> 0"),
    "kg negative": ({"law": {"kg": -1.0}}, "law.kg: got -1.0", "a gain > 0"),
    "kg matrix indefinite": ({"law": {"kg": [[1, 0], [0, -1]]}}, "law.kg: got [[1, 0], [0, -1]]",
                             "positive definite"),
    "kf negative": ({"law": {"kf": -0.1}}, "law.kf: got -0.1", "a gain ≥ 0"),
    "passivity d negative": ({"law": {"name": "passivity", "d": -0.5}}, "law.d: got -0.5",
                             "≥ 0"),
    "passivity A unstable": ({"law": {"name": "passivity", "A": [[1, 0], [0, -1]]}},
                             "law.A: got [[1, 0], [0, -1]]", "Hurwitz"),
    "passivity Q indefinite": ({"law": {"name": "passivity", "Q": [[1, 0], [0, -1]]}},
                               "law.Q: got [[1, 0], [0, -1]]", "positive definite"),
    "saturated k negative": ({"law": {"name": "saturated", "k": -2}}, "law.k: got -2", "> 0"),
    "gain bool": ({"law": {"dg": True}}, "law.dg: got True", "a number"),
    "period not a multiple": ({"integration": {"dt": 0.001, "control_period": 0.0015}},
                              "integration.control_period: got 0.0015",
                              "whole multiple of dt = 0.001"),
    "period below dt": ({"integration": {"dt": 0.01, "control_period": 0.004}},
                        "integration.control_period: got 0.004", "whole multiple of dt = 0.01"),
    "dt negative": ({"integration": {"dt": -0.001}}, "integration.dt: got -0.001", "> 0"),
    "log_every zero": ({"integration": {"log_every": 0}}, "integration.log_every: got 0", "≥ 1"),
    "own latency negative": ({"comms": {"latency_own": -0.1}}, "comms.latency_own: got -0.1",
                             "≥ 0"),
    "neighbour latency negative": ({"comms": {"latency_neighbour": -1e-3}},
                                   "comms.latency_neighbour: got -0.001", "≥ 0"),
    "loss one": ({"comms": {"loss": 1.0}}, "comms.loss: got 1.0", "< 1"),
    "loss negative": ({"comms": {"loss": -0.1}}, "comms.loss: got -0.1", "≥ 0"),
    "order unknown": ({"comms": {"order": "random"}}, "comms.order: got 'random'",
                      "'synchronous' or 'sequential'"),
    "one robot": ({"robots": [{}]}, "robots: got", "at least 2 robots"),
    "seed negative": ({"seed": -1}, "seed: got -1", "≥ 0"),
    "states count": ({"robots": {"count": 3}, "initial": {"states": [[0, 0, 0, 0, 0]]}},
                     "initial.states: got", "3 states, one per robot"),
    "custom without offsets": ({"formation": {"shape": "custom"}}, "formation.offsets: got None",
                               "(5, 2)"),
}  # fmt: skip


@pytest.mark.parametrize(("data", "field_value", "expected"), BAD.values(), ids=BAD.keys())
def test_bad_value_is_reported_with_field_value_and_expectation(data, field_value, expected):
    exc = scenario_error(data)
    assert_message(exc, field_value, "expected", expected)
    assert str(exc).startswith(field_value.split(": got")[0] + ": got ")


UNKNOWN = {
    "law name": ({"law": {"name": "coupld"}}, "law.name: got 'coupld'", "'coupled'"),
    "law name 2": ({"law": {"name": "pasivity"}}, "law.name: got 'pasivity'", "'passivity'"),
    "top-level key": ({"robts": [{}, {}]}, "robts: got 'robts'", "'robots'"),
    "integration key": ({"integration": {"dtt": 0.1}}, "integration.dtt: got 'dtt'", "'dt'"),
    "comms key": ({"comms": {"latncy_own": 0.1}}, "comms.latncy_own", "'latency_own'"),
    "robot key": ({"robots": [{"radus": 0.2}, {}]}, "robots[1].radus: got 'radus'", "'radius'"),
    "gain name": ({"law": {"kgg": 1.0}}, "law.kgg: got 'kgg'", "'kg'"),
    "passivity gain name": ({"law": {"name": "passivity", "dg": 1.0}}, "law.dg: got 'dg'",
                            "'d'"),
    "formation key": ({"formation": {"spcing": 2.0}}, "formation.spcing", "'spacing'"),
    "noise key": ({"noise": {"positon": 0.1}}, "noise.positon", "'position'"),
    "metrics key": ({"metrics": {"divergence_treshold": 5.0}}, "metrics.divergence_treshold",
                    "'divergence_threshold'"),
    "shape": ({"formation": {"shape": "wegde"}}, "formation.shape: got 'wegde'", "'wedge'"),
}  # fmt: skip


@pytest.mark.parametrize(("data", "field_value", "suggestion"), UNKNOWN.values(),
                         ids=UNKNOWN.keys())  # fmt: skip
def test_unknown_name_suggests_the_closest(data, field_value, suggestion):
    exc = scenario_error(data)
    assert_message(exc, field_value, "expected", "did you mean", suggestion)


def test_unknown_law_lists_the_registered_ones():
    exc = scenario_error({"law": {"name": "pid"}})
    assert isinstance(exc.errors[0], UnknownNameError)
    assert_message(exc, "law.name: got 'pid'", "coupled", "passivity", "saturated")


YAML_NONFINITE = {
    "gain nan": ("law:\n  dg: .nan\n", "law.dg: got nan"),
    "gain inf": ("law:\n  kf: .inf\n", "law.kf: got inf"),
    "gain matrix nan": ("law:\n  name: passivity\n  A: [[.nan, 0], [0, -1]]\n",
                        "law.A: got [[nan, 0], [0, -1]]"),
    "mass inf": ("robots:\n  - {m: .inf}\n  - {}\n", "robots[1].m: got inf"),
    "hand distance nan": ("robots:\n  - {}\n  - {L: .nan}\n", "robots[2].L: got nan"),
    "duration inf": ("integration:\n  duration: .inf\n", "integration.duration: got inf"),
    "dt nan": ("integration:\n  dt: .nan\n", "integration.dt: got nan"),
    "latency nan": ("comms:\n  latency_own: .nan\n", "comms.latency_own: got nan"),
    "start nan": ("motion:\n  start: [.nan, 0, 0]\n", "motion.start[1]: got nan"),
    "offset -inf": ("initial:\n  offset: [0, -.inf]\n", "initial.offset[2]: got -inf"),
    "noise nan": ("noise:\n  heading: .nan\n", "noise.heading: got nan"),
    "limit inf": ("limits:\n  force: .inf\n", "limits.force: got inf"),
    "loss nan": ("comms:\n  loss: .nan\n", "comms.loss: got nan"),
}  # fmt: skip


@pytest.mark.parametrize(("text", "field_value"), YAML_NONFINITE.values(),
                         ids=YAML_NONFINITE.keys())  # fmt: skip
def test_yaml_nan_and_inf_rejected(tmp_path, text, field_value):
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert_message(info.value, str(path), field_value, "expected")
    if "loss" not in field_value:
        assert_message(info.value, "finite")


def test_explicit_topology_with_a_bad_robot_number_is_a_config_error():
    sc = {"robots": {"count": 3}, "topology": [[2, 3], [1, 4], [1, 2]]}
    with pytest.raises(ValueError) as info:  # user code catching ValueError sees it too
        simulate(sc)
    assert_message(info.value, "topology", "got 4", "a robot number from 1 to 3")
    with pytest.raises(ConfigError, match=r"topology.*not its own neighbour"):
        simulate({"robots": {"count": 3}, "topology": [[1, 3], [1, 3], [1, 2]]})
    with pytest.raises(ConfigError, match=r"topology.*3 neighbour lists"):
        simulate({"robots": {"count": 3}, "topology": [[2, 3], [1, 3]]})


def test_every_error_of_a_scenario_reported_at_once():
    data = {
        "robots": [{"m": -1.0}, {"J": 0.0}],
        "law": {"kg": -2.0},
        "integration": {"dtt": 0.1},
        "comms": {"loss": 2.0, "latency_own": -1.0},
    }
    exc = scenario_error(data)
    fields = {e.field for e in exc.errors}
    assert fields >= {
        "robots[1].m",
        "robots[2].J",
        "law.kg",
        "integration.dtt",
        "comms.loss",
        "comms.latency_own",
    }
    assert len(exc.errors) == 6
    assert_message(
        exc,
        "robots[1].m: got -1.0",
        "robots[2].J: got 0.0",
        "law.kg: got -2.0",
        "integration.dtt: got 'dtt'",
        "did you mean 'dt'",
        "comms.loss: got 2.0",
        "comms.latency_own: got -1.0",
    )
    assert str(exc).count("; ") == 5  # one line, one clause per error


def test_yaml_syntax_error_names_the_file_and_place(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("law:\n  kg: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert_message(info.value, str(path), "line", "valid YAML")


# --------------------------------------------------------------------------- resolved round trip


ROUND_TRIP = {
    "coupled": {
        "robots": [{"m": 2.0}, {"J": 3.0, "L": -0.4}, {"radius": 0.5}],
        "law": {"name": "coupled", "kg": [[2.0, 0.5], [0.5, 1.0]], "df": 0.0},
        "topology": [[2, 3], [1, 3], [1, 2]],
        "integration": {"dt": 0.002, "control_period": 0.02, "duration": 2.0, "log_every": 2},
        "seed": 9,
    },
    "passivity": {
        "robots": {"count": 4, "m": 3.0},
        "law": {"name": "passivity", "A": [[-1.0, 2.0], [0.0, -3.0]], "Q": 4.0, "d": 0.1},
        "topology": "chain",
        "initial": {"offset": [0.2, 0.1]},
        "integration": {"duration": 2.0},
    },
    "saturated": {
        "law": {"name": "saturated", "k": 2.0, "feedforward": False},
        "motion": {"kind": "path", "path": [{"kind": "forward", "distance": 2.0}]},
        "integration": {"duration": 2.0},
    },
}

LAW_KEYS = {
    "coupled": {"kg", "dg", "kf", "df"},
    "passivity": {"kg", "d", "kf", "A", "Q", "P"},
    "saturated": {"kg", "d", "kf", "k"},
}


@pytest.mark.parametrize("name", ROUND_TRIP)
def test_resolved_round_trip_and_fixed_keys(name):
    original = parse_scenario(ROUND_TRIP[name])
    resolved = original.resolved()
    # through YAML, as scenario.yaml is written and read
    again = parse_scenario(yaml.safe_load(yaml.safe_dump(resolved, sort_keys=False)))
    assert again.resolved() == resolved
    assert parse_scenario(resolved).resolved() == resolved

    robots = resolved["robots"]
    assert isinstance(robots, list) and len(robots) == original.n_robots
    for robot in robots:
        assert {"m", "J", "L", "radius"} <= set(robot)
        assert all(isinstance(robot[k], float) for k in ("m", "J", "L", "radius"))
    law = resolved["law"]
    assert law["name"] == name
    assert isinstance(law["feedforward"], bool)
    assert set(law) == {"name", "feedforward"} | LAW_KEYS[name]
    assert resolved["topology"] in ("ring", "chain", "complete") or isinstance(
        resolved["topology"], list
    )
    assert {"dt", "control_period", "duration", "log_every"} <= set(resolved["integration"])
    assert isinstance(resolved["seed"], int)
    # the values given survive
    spec = ROUND_TRIP[name]
    for key, value in spec["law"].items():
        assert law[key] == value
    if "integration" in spec:
        for key, value in spec["integration"].items():
            assert resolved["integration"][key] == value
    # and running it again gives the same result
    assert np.array_equal(simulate(original).log, simulate(resolved).log)


def test_resolved_passivity_p_is_the_solved_one_even_if_tampered():
    resolved = parse_scenario(ROUND_TRIP["passivity"]).resolved()
    A, Q = np.array(resolved["law"]["A"]), resolved["law"]["Q"]
    np.testing.assert_allclose(resolved["law"]["P"], solve_p(A, Q), rtol=1e-12)
    tampered = {**resolved, "law": {**resolved["law"], "P": [[1.0, 0.0], [0.0, 1.0]]}}
    assert parse_scenario(tampered).resolved()["law"]["P"] == resolved["law"]["P"]


def test_resolved_fills_every_default():
    resolved = parse_scenario({}).resolved()
    assert len(resolved["robots"]) == 5
    assert resolved["law"] == {
        "name": "coupled",
        "feedforward": True,
        "kg": 1.0,
        "dg": 2.0,
        "kf": 0.5,
        "df": 0.5,
    }
    assert resolved["topology"] == "ring"
    assert resolved["integration"] == {
        "dt": 0.001,
        "control_period": 0.01,
        "duration": 30.0,
        "log_every": 1,
    }
    assert resolved["seed"] == 0


# ------------------------------------------------------- regressions (bugs found and fixed)


@pytest.mark.parametrize(
    ("data", "field"),
    [({"robots": {"count": 3, "m": -1.0}}, "robots.m"), ({"robots": {"count": 1}}, "robots.count")],
    ids=["mass", "count"],
)
def test_team_shorthand_errors_name_the_robots_field(data, field):
    exc = scenario_error(data)
    assert exc.errors[0].field == field


@pytest.mark.parametrize(
    "data",
    [{"robots": [{}]}, {"robots": {"count": 3}, "initial": {"states": [[0, 0, 0, 0, 0]]}}],
    ids=["one robot", "states count"],
)
def test_consistency_errors_report_the_offending_value(data):
    exc = scenario_error(data)
    assert not isinstance(exc.errors[0].value, dict)
    assert ": got {" not in str(exc)


def test_nonfinite_gain_message_is_grammatical():
    exc = scenario_error({"law": {"dg": float("nan")}})
    assert "a finite a " not in str(exc)


def test_parse_rejects_an_explicit_topology_with_a_bad_robot_number():
    exc = scenario_error({"robots": {"count": 3}, "topology": [[2, 3], [1, 4], [1, 2]]})
    assert_message(exc, "got 4", "a robot number from 1 to 3")


def test_topology_error_numbers_lists_from_one():
    with pytest.raises(ConfigError) as info:
        simulate({"robots": {"count": 3}, "topology": [[2, 3], [1, 4], [1, 2]]})
    assert_message(info.value, "topology[2]")


def test_parse_rejects_a_bad_path_primitive():
    exc = scenario_error({"motion": {"kind": "path", "path": [{"kind": "forwad", "distance": 2}]}})
    assert_message(exc, "motion.path[1].kind: got 'forwad'", "did you mean 'forward'")

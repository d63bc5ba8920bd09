"""A scenario is compiled once; a change recompiles only what depends on it, and the result is
the same as compiling from scratch. Validation is "it compiles": what cannot run is refused
before anything runs, with the field, the value and what would do.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

import formationlab as fl
from formationlab.catalogue import get_scenario, scenario_names
from formationlab.compiled import CompiledScenario, compile_scenario
from formationlab.scenario import ScenarioError, parse_scenario
from formationlab.simulation import engine_inputs

ARRAYS = ("robot_par", "radius", "law_params", "frame", "state0", "law_state0", "team_int",
          "team_float", "direction")  # fmt: skip


def _same_compiled(a: CompiledScenario, b: CompiledScenario) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for x, y in zip(a.shapes, b.shapes, strict=True):
        np.testing.assert_array_equal(x, y)
    for f in dataclasses.fields(a.plan):
        np.testing.assert_array_equal(getattr(a.plan, f.name), getattr(b.plan, f.name))
    np.testing.assert_array_equal(a.topology.ptr, b.topology.ptr)
    np.testing.assert_array_equal(a.topology.idx, b.topology.idx)
    assert a.timing == b.timing and a.thresholds == b.thresholds
    assert a.model is b.model and a.law is b.law


def test_a_gain_change_rebuilds_the_gains_and_nothing_else():
    sc = fl.get_scenario("door-crossing")
    cs = sc.compile()
    new = sc.with_overrides({"law.kg": 2.0}).compile()
    for name in ("frame", "geometry", "topology", "shapes", "plan", "state0", "robot_par",
                 "timing", "motion", "team_int"):  # fmt: skip
        assert getattr(new, name) is getattr(cs, name), name
    assert new.law_params is not cs.law_params
    assert new.gains["kg"] == 2.0 and cs.gains["kg"] == 1.0
    # the kernel inputs of the new setting differ in the gains only
    a, b = engine_inputs([cs]), engine_inputs([new])
    assert not np.array_equal(a.law_params, b.law_params)
    for f in dataclasses.fields(a):
        if f.name != "law_params" and isinstance(getattr(a, f.name), np.ndarray):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))


def test_a_duration_change_keeps_the_world_and_the_gains():
    sc = fl.get_scenario("door-crossing")
    cs = sc.compile()
    new = sc.with_overrides({"integration.duration": 20.0}).compile()
    assert new.geometry is cs.geometry and new.topology is cs.topology and new.gains is cs.gains
    assert new.frame is not cs.frame and len(new.frame) < len(cs.frame)


def test_a_latency_change_keeps_the_reference():
    """The timing changes (latency steps) but the physics grid does not: the 60 s frame table
    and the plan are reused (a live latency slider would otherwise resample them: 18 ms)."""
    sc = fl.get_scenario("door-crossing")
    cs = sc.compile()
    new = sc.with_overrides({"comms.latency_own": 0.2}).compile()
    assert new.timing != cs.timing and new.timing.latency_own_steps == 200
    assert new.frame is cs.frame and new.motion is cs.motion
    assert new.geometry is cs.geometry and new.shapes is cs.shapes


def test_compiling_twice_is_free_and_simulate_does_not_rebuild(monkeypatch):
    """One simulate of a derived scenario parses each law section once and builds the path,
    the world and the topology once: the counts the issue measured as 6, 3, 3, 3."""
    import formationlab.compiled as compiled_module
    from formationlab.laws import base as law_base

    calls: dict[str, int] = {}

    def counting(module, name):
        original = getattr(module, name)

        def wrapper(*args, **kwargs):
            calls[name] = calls.get(name, 0) + 1
            return original(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapper)

    counting(law_base.Law, "parse_gains")
    for name in ("build_topology", "compile_world", "motion_of", "compile_plan"):
        counting(compiled_module, name)
    sc = fl.get_scenario("obstacle-avoidance-passivity")
    calls.clear()
    result = fl.simulate(sc.with_overrides({"law.kf": 0.4}), law__kg=2.0)
    assert result.scenario["law"]["kg"] == 2.0 and result.scenario["law"]["kf"] == 0.4
    # two new law sections (kf, then kg) are each parsed once; nothing else is rebuilt
    assert calls == {"parse_gains": 2}, calls


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(
        [
            ("law.kg", st.floats(0.1, 5.0)),
            ("law.kf", st.floats(0.0, 3.0)),
            ("integration.duration", st.floats(1.0, 30.0)),
            ("integration.control_period", st.sampled_from([0.005, 0.01, 0.02])),
            ("comms.latency_neighbour", st.floats(0.0, 0.2)),
            ("formation.spacing", st.floats(1.5, 2.2)),
            ("seed", st.integers(0, 1000)),
            ("initial.position_noise", st.floats(0.0, 0.3)),
            ("motion.cruise_speed", st.floats(0.2, 1.0)),
            ("noise.position", st.floats(0.0, 0.05)),
        ]
    ).flatmap(lambda kv: st.tuples(st.just(kv[0]), kv[1]))
)
def test_an_incremental_compile_equals_a_fresh_one(change):
    path, value = change
    base = fl.get_scenario("door-crossing")
    derived = base.with_overrides({path: value})
    fresh = compile_scenario(parse_scenario(derived.resolved()))
    _same_compiled(derived.compile(), fresh)


def test_sections_are_immutable():
    sc = parse_scenario({})
    with pytest.raises(ValidationError):
        sc.law.name = "saturated"
    with pytest.raises(ValidationError):
        sc.integration.duration = 1.0
    with pytest.raises(ValueError, match="read-only"):
        sc.compile().frame[0, 0] = 1.0


# --- validation is "it compiles" ---------------------------------------------------------------


def _error(data) -> str:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    return str(info.value)


@pytest.mark.parametrize(
    ("data", "needles"),
    [
        ({"law": {"kg": "2"}}, ["law.kg: got '2'", "a number"]),
        ({"law": {"kg": [["1", 0], [0, 1]]}}, ["law.kg", "a number or a 2×2 matrix"]),
        ({"law": {"feedforward": "yes"}}, ["law.feedforward: got 'yes'", "true or false"]),
        ({"law": {"feedforward": 1}}, ["law.feedforward: got 1"]),
        ({"robots": [{"m": True}, {}]}, ["robots[1].m: got True", "a number"]),
        ({"robots": {"count": 3.0}}, ["robots.count: got 3.0", "whole number"]),
        ({"integration": {"log_every": "2"}}, ["integration.log_every: got '2'"]),
        ({"seed": True}, ["seed: got True"]),
        ({"comms": {"loss": "0.1"}}, ["comms.loss: got '0.1'"]),
        ({"model": {"name": "unicycel"}}, ["model.name: got 'unicycel'", "did you mean"]),
        ({"model": {"wheel": 1}}, ["model.wheel: got 'wheel'"]),
    ],
)
def test_the_schema_is_strict(data, needles):
    message = _error(data)
    for needle in needles:
        assert needle in message, message


def test_overlapping_slots_are_refused_at_validation():
    message = _error({"formation": {"spacing": 0.5}, "robots": {"count": 5, "radius": 0.3}})
    assert message.startswith("formation.spacing: got 0.5")
    assert "robots 1 and 2 sit 0.5 m apart but their discs need 0.6 m" in message
    # a planned shape too, named by its plan item
    data = {
        "robots": {"count": 3, "radius": 0.3},
        "plan": [{"trigger": {"kind": "time", "at": 1.0}, "formation": {"spacing": 0.4}}],
    }
    assert _error(data).startswith("plan[1].formation.spacing: got 0.4")
    parse_scenario({"formation": {"spacing": 0.61}, "robots": {"count": 5, "radius": 0.3}})


def test_a_run_too_large_for_memory_is_refused_with_what_would_fit():
    """Refused before anything is allocated, with a log_every that does fit (checked by the
    same estimate: building that 1.4 GB reference here would only slow the suite down)."""
    from formationlab.compiled import Timing, available_memory, memory_estimate

    data = {"integration": {"duration": 2e4}, "robots": {"count": 2000}}
    message = _error(data)
    assert message.startswith("integration.duration: got 20000.0, expected a run that fits")
    assert "integration.log_every ≥ " in message
    every = int(message.split("integration.log_every ≥ ")[1].split()[0])
    budget = available_memory() // 2
    assert memory_estimate(2000, Timing(0.001, 0.01, 10, 2_000_000, every, 0, 0)) <= budget
    halved = Timing(0.001, 0.01, 10, 2_000_000, max(1, every // 2), 0, 0)
    assert memory_estimate(2000, halved) > budget // 2
    huge = _error({"integration": {"duration": 1e9}})
    assert "the reference alone is too large" in huge


def test_set_paths_use_the_error_messages_syntax_and_robots_count():
    sc = fl.get_scenario("door-crossing")
    wide = sc.with_overrides({"world.walls[1].doors[1].width": 4.0})
    assert wide.world.walls[0].doors[0].width == 4.0
    assert sc.with_overrides({"world.walls.1.doors.1.width": 4.0}).world == wide.world
    eight = fl.get_scenario("line-forward").with_overrides({"robots.count": 8})
    assert eight.n_robots == 8 and eight.compile().state0.shape == (8, 5)
    heavy = sc.with_overrides({"robots.m": 12.0})
    assert [r.m for r in heavy.robots] == [12.0] * 5
    with pytest.raises(fl.ConfigError, match=r"robots\.radus: got 'radus'.*did you mean 'radius'"):
        sc.with_overrides({"robots.radus": 1.0})
    with pytest.raises(fl.ConfigError, match=r"robots\.count: got 1"):
        sc.with_overrides({"robots.count": 1})


def test_a_new_law_takes_the_other_law_overrides_of_the_same_change():
    sc = fl.get_scenario("line-forward")
    sat = sc.with_overrides({"law.kg": 3.0, "law.kf": 2.0, "law.name": "saturated"})
    assert sat.law.name == "saturated"
    assert sat.law.gains()["kg"] == 3.0 and sat.law.gains()["kf"] == 2.0
    with pytest.raises(ScenarioError, match=r"law\.dg: got 'dg'"):
        sc.with_overrides({"law.dg": 3.0, "law.name": "saturated"})


def test_a_result_carries_its_thresholds():
    sc = parse_scenario({"metrics": {"settle_band": 0.2}, "integration": {"duration": 2.0}})
    assert sc.compile().thresholds.settle_band == 0.2


def test_a_large_team_compiles_without_pairwise_arrays():
    """The overlap check looks only at close pairs (a k-d tree): 30 000 robots compile in a
    moment, where an all-pairs array would need 14 GB."""
    sc = parse_scenario({"robots": {"count": 30_000}, "integration": {"duration": 0.05}})
    assert sc.compile().state0.shape == (30_000, 5)
    with pytest.raises(ScenarioError, match=r"robots 1 and 2 sit 0\.5 m apart"):
        parse_scenario({"robots": {"count": 30_000}, "formation": {"spacing": 0.5},
                        "integration": {"duration": 0.05}})  # fmt: skip


@pytest.mark.parametrize("name", scenario_names())
def test_a_seed_recompiled_alone_is_the_whole_compilation(name):
    """``with_seed`` rebuilds only the pieces the seed reaches (compiled._rebuild): every
    compiled field is the one a compilation from scratch of the same scenario gives."""
    base = get_scenario(name)
    fast = base.with_seed(base.seed + 17).compile()
    whole = compile_scenario(base.with_overrides({"seed": base.seed + 17}))
    for f in dataclasses.fields(fast):
        if f.name not in ("scenario", "keys", "segments"):
            assert _deep_equal(getattr(fast, f.name), getattr(whole, f.name)), f.name
    assert fast.keys.keys() == whole.keys.keys()
    assert not np.array_equal(fast.state0, base.compile().state0) or base.initial.states


def _deep_equal(a, b) -> bool:
    """Equal values, arrays compared element by element, through tuples, dicts, dataclasses
    (their fields) and other objects (their attributes)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_deep_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_deep_equal(a[k], b[k]) for k in a)
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _deep_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if a is b or a == b:
        return True
    # an object without value equality (a compiled motion): its attributes
    return type(a) is type(b) and hasattr(a, "__dict__") and _deep_equal(vars(a), vars(b))

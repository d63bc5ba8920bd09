"""The linear predictor: closed-form bounds, agreement with simulation, explanations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.analysis import delay_margin, predict, sampling_bound
from formationlab.scenario import parse_scenario
from formationlab.simulation import simulate_batch

GAINS = {"name": "coupled", "kg": 1.0, "dg": 2.0, "kf": 0.5, "df": 2.0}


def scenario(**sections):
    base = {"robots": {"count": 4}, "law": dict(GAINS)}
    base.update(sections)
    return parse_scenario(base)


@pytest.mark.parametrize("factor", [0.98, 1.02])
def test_sampling_verdict_flips_at_the_closed_form_bound(factor):
    t_star = sampling_bound(1.0, 2.0, 0.5, 2.0, 4)
    period = round(t_star * factor, 3)
    p = predict(scenario(integration={"dt": 0.001, "control_period": period}))
    assert (p.spectral_radius < 1.0) == (factor < 1.0)


@pytest.mark.parametrize("factor", [0.97, 1.03])
def test_delay_verdict_flips_at_the_closed_form_bound(factor):
    tau_star = delay_margin(1.0, 2.0, 0.5, 2.0, 4)
    lat = round(tau_star * factor, 3)
    p = predict(
        scenario(
            integration={"dt": 0.001, "control_period": 0.001},
            comms={"latency_own": lat, "latency_neighbour": lat},
        )
    )
    assert (p.spectral_radius < 1.0) == (factor < 1.0)


def test_decay_rate_matches_the_slowest_mode():
    # continuous-time slowest root of s² + 3s + 1 (λ = 0 mode) is −0.381966
    p = predict(
        scenario(
            law={"name": "coupled", "kg": 1.0, "dg": 3.0, "kf": 0.5, "df": 0.2},
            integration={"dt": 0.001, "control_period": 0.001},
        )
    )
    assert p.rate == pytest.approx(-(3 - math.sqrt(5)) / 2, rel=2e-3)


CASES = [
    {"comms": {"order": "sequential"}},
    {"comms": {"latency_own": 0.2, "latency_neighbour": 0.2}},
    {"comms": {"latency_own": 0.35, "latency_neighbour": 0.35}, "law": {"kf": 2.0}},
    {"integration": {"control_period": 0.3}},
    {"integration": {"control_period": 0.6}},
    {"comms": {"latency_neighbour": 0.4}, "law": {"kf": 3.0, "df": 0.0}},
]


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
def test_prediction_agrees_with_simulation(law):
    scenarios, predictions = [], []
    for case in CASES:
        data = {
            "robots": {"count": 5},
            "law": {"name": law, **case.get("law", {})},
            "initial": {"position_noise": 0.02},
            "integration": {"duration": 60.0, **case.get("integration", {})},
            "comms": case.get("comms", {}),
            "metrics": {"divergence_threshold": 2.0},
            "seed": 3,
        }
        if law == "coupled" and "df" not in data["law"]:
            data["law"]["df"] = 0.5
        if law != "coupled":
            data["law"].pop("df", None)
        sc = parse_scenario(data)
        p = predict(sc)
        if abs(p.rate) * 60.0 < 3.0:  # too close to marginal to decide in a 60 s run
            continue
        scenarios.append(sc)
        predictions.append(p)
    assert len(scenarios) >= 4
    for p, res in zip(predictions, simulate_batch(scenarios), strict=True):
        diverged = res.metrics()["team"]["diverged"]
        assert diverged == (p.verdict == "diverges"), p.summary()


@pytest.mark.slow
def test_explain_points_at_the_latency():
    p = predict(
        scenario(
            comms={"latency_own": 0.3, "latency_neighbour": 0.3},
            integration={"control_period": 0.01},
        )
    )
    assert p.verdict == "diverges"
    text = p.explain()
    line = next(x for x in text.splitlines() if x.startswith("without the latency"))
    assert "converges" in line or "oscillates" in line


def test_a_law_without_a_linear_model_is_a_clear_error():
    import numba as nb
    import numpy as np

    from formationlab.errors import ConfigError
    from formationlab.laws import LAW_SIGNATURE, GainSpec, Law, register_law

    @nb.njit(LAW_SIGNATURE)
    def zero(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
        for i in range(i0, i1):
            nu[i, 0] = 0.0
            nu[i, 1] = 0.0

    name = "test-nonlinear"  # unregistered after the test (tests/conftest.py)
    register_law(
        Law(
            name,
            "no model",
            "—",
            (GainSpec("g", 1.0, False, "positive", "-"),),
            zero,
            0,
            pack=lambda g, period: np.array([g["g"]]),
        )
    )
    with pytest.raises(ConfigError, match="linear model"):
        predict(parse_scenario({"law": {"name": name}}))


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(2, 7),
    topology=st.sampled_from(["ring", "complete", "chain"]),
    law=st.sampled_from(["coupled", "passivity"]),
    own=st.integers(0, 25),
    nbr=st.integers(0, 25),
    kf=st.floats(0.1, 3.0),
    period=st.sampled_from([0.005, 0.01, 0.02]),
)
def test_mode_by_mode_equals_the_whole_team(n, topology, law, own, nbr, kf, period):
    """A regular undirected team splits into one small model per adjacency eigenvector; its
    dominant eigenvalue is the whole lifted model's (a chain is not regular: no split)."""
    from formationlab.analysis.predict import _dominant, _setting, adjacency_modes

    sc = parse_scenario({
        "robots": {"count": n}, "topology": topology, "law": {"name": law, "kf": kf},
        "formation": {"shape": "line", "spacing": 1.5},
        "integration": {"control_period": period},
        "comms": {"latency_own": own * 0.001, "latency_neighbour": nbr * 0.001},
    })  # fmt: skip
    s = _setting(sc)
    modes = adjacency_modes(s)
    assert (modes is None) == (topology == "chain" and n > 2)
    modal, _ = _dominant(s, modal=True)
    whole, _ = _dominant(s, modal=False)
    assert abs(modal) == pytest.approx(abs(whole), rel=1e-9, abs=1e-12)


def test_a_large_ring_is_predicted_mode_by_mode():
    """200 robots on a ring with 0.2 s latency: 101 distinct modes of 63 states each, instead
    of one lifted model of 8 800 states (minutes of eigenvalues; see docs/benchmarks.md)."""
    from formationlab.analysis.predict import _setting, adjacency_modes

    sc = fl.get_scenario("large-team").with_overrides(
        {"comms.latency_own": 0.2, "comms.latency_neighbour": 0.2}
    )
    modes = adjacency_modes(_setting(sc))
    assert len(modes) == 101 and modes.max() == pytest.approx(2.0)
    assert predict(sc).verdict in ("converges", "oscillates")


@pytest.mark.parametrize(
    ("law", "speed", "own", "nbr"),
    [("coupled", 0.0, 0.0, 0.0), ("coupled", 0.5, 0.137, 0.05), ("passivity", 1.0, 0.03, 0.2)],
)
def test_every_mode_matrix_comes_from_two_builds(law, speed, own, nbr):
    """A mode's matrix is affine in its adjacency eigenvalue μ (no same-tick coupling within
    a mode), so mode_family's two builds equal building each mode, along and across."""
    from formationlab.analysis.predict import (
        _moving_axes,
        _setting,
        adjacency_modes,
        mode_family,
        mode_setting,
        transition_matrix,
    )

    sc = parse_scenario({
        "robots": {"count": 6}, "law": {"name": law, "kf": 1.7},
        "motion": {"kind": "constant_velocity", "velocity": [speed, 0.0]},
        "comms": {"latency_own": own, "latency_neighbour": nbr},
    })  # fmt: skip
    axes = _moving_axes(_setting(sc))
    assert len(axes) == (2 if speed else 1)
    for axis in axes:
        matrix = mode_family(axis)
        for mu in adjacency_modes(axis):
            built, _ = transition_matrix(mode_setting(axis, mu))
            np.testing.assert_allclose(matrix(mu), built, rtol=0, atol=1e-12)

"""Where the actuator limits bind (formationlab.analysis.saturation): the linear model's
peak F and τ against the engine's, and the limit at which saturation starts."""

from __future__ import annotations

import numpy as np
import pytest

from formationlab.analysis import explanation
from formationlab.analysis.saturation import saturation
from formationlab.scenario import parse_scenario
from formationlab.simulation import simulate

AT_REST = {"initial": {"position_noise": 0.5}, "seed": 1}


def _cruising_states() -> list[list[float]]:
    """Robots already cruising at 0.5 m/s on their slots, then pushed off them by up to 0.3 m
    (the reference starts moving at t = 0: a team started at rest is far from the cruise
    the model is linearized about — there the peaks are up to 20 % off, from the Lω² of
    robots that turn hard)."""
    sc = parse_scenario({"motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]}})
    state = np.array(sc.compile().state0)
    state[:, 3] = 0.5
    state[:, :2] += np.random.default_rng(4).uniform(-0.3, 0.3, (len(state), 2))
    return state.tolist()


CRUISING = {"motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]},
            "initial": {"states": _cruising_states()}}  # fmt: skip


def _peaks(sc) -> tuple[float, float]:
    r = simulate(sc)
    return float(np.abs(r.column("F")).max()), float(np.abs(r.column("tau")).max())


@pytest.mark.parametrize(
    "sections",
    [
        pytest.param(AT_REST, id="rest"),
        pytest.param({**AT_REST, "law": {"name": "passivity"}}, id="rest-passivity"),
        pytest.param(
            {**AT_REST, "comms": {"latency_own": 0.1, "latency_neighbour": 0.1}}, id="rest-latency"
        ),
        pytest.param(
            {**AT_REST, "model": {"assumed_m": 15.0, "assumed_J": 0.5}}, id="rest-wrong-inversion"
        ),
        pytest.param(CRUISING, id="cruising"),
        pytest.param({**CRUISING, "law": {"name": "passivity"}}, id="cruising-passivity"),
    ],
)
def test_the_predicted_peaks_are_the_engines(sections):
    """No limits: the largest |F| and |τ| of the run, from the first tick (Eq. 2 at the
    initial state) and the linear response after it."""
    sc = parse_scenario(sections)
    s = saturation(sc)
    force, torque = _peaks(sc)
    assert s.force_peak == pytest.approx(force, rel=0.03)
    assert s.torque_peak == pytest.approx(torque, rel=0.03)
    assert not s.binds and s.linear_up_to is None


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_saturation_binds_exactly_below_the_predicted_peak(factor):
    """A force limit at 0.9× the predicted peak saturates the engine's run, at 1.1× it never
    does; ``linear_up_to`` is limit / peak."""
    sc = parse_scenario(AT_REST)
    peak = saturation(sc).force_peak
    limited = sc.with_overrides({"limits.force": factor * peak})
    s = saturation(limited)
    assert s.binds == (factor < 1)
    assert s.linear_up_to == pytest.approx(factor)
    saturated = simulate(limited).saturated()
    assert bool(np.any(saturated)) == (factor < 1)


def test_explain_warns_and_estimates_the_region_when_the_limits_bind():
    sc = parse_scenario({**AT_REST, "limits": {"force": 4.0}, "integration": {"duration": 20.0}})
    facts = explanation(sc)
    assert facts["saturation"]["binds"] is True
    assert facts["saturation"]["linear_up_to"] == pytest.approx(4.0 / 9.57, rel=1e-3)
    assert any("saturate" in w for w in facts["warnings"])
    assert facts["region_of_attraction"] is not None  # by simulation, with the limits
    assert explanation(parse_scenario(AT_REST), region=False)["saturation"]["binds"] is False

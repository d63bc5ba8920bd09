"""Mean-square stability under packet loss (formationlab.analysis.loss): the fast operator
against the dense one, against the loss-free model, and against Monte Carlo of the engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formationlab.analysis.loss import (
    _jump_models,
    critical_loss,
    kronecker_operator,
    mean_square,
    second_moment_radius,
)
from formationlab.analysis.predict import _moving_axes, _setting, predict, transition_matrix
from formationlab.metrics import formation_error
from formationlab.scenario import parse_scenario
from formationlab.simulation import simulate_batch

#: A team that needs its neighbours' fresh messages: weak own gains, a strong K_F.
NEEDY = {"law": {"name": "coupled", "kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2},
         "integration": {"control_period": 0.1}}  # fmt: skip


def _sc(**sections):
    return parse_scenario(sections)


SMALL = [
    pytest.param({"robots": {"count": 3}}, id="no-latency"),
    # 2.5 ticks: the fractional sample reads the held input too
    pytest.param(
        {"robots": {"count": 3}, "comms": {"latency_own": 0.025, "latency_neighbour": 0.025}},
        id="fractional-latency",
    ),
    pytest.param(
        {
            "robots": {"count": 3},
            "law": {"name": "passivity"},
            "comms": {"latency_own": 0.02, "latency_neighbour": 0.01},
        },
        id="passivity",
    ),
    pytest.param(
        {"robots": {"count": 3}, "motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]}},
        id="cruising-both-axes",
    ),
    pytest.param({"robots": {"count": 4}, "topology": "chain", **NEEDY}, id="chain-needy"),
]


@pytest.mark.parametrize("sections", SMALL)
@pytest.mark.parametrize("loss", [0.1, 0.5, 0.9])
def test_the_second_moment_radius_is_the_dense_operators(sections, loss):
    """The small-gain solution on the reduced model equals the spectral radius of 𝓛 built as
    a dim² × dim² matrix (E[F⊗F] = F̄⊗F̄ + q(1−q) Σ_e (T_eQ_e)⊗(T_eQ_e))."""
    for model in _jump_models(_sc(**sections)):
        dense = float(np.max(np.abs(np.linalg.eigvals(kronecker_operator(model, loss)))))
        assert second_moment_radius(model, loss) == pytest.approx(dense, rel=2e-9)


def test_the_operator_is_the_second_moment_of_random_jumps():
    """E[F(δ) P F(δ)ᵀ] over every arrival pattern, weighted by its probability, is 𝓛(P)."""
    import itertools

    model = _jump_models(_sc(robots={"count": 2}, topology="chain"))[0]
    loss = 0.3
    rng = np.random.default_rng(1)
    P = rng.standard_normal((model.dim, model.dim))
    P = P @ P.T
    want = np.zeros_like(P)
    n_e = len(model.T)
    for arrived in itertools.product([0, 1], repeat=n_e):
        weight = math.prod((1 - loss) if a else loss for a in arrived)
        F = model.matrix(np.array(arrived, dtype=bool))
        want += weight * F @ P @ F.T
    got = (kronecker_operator(model, loss) @ P.ravel()).reshape(P.shape)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("latency", [0.0, 0.1])
def test_without_loss_it_is_the_loss_free_model_squared(latency):
    """p = 0: every message arrives, the held ones are copies, ρ(𝓛) = ρ(M)²; and F with
    every message arrived has M's spectral radius."""
    sc = _sc(comms={"latency_own": latency, "latency_neighbour": latency})
    for axis, model in zip(_moving_axes(_setting(sc)), _jump_models(sc), strict=True):
        rho = float(np.max(np.abs(np.linalg.eigvals(transition_matrix(axis)[0]))))
        arrived = float(
            np.max(np.abs(np.linalg.eigvals(model.matrix(np.ones(len(model.T), bool)))))
        )
        assert arrived == pytest.approx(rho, rel=1e-10)
        assert second_moment_radius(model, 0.0) == pytest.approx(rho**2, rel=1e-10)
    assert predict(sc).spectral_radius ** 2 == pytest.approx(mean_square(sc, False).spectral_radius)


def _mean_square_rate(sections: dict, loss: float, duration: float, seeds: int = 128) -> float:
    """Growth rate [1/s] of the formation error's mean square over ``seeds`` runs of the
    engine (fitted on the last two thirds; the engine draws each loss from the seed)."""
    base = {**sections, "comms": {**sections.get("comms", {}), "loss": loss},
            "initial": {"position_noise": 0.01},
            "integration": {**sections.get("integration", {}), "duration": duration}}  # fmt: skip
    runs = simulate_batch([parse_scenario({**base, "seed": s}) for s in range(seeds)])
    assert not any(r.diverged for r in runs)
    ms = np.mean([formation_error(r.log) ** 2 for r in runs], axis=0)
    t = np.linspace(0.0, duration, len(ms))
    tail = slice(len(ms) // 3, None)
    return float(np.polyfit(t[tail], np.log(ms[tail]), 1)[0])


@pytest.mark.parametrize(("loss", "duration"), [(0.2, 60.0), (0.35, 60.0), (0.6, 15.0)])
def test_the_engines_mean_square_error_grows_as_predicted(loss, duration):
    """Monte Carlo of the engine (128 seeds, each message lost at random): the mean square
    of the formation error decays or grows at ln ρ(𝓛)/T, and its sign flips across the
    critical loss (0.42 here, while the loss-free model converges at −0.19/s)."""
    sc = parse_scenario({**NEEDY, "comms": {"loss": loss}})
    ms = mean_square(sc, critical=False)
    predicted = math.log(ms.spectral_radius) / ms.period
    simulated = _mean_square_rate(NEEDY, loss, duration)
    assert simulated == pytest.approx(predicted, rel=0.08, abs=0.01)
    assert (predicted < 0) == (loss < 0.42) == ms.stable


def test_the_critical_loss_of_a_team_that_needs_its_neighbours():
    sc = parse_scenario(NEEDY)
    assert critical_loss(_jump_models(sc)) == pytest.approx(0.42)
    # the default team is mean-square stable at any loss below 1 (its slowest mode is slow
    # whatever arrives): no bound
    assert mean_square(_sc(comms={"loss": 0.5})).critical_loss is None


def test_loss_can_stabilize_a_team_sampled_near_its_bound():
    """T = 0.5 s, near T* = 0.525 s: holding messages low-passes the neighbours' terms, and
    the engine's mean square decays faster with 0.3 loss than without (−1.29 vs −0.50/s)."""
    sections = {"integration": {"control_period": 0.5}}
    without = mean_square(_sc(**sections), critical=False)
    with_loss = mean_square(_sc(comms={"loss": 0.3}, **sections), critical=False)
    assert with_loss.spectral_radius < without.spectral_radius
    predicted = math.log(with_loss.spectral_radius) / 0.5
    assert _mean_square_rate(sections, 0.3, 25.0) == pytest.approx(predicted, rel=0.08)


def test_explain_reports_mean_square_and_blames_the_loss():
    from formationlab.analysis import explanation

    facts = explanation(parse_scenario({**NEEDY, "comms": {"loss": 0.5}}), region=False)
    assert facts["mean_square"]["stable"] is False
    assert facts["mean_square"]["critical_loss"] == pytest.approx(0.42)
    assert facts["verdict"] == "diverges" and facts["responsible"] == "packet loss"
    assert explanation(parse_scenario(NEEDY), region=False)["mean_square"] is None
    sequential = explanation(_sc(comms={"loss": 0.2, "order": "sequential"}), region=False)
    assert sequential["mean_square"]["stable"] is None
    assert "sequential" in sequential["mean_square"]["why_not"]


@pytest.mark.parametrize("sections", [s.values[0] for s in SMALL])
def test_the_model_sizes_are_known_before_building(sections):
    """A large team's models are refused by their size, before they are built: the counts
    are the built models' (lifted, and with a held message per directed edge)."""
    from formationlab.analysis.loss import _states
    from formationlab.analysis.predict import lift, lifted_size

    comms = {**sections.get("comms", {}), "latency_own": 0.03, "latency_neighbour": 0.015}
    sc = _sc(**{**sections, "comms": comms})
    for axis, model in zip(_moving_axes(_setting(sc)), _jump_models(sc), strict=True):
        assert lifted_size(axis) == len(lift(axis).base)
        assert _states(axis) == model.dim


def test_a_large_team_is_not_built_for_its_second_moment_or_its_peaks():
    from formationlab.analysis.saturation import saturation
    from formationlab.catalogue import get_scenario

    sc = get_scenario("large-team").with_overrides({"comms.loss": 0.1})
    ms = mean_square(sc)  # 1 200 states with the held messages
    assert ms.stable is None and "too large" in ms.why
    assert saturation(sc) is not None  # 400 states per axis: followed
    late = sc.with_overrides({"comms.latency_own": 0.1, "comms.latency_neighbour": 0.1})
    assert saturation(late) is None  # 6 400 states per axis: not built

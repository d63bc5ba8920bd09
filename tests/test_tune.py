"""Gain tuning: faster worst-case decay, still stable with the margin, confirmed in simulation."""

from __future__ import annotations

import pytest
import yaml
from typer.testing import CliRunner

from formationlab.analysis import predict, tune
from formationlab.analysis.tune import robustness_cases
from formationlab.cli import app
from formationlab.errors import ConfigError
from formationlab.scenario import parse_scenario

LATENT = {
    "comms": {"latency_own": 0.2, "latency_neighbour": 0.2},
    "initial": {"position_noise": 0.3},
    "integration": {"duration": 20.0},
    "seed": 2,
}


def test_robustness_cases_stretch_period_and_latency():
    sc = parse_scenario(LATENT)
    base, stretched = robustness_cases(sc, 1.5)
    assert base is sc
    assert stretched.comms.latency_own == pytest.approx(0.3)
    assert stretched.integration.control_period == pytest.approx(0.015)
    assert robustness_cases(sc, 1.0) == [sc]


@pytest.mark.slow
def test_tuning_speeds_up_the_worst_case_and_keeps_the_margin():
    sc = parse_scenario(LATENT)
    res = tune(sc, gains=("kg", "dg"), maxiter=6)
    assert res.after_rate < res.before_rate < 0  # faster decay (rates are negative)
    for case in robustness_cases(res.tuned, 1.5):
        assert predict(case).spectral_radius < 1.0
    assert res.after_settling_s is not None
    # The objective is the worst case's asymptotic rate: in the stretched case (latency × 1.5)
    # the tuned team ends much closer to its slots.
    from formationlab.simulation import simulate_batch

    worst = {"comms.latency_own": 0.3, "comms.latency_neighbour": 0.3}
    over = {f"law.{k}": v for k, v in res.gains.items()}
    before, after = simulate_batch([sc.with_overrides(worst), sc.with_overrides({**worst, **over})])
    final = [r.metrics()["team"]["final_error_m"] for r in (before, after)]
    assert final[1] < 0.1 * final[0]
    assert set(res.gains) == {"kg", "dg"}
    assert all(0.05 <= v <= 10.0 for v in res.gains.values())


def test_tuning_respects_the_bounds():
    sc = parse_scenario({"integration": {"duration": 5.0}})
    res = tune(sc, gains=("kg",), bounds=(0.1, 2.0), margin=1.0, maxiter=3, verify=False)
    assert 0.1 <= res.gains["kg"] <= 2.0
    assert res.after_settling_s is None


def test_unknown_or_matrix_gain_is_a_clear_error():
    sc = parse_scenario({})
    with pytest.raises(ConfigError, match="gains: got 'kgg'"):
        tune(sc, gains=("kgg",), verify=False)
    with pytest.raises(ConfigError, match="bounds"):
        tune(sc, bounds=(2.0, 1.0), verify=False)


def test_cli_writes_a_valid_tuned_scenario(tmp_path):
    out = tmp_path / "tuned.yaml"
    res = CliRunner().invoke(
        app,
        ["tune", "line-forward", "--set", "integration.duration=10", "--gains", "kg,dg",
         "--margin", "1.0", "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    assert "tuned kg = " in res.stdout
    tuned = parse_scenario(yaml.safe_load(out.read_text()))
    assert tuned.law.name == "coupled"

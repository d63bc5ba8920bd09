"""Contract of the built-in catalogue: every scenario validates, round-trips, runs."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import formationlab as fl
from formationlab import paper
from formationlab.catalogue import (
    get_scenario,
    scenario_data,
    scenario_descriptions,
    scenario_names,
)
from formationlab.errors import UnknownNameError

ROOT = Path(__file__).resolve().parents[1]
NAMES = scenario_names()
OSCILLATING = "latency-oscillation"
SHORT_S = 15.0  # enough to leave the perturbed start and settle; the paper tests run in full


def _load_script():
    spec = importlib.util.spec_from_file_location(
        "make_catalogue", ROOT / "scripts" / "make_catalogue.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_catalogue_holds_the_paper_scenarios():
    expected = {"line-forward", "large-team", OSCILLATING}
    for kind in ("door-crossing", "obstacle-avoidance"):
        expected |= {kind, f"{kind}-passivity", f"{kind}-saturated"}
    for shape in paper.FORMATIONS:
        for move in paper.BEHAVIOURS:
            expected.add(paper.behaviour_name(shape, move))
    assert expected <= set(NAMES)
    assert sorted(NAMES) == NAMES


def test_no_built_in_duplicates_another():
    resolved = {}
    for name in NAMES:
        data = get_scenario(name).resolved()
        data.pop("name"), data.pop("description")
        resolved[name] = yaml.safe_dump(data, sort_keys=True)
    texts = list(resolved.values())
    assert len(set(texts)) == len(texts), [n for n, t in resolved.items() if texts.count(t) > 1]


@pytest.mark.parametrize("name", NAMES)
def test_every_scenario_validates_and_round_trips(name):
    data = scenario_data(name)
    assert data["name"] == name
    description = data["description"]
    assert isinstance(description, str) and description.strip()
    assert "\n" not in description and len(description) <= 200
    sc = get_scenario(name)
    resolved = sc.resolved()
    again = fl.parse_scenario(resolved).resolved()
    assert again == resolved
    # through YAML text too, as scenario.yaml is written next to a run
    text = yaml.safe_dump(resolved, sort_keys=False, allow_unicode=True)
    assert fl.parse_scenario(yaml.safe_load(text)).resolved() == resolved


def test_scenario_descriptions_match_the_files():
    descriptions = scenario_descriptions()
    assert list(descriptions) == NAMES
    assert descriptions["door-crossing"] == get_scenario("door-crossing").description


def test_an_unknown_name_says_did_you_mean():
    with pytest.raises(UnknownNameError, match="did you mean 'door-crossing'"):
        get_scenario("door-crosing")


def test_shipped_yaml_equals_what_the_builders_produce():
    entries = paper.catalogue_entries()
    assert "line-forward" not in entries
    for name, data in entries.items():
        assert scenario_data(name) == data, name
    script = _load_script()
    assert script.main(["--check"]) == 0  # byte for byte, and no stale generated file
    folder = ROOT / "formationlab" / "scenarios"
    generated = {
        path.stem
        for path in folder.glob("*.yaml")
        if path.read_text(encoding="utf-8").startswith(script.HEADER)
    }
    assert generated == set(entries)


def test_every_scenario_runs_without_divergence():
    """All built-ins in one batch call, shortened where that does not change the point."""
    runnable = [n for n in NAMES if n != OSCILLATING]
    scenarios = []
    for name in runnable:
        sc = get_scenario(name)
        if sc.integration.duration > SHORT_S:
            sc = sc.with_overrides({"integration.duration": SHORT_S})
        scenarios.append(sc)
    batch = fl.simulate_batch(scenarios)
    for name, res in zip(runnable, batch, strict=True):
        team = res.team_metrics()
        assert not team["diverged"], name
        assert np.all(np.isfinite(res.log)), name
        assert team["collisions"] == 0, name
        assert team["world_collisions"] == 0, name
        assert team["final_error_m"] < 0.1, (name, team["final_error_m"])


def _amplitude(res, lo: float, hi: float) -> float:
    rows = (res.t >= lo) & (res.t < hi)
    err = res.log[rows][:, :, 9:11] - res.log[rows][:, :, 13:15]
    return float(np.abs(err).max())


def test_latency_oscillation_rings_as_documented():
    sc = get_scenario(OSCILLATING)
    tau = sc.comms.latency_own
    assert sc.comms.latency_neighbour == tau
    bound, _, mode = paper.ring_delay_bound(sc.n_robots)
    tc = sc.integration.control_period
    assert tau + tc / 2 == pytest.approx(0.98 * bound, abs=sc.integration.dt)  # 98 % of the bound
    lam = 2 - 2 * math.cos(2 * math.pi * mode / sc.n_robots)
    root = paper.delayed_mode_root(1 + 0.5 * lam, 2 + 0.5 * lam, tau + tc / 2)
    quiet = sc.with_overrides({"comms.latency_own": 0.0, "comms.latency_neighbour": 0.0})
    res, calm = fl.simulate_batch([sc, quiet])

    team = res.team_metrics()
    assert not team["diverged"] and team["collisions"] == 0
    # it rings: without latency the team is still after 50 s, with it the error is mm-sized
    assert _amplitude(calm, 50.0, 60.0) < 1e-6
    assert _amplitude(res, 50.0, 60.0) > 1e-3
    # at the period of the highest ring mode's root ...
    y = res.log[:, 0, 10] - res.log[:, 0, 14]  # robot 1's lateral error
    late = res.t > 10.0
    flips = np.flatnonzero(np.diff(np.sign(y[late])) != 0)
    period = 2.0 * float(np.mean(np.diff(res.t[late][flips])))
    assert period == pytest.approx(2 * math.pi / root.imag, rel=0.03)
    assert period == pytest.approx(1.60, abs=0.03)
    # ... decaying slowly, by the root's factor per 10 s (0.65)
    amps = [_amplitude(res, a, a + 10.0) for a in (10.0, 20.0, 30.0, 40.0, 50.0)]
    ratios = np.array(amps[1:]) / np.array(amps[:-1])
    assert np.all(ratios < 1.0)
    assert float(np.exp(np.mean(np.log(ratios)))) == pytest.approx(
        math.exp(10.0 * root.real), abs=0.08
    )


def test_large_team_is_large_and_converges():
    sc = get_scenario("large-team")
    assert sc.n_robots >= 200 and sc.integration.log_every > 1
    res = fl.simulate(sc)
    team = res.team_metrics()
    assert not team["diverged"] and team["collisions"] == 0
    assert team["final_error_m"] < 1e-3

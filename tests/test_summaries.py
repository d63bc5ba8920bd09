"""Run summaries (formationlab.summaries): the team metrics accumulated chunk by chunk while
the kernel runs are the whole-log numbers, bit for bit, whatever the chunk size."""

from __future__ import annotations

import math

import numpy as np
import pytest

import formationlab as fl
from formationlab.catalogue import scenario_names
from formationlab.engine import kernel_for, start_carry
from formationlab.errors import ConfigError
from formationlab.metrics import TeamAccumulator, formation_error, team_metrics
from formationlab.simulation import TeamRun, engine_inputs, prepare, simulate_batch
from formationlab.summaries import RunSummary, summarize_batch


def _same(a: dict, b: dict) -> bool:
    """Equal dicts, NaN equal to NaN (a diverged run's metrics may be NaN)."""
    if list(a) != list(b):
        return False
    return all(a[k] == b[k] or _both_nan(a[k], b[k]) for k in a)


def _both_nan(x, y) -> bool:
    return isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)


def _check(scenarios, chunks=(7, None)):
    """Every chunk size gives each run's whole-log team metrics, first/last errors and flags."""
    reference = simulate_batch(scenarios, raw=True)
    for chunk in chunks:
        summaries = summarize_batch(scenarios, chunk_rows=chunk)
        for ref, got in zip(reference, summaries, strict=True):
            assert _same(ref.team_metrics(), got.team_metrics()), chunk
            if isinstance(got, RunSummary):
                first, last = formation_error(ref.log[[0, -1]])
                assert np.array_equal(got.end_errors, (first, last), equal_nan=True)
                assert (got.diverged, got.diverged_at) == (ref.diverged, ref.diverged_at)
                assert got.switch_times == ref.switch_times
    return summaries


@pytest.mark.parametrize("name", [n for n in scenario_names() if n != "large-team"])
def test_every_catalogue_scenario_summarises_as_its_whole_log(name):
    sc = fl.get_scenario(name)
    sc = sc.with_overrides({"integration.duration": min(sc.integration.duration, 4.0)})
    summaries = _check([sc, sc.with_seed(sc.seed + 1)], chunks=(13, None))
    assert all(isinstance(s, RunSummary) for s in summaries)


def test_a_run_that_diverges_stops_its_summary_and_not_the_others():
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 6.0})
    wild = sc.with_overrides({"law.kf": 40.0, "comms.latency_own": 0.3})  # gone at 1.64 s
    summaries = _check([sc, wild, sc.with_seed(5)], chunks=(3, None))
    assert [s.diverged for s in summaries] == [False, True, False]
    assert summaries[1].metrics["diverged_at_s"] < 6.0


def test_world_contacts_and_clearance_over_chunks_and_worlds():
    # a door narrower than the team (contacts with the wall) next to the paper's door: two
    # worlds in one kernel call
    sc = fl.get_scenario("door-crossing")  # the whole crossing (the wall is 20 m ahead)
    narrow = sc.with_overrides({"world.walls.1.doors.1.width": 1.0, "plan": []})
    summaries = _check([sc, narrow], chunks=(777, None))
    assert summaries[0].metrics["world_collisions"] == 0
    assert summaries[1].metrics["world_collisions"] > 0
    assert summaries[1].metrics["min_clearance_m"] < 0.0 < summaries[0].metrics["min_clearance_m"]


def test_saturation_per_team_when_teams_have_their_own_limits():
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 5.0})
    teams = [sc, sc.with_overrides({"limits.force": 3.0}), sc.with_overrides({"limits.force": 1.0})]
    summaries = _check(teams, chunks=(9,))
    fractions = [s.metrics["saturated_fraction"] for s in summaries]
    assert fractions[0] == 0.0 < fractions[1] < fractions[2]


def test_runs_it_cannot_follow_chunk_by_chunk_come_back_whole():
    big = fl.get_scenario("large-team").with_overrides({"integration.duration": 0.5})
    events = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 2.0, "events": [{"at": 1.0, "set": {"law.kf": 2.0}}]}
    )
    plain = fl.get_scenario("line-forward").with_overrides({"integration.duration": 2.0})
    summaries = summarize_batch([big, events, plain])
    assert [type(s) for s in summaries] == [TeamRun, type(simulate_batch([events])[0]), RunSummary]
    for scenario, summary in zip([big, events, plain], summaries, strict=True):
        assert _same(summary.team_metrics(), fl.simulate(scenario).team_metrics())


@pytest.mark.parametrize("bad", [0, -3, True, 2.0])
def test_a_chunk_size_that_is_not_a_whole_number_of_rows_is_refused(bad):
    with pytest.raises(ConfigError, match="chunk_rows"):
        summarize_batch(["line-forward"], chunk_rows=bad)


def test_the_accumulator_over_random_chunks_is_team_metrics():
    rng = np.random.default_rng(4)
    rows, n = 60, 4
    t = np.arange(rows) * 0.1
    frame = rng.normal(size=(rows, 9))
    log = rng.normal(size=(rows, n, 19))
    log[17, 2, 5] = np.nan  # a non-finite value: the first bad row
    log[30:, 1, 13] = np.nan  # robot 2 leaves the formation (no slot) and stops
    log[30:, 1, 5] = 0.0
    radius = np.full(n, 0.6)  # contacts come and go
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    clearance = rng.normal(size=(rows, n))
    whole = team_metrics(t, log, frame, radius, edges, clearance=clearance)
    for cut in ([], [1], [17, 18], [5, 29, 30, 59], list(range(1, rows))):
        acc = TeamAccumulator(rows, n, edges, pairs=True)
        for a, b in zip([0, *cut], [*cut, rows], strict=True):
            acc.add(log[a:b], t, frame[:, 6], radius, clearance[a:b])
        assert _same(acc.result(t, frame), whole), cut
    assert whole["collisions"] > 0 and whole["world_collisions"] > 0 and whole["diverged"]


def test_with_seed_is_with_overrides_of_the_seed():
    sc = fl.get_scenario("door-crossing")
    seeded = sc.with_seed(11)
    assert seeded == sc.with_overrides({"seed": 11})
    drawn = seeded.compile().state0
    assert np.array_equal(drawn, sc.with_overrides({"seed": 11}).compile().state0)
    assert not np.array_equal(drawn, sc.compile().state0)  # drawn anew
    assert sc.seed != 11  # the original is unchanged
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ConfigError, match="seed"):
            sc.with_seed(bad)


# ---------------------------------------------------------------- teams side by side in lanes


def _in_lanes(scenarios) -> bool:
    """Whether the batch runs in lanes (formationlab.lanes), where the kernel sums the
    metrics itself (formationlab.lane_metrics)."""
    inputs = engine_inputs([prepare(sc) for sc in scenarios])
    return kernel_for(inputs, start_carry(inputs)) == "lanes"


def _seeds(sc, k=9):
    # nine teams: a group of 16 lanes with seven padding lanes
    return [sc.with_seed(sc.seed + s) for s in range(k)]


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
def test_teams_in_lanes_sum_their_metrics_as_their_whole_logs(law):
    sc = fl.get_scenario("door-crossing").with_overrides({"law": {"name": law}})
    teams = _seeds(sc.with_overrides({"integration.duration": 30.0}))
    assert _in_lanes(teams)
    summaries = _check(teams, chunks=(1, 13, None))
    assert all(isinstance(s, RunSummary) for s in summaries)
    assert all(s.metrics["min_clearance_m"] is not None for s in summaries)


@pytest.mark.parametrize("name", [n for n in scenario_names() if n != "large-team"])
def test_every_catalogue_scenario_in_lanes_sums_as_its_whole_log(name):
    sc = fl.get_scenario(name)
    teams = _seeds(sc.with_overrides({"integration.duration": min(sc.integration.duration, 4.0)}))
    summaries = _check(teams, chunks=(13, None))
    assert all(isinstance(s, RunSummary) for s in summaries)


def test_a_team_in_lanes_that_diverges_stops_its_sums_and_not_the_others():
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 8.0})
    teams = _seeds(sc)
    teams[4] = teams[4].with_overrides({"law.kf": 400.0, "integration.control_period": 0.2})
    assert _in_lanes(teams)
    summaries = _check(teams, chunks=(3, None))
    assert [s.diverged for s in summaries] == [k == 4 for k in range(9)]


def test_contacts_limits_and_a_large_team_in_lanes():
    sc = fl.get_scenario("door-crossing")
    narrow = sc.with_overrides({"world.walls.1.doors.1.width": 1.0, "plan": []})
    tight = sc.with_overrides({"limits.force": 2.0, "limits.torque": 0.5})
    teams = [sc, narrow, tight, *_seeds(sc, 6)]
    assert _in_lanes(teams)
    summaries = _check(teams, chunks=(777, None))
    plain, wall, limited = (summaries[k].metrics for k in range(3))
    assert wall["world_collisions"] > 0 == plain["world_collisions"]
    assert limited["saturated_fraction"] > 0.0 == plain["saturated_fraction"]
    # twelve robots on a ring of twelve edges: the pairwise sums of NumPy over eight terms
    twelve = fl.get_scenario("line-forward").with_overrides(
        {"robots": [{"radius": 0.3}] * 12, "integration.duration": 3.0, "formation.spacing": 0.7}
    )
    teams = _seeds(twelve)
    assert _in_lanes(teams)
    summaries = _check(teams, chunks=(11, None))
    assert sum(s.metrics["collisions"] for s in summaries) > 0

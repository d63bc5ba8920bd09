"""Timed events change a running simulation at the control tick they name: the run before it is
untouched, the change acts from that tick on, the firing times are recorded and kept by the
files, and a field that cannot change mid-run is refused before anything runs."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import formationlab as fl
from formationlab.cli import app
from formationlab.engine import run_engine
from formationlab.simulation import engine_inputs

BASE = {"robots": {"count": 4}, "initial": {"offset": [0.4, -0.2]},
        "comms": {"latency_neighbour": 0.03, "loss": 0.1}, "noise": {"position": 0.002},
        "integration": {"duration": 8.0}}  # fmt: skip


def scenario(*events) -> fl.Scenario:
    return fl.parse_scenario({**BASE, "events": list(events)})


def test_before_the_event_nothing_changes_and_from_its_tick_the_new_gain_acts():
    plain = fl.simulate(scenario())
    changed = fl.simulate(scenario({"at": 3.0, "set": {"law.kf": 2.0, "law.kg": 3.0}}))
    assert changed.event_times == [3.0]
    fire = int(np.searchsorted(changed.t, 3.0))
    np.testing.assert_array_equal(changed.log[:fire], plain.log[:fire])  # the state at 3.0 too
    assert not np.array_equal(changed.log[fire, :, 7:9], plain.log[fire, :, 7:9])  # ν differs
    # the same, built by hand from the engine: run to the tick, swap the gains, resume
    base = scenario().compile()
    new = base.with_overrides({"law.kf": 2.0, "law.kg": 3.0})
    first = run_engine(engine_inputs([base]), ticks=300)
    rest = run_engine(engine_inputs([new]), carry=first.carry)
    np.testing.assert_array_equal(np.concatenate([first.log, rest.log], axis=1)[0], changed.log)


def test_an_event_acts_at_the_first_tick_at_or_after_its_time():
    res = fl.simulate(scenario({"at": 2.0049, "set": {"comms.loss": 0.5}},
                               {"at": 1.0, "set": {"noise.position": 0.0}}))  # fmt: skip
    # in time order: 1.0 is a tick, 2.0049 acts at the next tick, 2.01 s
    assert res.event_times == [1.0, pytest.approx(2.01, abs=1e-12)]


def test_a_new_control_period_and_a_new_latency_take_over_mid_run():
    res = fl.simulate(scenario(
        {"at": 2.0, "set": {"integration.control_period": 0.02}},
        {"at": 4.0, "set": {"comms.latency_own": 0.1, "comms.latency_neighbour": 0.15}},
    ))  # fmt: skip
    steps = np.diff(res.t)
    assert np.allclose(steps[res.t[1:] <= 2.0], 0.01)
    assert np.allclose(steps[res.t[:-1] >= 2.0], 0.02)
    assert res.t[-1] == pytest.approx(8.0) and res.event_times == [2.0, 4.0]
    assert res.metrics()["team"]["final_error_m"] < 0.05


def test_events_survive_save_and_load_and_a_batch(tmp_path):
    sc = scenario({"at": 3.0, "set": {"law.kf": 1.5}})
    alone = fl.simulate(sc)
    again = fl.SimulationResult.load(alone.save(tmp_path / "run"))
    assert again == alone and again.event_times == [3.0]
    others = [fl.parse_scenario({**BASE, "seed": s}) for s in (1, 2)]
    batch = fl.simulate_batch([others[0], sc, others[1]])
    assert batch[1] == alone
    # the saved scenario.yaml has the events: running it again gives the same files
    rerun = fl.simulate(fl.load_scenario(tmp_path / "run" / "scenario.yaml"))
    assert rerun == alone


def test_a_diverged_team_reports_the_events_it_never_reached():
    sc = fl.parse_scenario({**BASE, "comms": {"latency_own": 0.5, "latency_neighbour": 0.5},
                            "metrics": {"divergence_threshold": 2.0},
                            "integration": {"duration": 40.0},
                            "events": [{"at": 1.0, "set": {"law.kf": 0.6}},
                                       {"at": 39.0, "set": {"law.kf": 0.1}}]})  # fmt: skip
    res = fl.simulate(sc)
    assert res.diverged and res.event_times == [1.0, None]


@pytest.mark.parametrize(
    ("path", "value", "needle"),
    [
        ("robots.count", 8, "the number of robots, the topology"),
        ("topology", "chain", "a run-time field"),
        ("integration.dt", 0.002, "a run-time field"),
        ("law.name", "saturated", "the law or robot model cannot change mid-run"),
        ("motion.cruise_speed", 1.0, "a run-time field"),
        ("law.kgg", 1.0, "did you mean 'kg'"),
        ("law.kg", -1.0, "a gain > 0"),
    ],
)
def test_a_field_that_cannot_change_mid_run_is_refused_before_running(tmp_path, path, value,
                                                                      needle):  # fmt: skip
    with pytest.raises(fl.ConfigError, match=r"events\[1\]\.set") as info:
        scenario({"at": 1.0, "set": {path: value}})
    assert needle in str(info.value)
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"events:\n  - {{at: 1.0, set: {{{path}: {value}}}}}\n", encoding="utf-8")
    res = CliRunner().invoke(app, ["run", str(bad), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_events_are_documented_with_the_other_fields():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text("utf-8")
    assert "`events[k].at`" in text and "`events[k].set`" in text


def test_every_segment_follows_the_base_reference():
    """The motion is fixed for a run: after a new control period the logged desired slots and
    frame are still the base reference's, row by row."""
    sc = scenario({"at": 2.0, "set": {"integration.control_period": 0.02}})
    res = fl.simulate(sc)
    frame = sc.compile().frame
    steps = np.rint(res.t / sc.integration.dt).astype(int)
    np.testing.assert_array_equal(res.frame, frame[steps])
    plain = fl.simulate(scenario())
    common = np.isin(plain.t, res.t)  # the ticks both runs have: the same desired slots
    np.testing.assert_array_equal(
        res.log[np.isin(res.t, plain.t), :, 13:15], plain.log[common, :, 13:15]
    )

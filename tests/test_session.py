"""The live session the dashboard drives (no web code): advancing in any steps equals one run,
changes act at the next tick and are recorded as events, saving reproduces the session on the
command line bit for bit, a change that cannot act mid-run restarts cleanly."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import formationlab as fl
from formationlab.cli import app
from formationlab.metrics import formation_error
from formationlab.session import MAX_PINS, Session

LIVE = {"integration.duration": 12.0, "comms.latency_neighbour": 0.04, "comms.loss": 0.1,
        "noise.position": 0.003}  # fmt: skip


def door() -> fl.Scenario:
    return fl.get_scenario("door-crossing").with_overrides(LIVE)


def _live_rows(session: Session) -> list[np.ndarray]:
    """The rows each ``session.advance`` returns from now on, kept as they come (the session
    itself keeps no log: ``logged()`` and ``result()`` run it again)."""
    rows = []
    advance = session.advance

    def keep(ticks: int = 1):
        chunk = advance(ticks)
        rows.append(chunk.log)
        return chunk

    session.advance = keep
    return rows


def test_advancing_in_steps_equals_one_run():
    sc = door()
    session = Session(sc)
    for ticks in (1, 1, 7, 50, 333, 10_000):
        session.advance(ticks)
    assert session.finished
    np.testing.assert_array_equal(session.result().log, fl.simulate(sc).log)


@pytest.mark.parametrize("buffers", [1, 2])
def test_chunks_logged_into_reused_buffers_are_the_run_s_rows(buffers, monkeypatch):
    # large chunks have their metrics summed in the session's thread beside the next chunk:
    # one buffer (the next chunk waits for the sum before it writes) or two in turn; each sum
    # made slow here, so that a chunk that did not wait would overwrite rows being summed
    import time

    from formationlab.summaries import RunningMetrics

    sc = fl.get_scenario("large-team").with_overrides({"integration.duration": 3.0})
    fresh = Session(sc)
    add = RunningMetrics.add

    def slow(self, *args, **kwargs):
        time.sleep(0.02)
        add(self, *args, **kwargs)

    monkeypatch.setattr(RunningMetrics, "add", slow)
    reused = Session(sc)
    pool = [np.full((40, sc.n_robots, 19), -7.0) for _ in range(buffers)]
    for k, ticks in enumerate((1, 9, 10, 155, 200, 50, 1_000)):  # every 10th tick logged
        buffer = pool[k % buffers]
        a, b = fresh.advance(ticks), reused.advance(ticks, out=buffer)
        assert np.shares_memory(b.log, buffer) or len(b.t) == 0
        assert a.log.tobytes() == b.log.tobytes() and np.array_equal(a.t, b.t)
        if k % 3 == 2:  # read while a sum may be under way: it waits for it
            assert reused.team_metrics() == fresh.team_metrics()
    assert reused.finished and reused.team_metrics() == fresh.team_metrics()
    assert np.array_equal(reused.pin().error, fresh.pin().error)
    np.testing.assert_array_equal(reused.result().log, fl.simulate(sc).log)


@pytest.mark.parametrize(
    "out, expected",
    [
        (np.empty((3, 5, 19)), "(≥ 10, 5, 19)"),  # too few rows for 10 ticks
        (np.empty((10, 4, 19)), "(≥ 10, 5, 19)"),  # another team's shape
        (np.empty((10, 5, 19), dtype=np.float32), "float64"),
        (np.empty((10, 19, 5)).transpose(0, 2, 1), "C-ordered"),
        ([[0.0]], "float64 array"),
    ],
)
def test_a_buffer_that_cannot_take_the_rows_is_refused_and_nothing_runs(out, expected):
    session = Session("line-forward")
    with pytest.raises(fl.ConfigError) as err:
        session.advance(10, out=out)
    assert err.value.field == "out" and expected in str(err.value)
    assert session.tick == 0


@pytest.mark.parametrize("model", ["unicycle", "double_integrator"])
def test_the_pose_between_logged_rows_is_the_row_a_run_logging_every_tick_has_there(model):
    """What the page draws at every tick: the team where it stands, though the scenario logs
    every 10th tick — the body and hand columns a run logging every tick logs there, bit for
    bit; a robot that has vanished is NaN from the tick it went, not from the next row."""
    sc = fl.get_scenario("wedge-forward").with_overrides(
        {"model.name": model, "integration.duration": 3.0,
         "events": [{"at": 0.5, "robot": 2, "fails": "vanish"}]}
    )  # fmt: skip
    every_tick = Session(sc.with_overrides({"integration.log_every": 1}))
    sparse = Session(sc.with_overrides({"integration.log_every": 10}))
    rows = every_tick.advance(300).log
    for tick in (0, 3, 10, 47, 50, 51, 299):
        if tick > sparse.tick:
            sparse.advance(tick - sparse.tick)
        pose = sparse.pose()
        assert pose.t == pytest.approx(tick * 0.01)
        np.testing.assert_array_equal(pose.body, rows[tick, :, :5])
        np.testing.assert_array_equal(pose.hand, rows[tick, :, 9:11])
    assert np.isnan(sparse.pose().body[1]).all() and np.isfinite(sparse.pose().body[0]).all()


def test_an_ended_run_s_pose_is_its_last_row():
    sc = door().with_overrides({"integration.duration": 1.0})
    session = Session(sc)
    session.advance(1_000)
    assert session.finished
    last = session.logged()
    pose = session.pose()
    assert pose.t == last.t[-1] == pytest.approx(1.0)
    np.testing.assert_array_equal(pose.body, last.log[-1, :, :5])


@pytest.mark.parametrize("law", fl.law_names())
def test_a_changed_gain_reaches_the_kernel_at_the_next_tick(law):
    sc = door().with_overrides({"law.name": law})
    plain, session = Session(sc), Session(sc)
    plain.advance(400)
    session.advance(400)
    gain = fl.get_law(law).tunable_gains()[-1]
    change = session.set(f"law.{gain}", 2.5 * sc.law.gains()[gain])
    assert not change.restarted and change.at == pytest.approx(4.0)
    a, b = plain.advance(3), session.advance(3)
    np.testing.assert_array_equal(a.log[0, :, :5], b.log[0, :, :5])  # the state at t = 4 s
    assert not np.array_equal(a.log[0, :, 7:9], b.log[0, :, 7:9])  # ν computed with the new gain


def test_save_then_the_command_line_reproduces_the_session(tmp_path):
    session = Session(door())
    live = _live_rows(session)
    session.advance(250)
    session.set("law.kf", 1.5)
    session.set("comms.latency_own", 0.05)  # same tick: one event
    session.advance(300)
    session.set("formation.spacing", 1.8)
    session.set("integration.control_period", 0.02)
    session.advance(10_000)
    data = session.scenario_data()
    assert [e["at"] for e in data["events"]] == [pytest.approx(2.5), pytest.approx(5.5)]
    path = tmp_path / "saved.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    res = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "run"), "-q",
                                   "--no-plots"])  # fmt: skip
    assert res.exit_code == 0, res.output
    again = fl.SimulationResult.load(tmp_path / "run")
    mine = session.result()
    np.testing.assert_array_equal(again.log, mine.log)
    np.testing.assert_array_equal(again.log, np.concatenate(live))  # what the page was shown
    np.testing.assert_array_equal(again.t, mine.t)
    assert again.event_times == mine.event_times


def _depth(session: Session) -> int:
    return session._carry.history.shape[1]  # the measurement ring the kernel keeps


@pytest.mark.parametrize("chunk", [7, 400])
def test_a_latency_set_later_reads_the_past_a_run_without_latency_did_not_keep(chunk):
    # Without latency the session keeps only the latest measurement (every physics step's
    # would cost two thirds of the tick); a latency set later must still read what the
    # uninterrupted run with that event reads, noise included.
    over = {"integration.duration": 16.0, "noise.position": 0.003, "noise.heading": 0.002}
    sc = fl.get_scenario("door-crossing").with_overrides(over)
    session = Session(sc)
    live = _live_rows(session)
    assert _depth(session) == 1
    for _ in range(3 * 250 // chunk + 1):  # past HISTORY_S a few times, in small steps
        session.advance(chunk)
    assert 2 <= len(session._marks) <= 3  # those a ring's length back, and the ones after
    session.set("law.kf", 1.5)
    session.advance(40)
    session.set("comms.latency_own", 0.05)
    session.set("comms.loss", 0.1)
    assert _depth(session) > 250  # the whole ring, filled as if kept all along
    session.advance(200)
    session.set("comms.latency_own", 0.0)
    assert _depth(session) == 1
    session.advance(50)
    session.set("comms.latency_neighbour", 0.3)  # back further than the last change
    session.advance(100)
    session.set("comms.latency_neighbour", 0.0)
    session.set("integration.control_period", 0.02)
    session.advance(20)
    session.set("comms.latency_own", 0.07)
    assert len(session.scenario_data()["events"]) == 6
    session.advance(100_000)
    again = fl.simulate(sc.with_overrides({"events": session.scenario_data()["events"]}))
    np.testing.assert_array_equal(again.log, session.result().log)
    np.testing.assert_array_equal(again.log, np.concatenate(live))


def test_the_session_keeps_no_log_and_runs_it_again_bit_for_bit():
    """A long run's session holds a few numbers per row, not its log (a sixth of it for 5
    robots); logged() runs it again through every change and latency, to the rows the
    session gave as it ran, and result() to the run of its saved scenario."""
    import tracemalloc

    sc = fl.get_scenario("wedge-forward").with_overrides(
        {"integration.duration": 400.0, "noise.position": 0.002}
    )
    session = Session(sc)
    live = _live_rows(session)
    session.advance(500)
    session.set("law.kf", 1.5)
    session.advance(333)
    session.set("comms.latency_neighbour", 0.05)
    session.advance(400)
    session.set("comms.latency_neighbour", 0.0)
    session.set("formation.spacing", 1.5)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(6):
        session.advance(6000)
    kept = tracemalloc.get_traced_memory()[0] - before - sum(a.nbytes for a in live[-6:])
    tracemalloc.stop()
    rows = np.concatenate(live)
    log = session.logged()
    np.testing.assert_array_equal(log.log, rows)
    assert log.log.nbytes > 25e6 and kept < log.log.nbytes / 20, (kept, log.log.nbytes)
    mine = session.result()
    again = fl.simulate(sc.with_overrides({"events": session.scenario_data()["events"]}))
    np.testing.assert_array_equal(mine.log, again.log[: len(rows)])
    assert mine.team_metrics()["final_error_m"] == session.team_metrics()["final_error_m"]


def test_a_session_with_a_failure_runs_it_again_to_the_rows_it_gave():
    session = Session(fl.get_scenario("wedge-forward").with_overrides({"noise.heading": 0.002}))
    session.advance(300)
    session.set("law.kg", 1.4)
    session.advance(200)
    session.fail(4, "stop")  # runs again from t = 0 with the failure: the rows so far anew
    live = _live_rows(session)
    live.insert(0, session.logged().log)
    session.advance(700)
    session.set("formation.spacing", 1.5)
    session.advance(900)
    np.testing.assert_array_equal(session.logged().log, np.concatenate(live))
    assert np.isnan(live[-1][-1, 3, 13])  # robot 4 failed: out of the formation


def test_a_latency_taken_away_and_set_again_soon_reads_the_ring_kept_before():
    # loaded with a latency (the whole ring), set to none (the ring kept as the first mark),
    # then a latency again within a ring's length: the past comes from the ring kept
    sc = door()
    session = Session(sc)
    assert _depth(session) > 1
    session.advance(300)
    session.set("comms.latency_neighbour", 0.0)
    assert _depth(session) == 1
    session.advance(10)  # 0.1 s: the latency below reads 0.1 s from before the change
    session.set("comms.latency_own", 0.2)
    session.advance(200)
    session.set("comms.latency_own", 0.0)
    session.advance(400)
    session.set("comms.latency_neighbour", 0.1)
    session.advance(100_000)
    again = fl.simulate(sc.with_overrides({"events": session.scenario_data()["events"]}))
    np.testing.assert_array_equal(again.log, session.result().log)


@pytest.mark.parametrize(
    "name, over, steps",
    [
        # a world (clearances), actuator limits (saturation), a shorter control period than
        # the loaded one (more rows than the session made room for)
        ("door-crossing", {"integration.duration": 12.0, "limits.force": 2.0}, "period"),
        ("line-forward", {"integration.duration": 6.0}, "diverge"),
        ("wedge-forward", {"integration.duration": 8.0}, "fail"),
        # an actuator limit set while it runs: the rows from then on judged by it
        ("door-crossing", {"integration.duration": 12.0}, "limit"),
        # more robots than the dense pair scan's limit of the whole-log metrics (KD-tree)
        ("large-team", {"integration.duration": 1.5}, "plain"),
    ],
)
def test_the_running_team_metrics_are_the_whole_log_s(name, over, steps):
    session = Session(fl.get_scenario(name).with_overrides(over))
    for k, ticks in enumerate((1, 5, 90, 13, 40, 200, 700, 10_000)):
        session.advance(ticks)
        if k == 2 and steps == "period":
            session.set("integration.control_period", 0.005)
        if k == 2 and steps == "diverge":
            session.set("comms.latency_own", 0.6)
            session.set("comms.latency_neighbour", 0.6)
            session.set("law.kf", 6.0)
        if k == 3 and steps == "fail":
            session.fail(2)
        if k == 2 and steps == "limit":
            session.set("limits.force", 2.0)
        assert session.team_metrics() == session.result().team_metrics()
    team = session.team_metrics()
    assert session.finished
    if steps == "period":
        assert session._rows.n > fl.get_scenario(name).with_overrides(over).compile().timing.n_rows
        assert team["saturated_fraction"] > 0 and team["min_clearance_m"] is not None
    assert team["diverged"] == (steps == "diverge")
    if steps == "limit":
        saved = fl.simulate(fl.get_scenario(name).with_overrides(
            {**over, "events": session.scenario_data()["events"]}))  # fmt: skip
        cut = saved.saturated()
        assert not cut[saved.t < 0.96].any() and cut[saved.t >= 0.96].any()  # set at t = 0.96
        assert team == saved.team_metrics() and team["saturated_fraction"] > 0


def test_a_field_fixed_for_a_run_restarts_the_session_with_it():
    session = Session(door())
    session.advance(100)
    session.set("law.kf", 0.9)
    change = session.set("robots.count", 6)
    assert change.restarted and session.tick == 0 and session.scenario.n_robots == 6
    assert session.scenario.law.gains()["kf"] == 0.9  # the changes made so far are kept
    assert session.scenario_data()["events"] == []
    assert session.advance(5).log.shape[1] == 6


def test_a_bad_value_changes_nothing():
    session = Session(door())
    session.advance(10)
    before = session.scenario_data()
    with pytest.raises(fl.ConfigError, match="a gain > 0"):
        session.set("law.kg", -1.0)
    with pytest.raises(fl.ConfigError, match="did you mean 'kf'"):
        session.set("law.kff", 1.0)
    with pytest.raises(fl.ConfigError, match="in a live session"):
        session.set("comms.latency_own", 5.0)
    assert session.scenario_data() == before


def test_the_verdict_follows_the_setting():
    session = Session(fl.get_scenario("line-forward"))
    assert session.verdict().verdict == "converges"
    session.set("comms.latency_own", 0.5)
    session.set("comms.latency_neighbour", 0.5)
    assert session.verdict().verdict == "diverges"


def test_pins_keep_the_last_four_runs():
    session = Session(fl.get_scenario("line-forward"))
    for k in range(MAX_PINS + 2):
        session.advance(10)
        session.pin(f"p{k}")
    assert [p.label for p in session.pins] == [f"p{k}" for k in range(2, MAX_PINS + 2)]
    pin = session.pins[-1]
    assert pin.t.shape == pin.error.shape == (60,)
    # the formation error the metrics read by row, as the log's
    np.testing.assert_array_equal(pin.error, formation_error(session.logged().log))
    np.testing.assert_array_equal(pin.t, session.logged().t)


def test_reset_goes_back_to_the_start():
    session = Session(door())
    first = session.advance(50)
    session.set("law.kf", 2.0)
    session.reset()
    assert session.tick == 0 and session.scenario_data()["events"] == []
    np.testing.assert_array_equal(session.advance(50).log, first.log)


@pytest.mark.parametrize("law", fl.law_names())
def test_every_law_s_gains_appear_as_controls_and_a_control_change_runs(law):
    from formationlab.session import controls

    sc = fl.get_scenario("line-forward").with_overrides({"law.name": law})
    found = {c.path: c for c in controls(sc)}
    law_def = fl.get_law(law)
    scalar = [g.name for g in law_def.gains if not hasattr(sc.law.gains()[g.name], "shape")]
    assert {f"law.{g}" for g in scalar} <= set(found)
    for name in scalar:
        control = found[f"law.{name}"]
        assert control.kind == "number" and control.live and control.doc
    # every live numeric control can be set to a valid value of its own and the session runs
    session = Session(sc)
    session.advance(5)
    for control in found.values():
        if control.kind == "number" and control.live and control.value is not None:
            session.set(control.path, control.value * 1.1 if control.value else 0.01)
    assert session.advance(20).log.size != 0
    assert found["law.name"].choices == tuple(fl.law_names()) and not found["law.name"].live


def test_controls_follow_the_robot_model():
    from formationlab.session import controls

    sc = fl.get_scenario("line-forward").with_overrides({"model.name": "diff_drive"})
    paths = {c.path for c in controls(sc)}
    assert {"model.wheel_radius", "model.track", "model.wheel_torque_max"} <= paths
    assert "model.wheel_radius" not in {c.path for c in controls(fl.get_scenario("line-forward"))}


def test_a_diverged_run_stops_where_it_diverged_and_a_change_then_runs_it_again():
    session = Session(door())
    session.advance(100)
    for path, value in (("comms.latency_own", 0.25), ("comms.latency_neighbour", 0.25),
                        ("law.kf", 4.0)):  # fmt: skip
        session.set(path, value)
    assert session.diverged_at is None
    session.advance(20_000)  # one call runs past the divergence to the end of the run
    assert session.diverged and session.finished
    again = fl.simulate(door().with_overrides({"events": session.scenario_data()["events"]}))
    assert again.diverged and session.diverged_at == pytest.approx(again.diverged_at, abs=1e-12)
    assert 1.0 < session.diverged_at < session.time  # not the time the kernel call ran to
    change = session.set("law.kf", 1.0)  # nothing is left to run: again from t = 0, with it
    assert change.restarted and session.tick == 0 and not session.finished
    assert session.scenario.law.gains()["kf"] == 1.0
    assert session.scenario.comms.latency_own == 0.25  # the setting in force is kept
    assert session.scenario_data()["events"] == []

"""The page's policies without a browser: flow control, what a frame carries, series rows."""

from __future__ import annotations

import pickle
import time

import numpy as np
import pytest

from formationlab.dashboard.app import IN_FLIGHT, RESEND_S, DashboardApp
from formationlab.metrics import formation_error
from formationlab.session import Chunk


def _playing(app: DashboardApp) -> None:
    app.playing = True  # no server here: frames are called by hand
    app._last_wall = time.perf_counter()


def test_frames_wait_for_the_browser_but_the_simulation_does_not(tmp_path):
    app = DashboardApp("line-forward", workdir=tmp_path)
    _playing(app)
    start = time.perf_counter()
    for _ in range(8):  # well within RESEND_S: the browser has painted nothing
        time.sleep(0.02)
        app.frame()
    assert time.perf_counter() - start < RESEND_S
    assert app._sent == IN_FLIGHT  # two frames out, then nothing until the browser answers
    t_held = app.session.time
    assert t_held > 0.1  # ... while the team went on moving at 1x
    app.painted.seq = app._sent  # the browser reports it painted them
    time.sleep(0.02)
    app.frame()
    assert app._sent == IN_FLIGHT + 1
    assert app.robot_src.data["seq"][0] == IN_FLIGHT + 1
    shown_t = app.err_src.data["t"][-1]
    assert shown_t == pytest.approx(app.session.time - 0.01)  # the newest row is drawn


def test_a_silent_browser_still_gets_a_frame_every_resend_period(tmp_path):
    app = DashboardApp("line-forward", workdir=tmp_path)
    _playing(app)
    for _ in range(3):
        time.sleep(0.01)
        app.frame()
    sent = app._sent
    time.sleep(RESEND_S + 0.05)
    app.frame()
    assert app._sent == sent + 1


def test_a_frame_says_how_many_changes_it_includes(tmp_path):
    app = DashboardApp("line-forward", workdir=tmp_path)
    app.step()
    assert app.robot_src.data["gen"][0] == 0
    app.change("law.kf", 1.0)
    app.change("comms.latency_own", 0.05)
    app.step()
    assert app.robot_src.data["gen"][0] == 2
    assert "predicted: converges" in app.verdict.object  # no live page: computed at once
    assert "T* = " in app.verdict.object and "(now 0.05 s)" in app.verdict.object


def test_the_series_take_evenly_spaced_rows_of_all_chunks_and_the_newest(tmp_path):
    app = DashboardApp("line-forward", workdir=tmp_path)
    a, b = app.session.advance(10), app.session.advance(10)
    before = len(app.err_src.data["t"])
    app._stream_series([a, b], points=3)
    t = np.array(app.err_src.data["t"][before:])
    whole = Chunk(np.concatenate([a.t, b.t]), np.concatenate([a.log, b.log]), np.empty((0, 9)))
    np.testing.assert_array_equal(t, whole.t[[0, 10, 19]])
    e = np.array(app.err_src.data["e"][before:])
    np.testing.assert_allclose(e, np.maximum(formation_error(whole.log[[0, 10, 19]]), 1e-12))


def test_as_fast_as_possible_logs_into_one_buffer_and_the_series_show_the_run_s_rows(tmp_path):
    app = DashboardApp("line-forward", workdir=tmp_path)
    _playing(app)
    app.speed = None
    before = len(app.err_src.data["t"])
    app._run_for(0.05)  # chunks of 50, 100, 200, … ticks through one buffer, to the end
    assert app.session.finished and app._scratch is not None
    assert len(app._pending) > 3  # a few rows of each chunk, copied
    app._send(force=True)
    whole = app.session.logged()
    t = np.array(app.err_src.data["t"][before:])
    rows = np.searchsorted(whole.t, t)
    np.testing.assert_array_equal(whole.t[rows], t)
    e = np.array(app.err_src.data["e"][before:])
    np.testing.assert_array_equal(e, np.maximum(formation_error(whole.log[rows]), 1e-12))
    assert t[-1] == whole.t[-1] and len(t) == 3
    np.testing.assert_array_equal(app._last_row, whole.log[-1])
    app.pause()
    assert app._scratch is None  # not kept while nothing runs


def test_a_scenario_travels_to_a_worker_without_its_compiled_form():
    import formationlab as fl

    sc = fl.get_scenario("door-crossing")
    sc.compile()
    data = pickle.dumps(sc)
    assert len(data) < 20_000  # the compiled form (a 60 s frame table: 4 MB) stays behind
    back = pickle.loads(data)
    assert back == sc and back._compiled is None
    np.testing.assert_array_equal(back.compile().frame, sc.compile().frame)


def test_a_series_update_due_after_the_team_was_drawn_still_has_its_rows(tmp_path):
    """At a slow speed a frame can take no tick: the series (due 0.1 s after their last update)
    then flush rows whose team was drawn by an earlier frame."""
    from formationlab.dashboard.app import SERIES_S

    app = DashboardApp("line-forward", workdir=tmp_path)
    _playing(app)
    app._take(app.session.advance(3))
    app._series_at = time.perf_counter()  # series just updated: not due
    app._send()  # the team is drawn, the rows wait for the series
    assert not app._moved and app._pending
    time.sleep(SERIES_S + 0.01)
    app._send()  # nothing new simulated, the series are due
    assert not app._pending
    assert app.err_src.data["t"][-1] == pytest.approx(app.session.time - 0.01)
    assert [len(x) for x in app.trail_src.data["xs"]] == [1] * 5  # a point per trail


def test_the_verdict_comes_first_then_what_is_responsible_then_the_bounds():
    """The verdict pane's parts, computed one after the other beside the frames: the verdict
    alone first (fast for a large team), the suspects only for a setting that does not
    converge well, the searched critical values last."""
    import formationlab as fl
    from formationlab.dashboard.app import (
        VERDICT_STAGES,
        _bounds_text,
        _loss_text,
        _responsible_text,
        _verdict_text,
    )

    assert (_verdict_text, _responsible_text, _bounds_text, _loss_text) == VERDICT_STAGES
    bad = fl.get_scenario("line-forward").with_overrides(
        {"comms.latency_own": 0.25, "comms.latency_neighbour": 0.25, "law.kf": 4.0}
    )
    first = _verdict_text(bad)
    assert first.startswith("**predicted: diverges**") and "responsible" not in first
    second = _responsible_text(pickle.loads(pickle.dumps(bad)))  # as the process gets it
    assert "without the latency: converges" in second
    assert second.endswith("**responsible: latency**")
    assert "critical:** T*: none converges · τ* = " in _bounds_text(bad)
    good = fl.get_scenario("line-forward")
    assert _verdict_text(good).startswith("**predicted: converges**")
    assert _responsible_text(good) == ""
    # under packet loss, last: its mean-square stability (empty without loss)
    assert _loss_text(good) == ""
    needy = good.with_overrides({"law.kg": 0.15, "law.dg": 0.2, "law.kf": 3.2, "law.df": 0.2,
                                 "integration.control_period": 0.1, "comms.loss": 0.5})  # fmt: skip
    assert "0.5 packet loss (mean square):** **diverges**" in _loss_text(needy)
    assert "stable, RMS error" in _loss_text(needy.with_overrides({"comms.loss": 0.2}))


def test_a_diverged_run_shows_where_it_stopped_and_a_change_then_runs_it_again(tmp_path):
    app = DashboardApp("door-crossing", workdir=tmp_path)
    app.session.advance(100)
    for path, value in (("comms.latency_own", 0.25), ("comms.latency_neighbour", 0.25),
                        ("law.kf", 4.0)):  # fmt: skip
        app.change(path, value)
    _playing(app)
    app._take(app.session.advance(20_000))  # a fast frame: past the divergence to the end
    app.frame()
    assert not app.playing and app.session.diverged
    at = app.session.diverged_at
    assert f"t = {at:.2f} s" in app.status.object and "diverged" in app.status.object
    assert f"tick {round(at / 0.01)} " in app.status.object and 1.0 < at < 90.0
    app.change("law.kf", 1.0)
    assert "the run had ended: restarted at t = 0 with law.kf = 1.0" in app.message.object
    assert app.session.tick == 0 and app.session.scenario.comms.latency_own == 0.25


def test_knocking_out_a_robot_keeps_what_ran_and_the_others_close_ranks(tmp_path):
    app = DashboardApp("wedge-forward", workdir=tmp_path)
    assert app.victim.options == [1, 2, 3, 4, 5] and app.victim.value == 5
    app._take(app.session.advance(1000))
    shown = app.session.logged().log.copy()
    app.fail(3, "stop")
    assert "robot 3 stops at t = 10 s: the others find out from its silence" in app.message.object
    assert np.array_equal(app.session.logged().log, shown)
    app.step()
    assert app.robot_src.data["gen"][0] == 1  # the frame after it knows of the failure
    assert len(app.edge_src.data["x0"]) == len(app.edges) - 2  # robot 3's two ring links go
    app._take(app.session.advance(1500))
    (row,) = app.session.result().metrics()["failures"]
    assert row["robot"] == 3 and row["time_to_reform_s"] < 9.0 and row["min_separation_m"] > 0
    app.fail(3, "vanish")  # a robot fails once: said on the page, nothing changes
    assert "error: events[2].robot" in app.message.object
    assert len(app.session.scenario_data()["events"]) == 1


def _live_page():
    """A Bokeh document with a session context, as the server's pages have."""
    from types import SimpleNamespace

    from bokeh.document import Document

    doc = Document()
    live = SimpleNamespace(request=SimpleNamespace(arguments={}, cookies={}, headers={}))
    doc._session_context = lambda: live
    return doc


class _Held:
    """An executor whose jobs wait until the test runs them (the predictor's processes)."""

    def __init__(self):
        self.jobs = []

    def submit(self, fn, *args):
        from concurrent.futures import Future

        future = Future()
        self.jobs.append((fn, args, future))
        return future

    def start(self, k):
        """Job k is under way (a worker took it): it can no longer be cancelled."""
        assert self.jobs[k][2].set_running_or_notify_cancel()

    def run(self, doc, k):
        fn, args, future = self.jobs[k]
        if not future.running():
            self.start(k)
        future.set_result(fn(*args))
        for callback in list(doc.session_callbacks):  # what the server's next tick runs
            doc.remove_next_tick_callback(callback)
            callback.callback()


def test_changes_while_a_verdict_is_computed_ask_for_the_newest_only(tmp_path):
    """A dragged slider asks for a verdict at each step: while one is in the predictor,
    the others wait, and only the newest setting is predicted next (each costs a 200-robot
    team ~0.5 s of a core); the T*/τ* search in its own process holds nothing back."""
    from panel.io.state import set_curdoc

    doc = _live_page()
    verdicts, searches = _Held(), _Held()
    with set_curdoc(doc):
        app = DashboardApp("line-forward", workdir=tmp_path, predictor=verdicts,
                           searcher=searches)  # fmt: skip
        assert len(verdicts.jobs) == 1 and "predicting" in app.verdict.object
        for k in range(5):  # five changes while the first verdict is computed
            app.change("law.kf", 1.0 + 0.1 * k)
        assert len(verdicts.jobs) == 1
        verdicts.run(doc, 0)  # the first one ends, superseded: the newest goes in
        assert len(verdicts.jobs) == 2 and verdicts.jobs[1][1][0].law.kf == pytest.approx(1.4)
        verdicts.run(doc, 1)  # its verdict, then what is responsible (nothing to say)
        verdicts.run(doc, 2)
        assert "predicted: converges" in app.verdict.object and len(searches.jobs) == 1
        searches.start(0)
        app.change("law.kf", 2.0)  # during the search: predicted at once
        assert len(verdicts.jobs) == 4 and verdicts.jobs[3][1][0].law.kf == 2.0
        searches.run(doc, 0)  # the old search ends, superseded: nothing more is asked
        assert len(verdicts.jobs) == 4 and len(searches.jobs) == 1
        verdicts.run(doc, 3)
        verdicts.run(doc, 4)
        searches.run(doc, 1)
        searches.run(doc, 2)
    assert "predicted: converges" in app.verdict.object and "critical:" in app.verdict.object
    assert not app._predicting


def test_a_newer_setting_drops_the_searches_not_started_for_older_ones(tmp_path):
    """A dragged slider asks for a verdict at every step; the T*/τ* searches (seconds each,
    in the searcher's process) of the settings it passed are dropped unless under way."""
    from panel.io.state import set_curdoc

    from formationlab.dashboard.app import _bounds_text

    doc = _live_page()
    verdicts, searches = _Held(), _Held()
    with set_curdoc(doc):
        app = DashboardApp("line-forward", workdir=tmp_path, predictor=verdicts,
                           searcher=searches)  # fmt: skip
        verdicts.run(doc, 0)  # the page's first verdict, what is responsible, its search
        verdicts.run(doc, 1)
        assert [fn for fn, _, _ in searches.jobs] == [_bounds_text]
        app.change("law.kf", 1.5)  # the first search not started yet: dropped
        verdicts.run(doc, 2)
        verdicts.run(doc, 3)
        first, second = (future for _, _, future in searches.jobs)
        assert first.cancelled() and not second.done()
        searches.start(1)  # under way: a change does not stop it, its answer is superseded
        app.change("law.kf", 1.6)
        assert not second.cancelled()
        searches.run(doc, 1)
        verdicts.run(doc, 4)
        verdicts.run(doc, 5)
        searches.run(doc, 2)  # the newest setting's search, then the loss (nothing: no loss)
        searches.run(doc, 3)
    assert searches.jobs[2][1][0].law.kf == 1.6  # the newest setting was searched
    assert "critical:** T*" in app.verdict.object and not app._predicting

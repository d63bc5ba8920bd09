"""The lanes' tick (formationlab.lanes) computes what the general kernel computes, bit for bit.

``run_engine`` runs a qualifying batch in lanes; each test runs the same inputs again with the
lanes switched off and compares every array the run leaves: final states, logs, switch times,
status, the messages each edge last delivered and the measurement ring.
"""

from __future__ import annotations

import dataclasses

import numba as nb
import numpy as np
import pytest

import formationlab as fl
import formationlab.lanes as lanes
from formationlab.engine import run_engine, start_carry
from formationlab.laws import LAW_SIGNATURE, get_law, register_law
from formationlab.models.unicycle import MAX_PIECE_BEND, MAX_PIECE_TURN
from formationlab.simulation import engine_inputs, prepare

TEAMS = 9  # above MIN_TEAMS, and not a whole number of groups: padding lanes too


def _inputs(scenarios):
    return engine_inputs([prepare(s) for s in scenarios])


def _seeds(scenario, count=TEAMS):
    return [scenario.with_seed(scenario.seed + k) for k in range(count)]


def _general(monkeypatch, inp, **kw):
    with monkeypatch.context() as m:
        m.setattr(lanes, "lanes_apply", lambda *a, **k: False)
        return run_engine(inp, **kw)


def _assert_same(a, b):
    pairs = {
        "state": (a.state, b.state),
        "log": (a.log, b.log),
        "fire_time": (a.fire_time, b.fire_time),
        "status": (a.carry.status, b.carry.status),
        "recv_h": (a.carry.recv_h, b.carry.recv_h),
        "recv_v": (a.carry.recv_v, b.carry.recv_v),
        "history": (a.carry.history, b.carry.history),
        "law_state": (a.carry.law_state, b.carry.law_state),
    }
    for name, (x, y) in pairs.items():
        assert x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), (name, float(np.nanmax(np.abs(x - y))))
    assert (a.carry.tick, a.carry.step) == (b.carry.tick, b.carry.step)


def _qualifies(inp) -> bool:
    return lanes.lanes_apply(inp, start_carry(inp))


def test_run_engine_takes_the_lanes_for_a_batch_they_run_and_only_then(monkeypatch):
    """The comparisons below would pass trivially if run_engine never took the lanes."""
    calls = []
    run = lanes.run_lanes
    monkeypatch.setattr(lanes, "run_lanes", lambda *a, **k: (calls.append(1), run(*a, **k)))
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    run_engine(_inputs(_seeds(sc)), ticks=30)
    assert len(calls) == 1
    run_engine(_inputs(_seeds(sc.with_overrides({"comms.latency_own": 0.02}))), ticks=30)
    run_engine(_inputs(_seeds(sc, lanes.MIN_TEAMS - 1)), ticks=30)
    assert len(calls) == 1


@pytest.mark.parametrize("name", fl.scenario_names())
def test_every_catalogue_scenario_runs_in_lanes_as_in_the_general_kernel(name, monkeypatch):
    """Every scenario of the catalogue the lanes take (whole runs, planned switches and
    worlds included) gives the general kernel's arrays; the others are refused for a reason
    the lanes do not model (another law, latency)."""
    sc = fl.get_scenario(name)
    inp = _inputs(_seeds(sc))
    if not _qualifies(inp):
        assert sc.law.name not in lanes._LAWS or sc.comms.latency_own or sc.comms.latency_neighbour
        return
    _assert_same(run_engine(inp), _general(monkeypatch, inp))


_VARIANTS = {  # gains that differ from lane to lane, per law
    "coupled": [{"law.kf": 2.0, "law.df": 1.5}, {"law.kg": 3.0, "law.dg": 0.5}],
    "passivity": [{"law.kf": 2.0, "law.d": 0.5, "law.A": -8.0}, {"law.kg": 3.0, "law.Q": 50.0}],
    "saturated": [{"law.kf": 2.0, "law.k": 2.0}, {"law.kg": 3.0, "law.d": 1.0}],
}


@pytest.mark.parametrize("law", sorted(_VARIANTS))
def test_per_team_settings_in_one_batch(law, monkeypatch):
    """Gains, feed-forward, robots and actuator limits differ from lane to lane, and some
    robots saturate."""
    base = fl.get_scenario("line-turn-left").with_overrides(
        {"integration.duration": 12.0, "law.name": law}
    )
    first, second = _VARIANTS[law]
    variants = [
        {},
        first,
        {"law.feedforward": False},
        {"robots.m": 4.0, "robots.J": 0.3, "robots.L": 0.25},
        {"limits.force": 2.0, "limits.torque": 0.3},
        second,
    ]
    scenarios = [base.with_overrides({**v, "seed": 3 + k}) for k, v in enumerate(variants * 2)]
    inp = _inputs(scenarios)
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    # the limits bit: a logged force sits on its limit somewhere
    assert np.isclose(np.abs(a.log[4, :, :, 5]).max(), 2.0)


def test_fast_turns_take_the_several_piece_tick(monkeypatch):
    """Robots far from their slots under stiff gains turn and bend faster than one quadrature
    piece integrates exactly: those ticks take the unicycle's piecewise tick."""
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 4.0, "initial.offset": [-6.0, 4.0], "initial.heading_noise": 2.5,
         "law.kg": 10.0, "law.dg": 6.0}
    )  # fmt: skip
    inp = _inputs(_seeds(sc))
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    h = inp.dt * inp.steps_per_tick
    turn = np.nanmax(np.abs(a.log[:, :, :, 4])) * h  # ω h
    bend = 0.5 * np.nanmax(np.abs(a.log[:, :, :, 6])) / 1.0 * h * h  # |τ / J| h² / 2, J = 1
    assert turn > MAX_PIECE_TURN or bend > MAX_PIECE_BEND


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
def test_diverging_lanes_stop_and_the_others_go_on(law, monkeypatch):
    base = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 20.0, "law.name": law}
    )
    scenarios = [
        base.with_overrides({"seed": k, **({"law.kf": 400.0} if k % 3 == 0 else {})})
        for k in range(TEAMS)
    ]
    inp = _inputs(scenarios)
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    assert a.diverged.tolist() == [k % 3 == 0 for k in range(TEAMS)]
    # in chunks, one of them starting at the tick a team diverges (what its edges delivered
    # last is then the carry's, from the chunk before)
    period = inp.dt * inp.steps_per_tick
    first = round(float(np.nanmin(a.diverged_at)) / period)
    b = run_engine(inp, ticks=first)
    c = run_engine(inp, carry=b.carry, ticks=first + 3)
    d = run_engine(inp, carry=c.carry)
    _assert_same(
        d, _general(monkeypatch, inp, carry=_general(monkeypatch, inp, ticks=2 * first + 3).carry)
    )
    assert np.array_equal(np.concatenate([b.log, c.log, d.log], axis=1), a.log, equal_nan=True)


def test_teams_following_different_frames(monkeypatch):
    names = ["line-forward", "line-turn-left", "wedge-turn-right"]
    scenarios = [
        fl.get_scenario(names[k % 3]).with_overrides({"seed": k, "integration.duration": 15.0})
        for k in range(TEAMS)
    ]
    inp = _inputs(scenarios)
    assert len(np.unique(inp.team_int[:, 5])) == 3  # TI_FRAME: three frame tables
    assert _qualifies(inp)
    _assert_same(run_engine(inp), _general(monkeypatch, inp))


@pytest.mark.parametrize(
    "name", ["door-crossing", "door-crossing-passivity", "door-crossing-saturated"]
)
def test_chunks_and_a_switch_of_kernel_between_them(name, monkeypatch):
    """In lanes chunk by chunk, and lanes then the general kernel then lanes: the whole run in
    the general kernel, to the bit (the door crossing: its switches fire across chunks; the
    passivity law's filter states go through the carry)."""
    inp = _inputs(_seeds(fl.get_scenario(name)))
    whole = _general(monkeypatch, inp)
    parts, carry, k = [], start_carry(inp), 0
    while carry.tick <= inp.n_ticks:
        if k % 3 == 1:
            out = _general(monkeypatch, inp, carry=carry, ticks=997)
        else:
            out = run_engine(inp, carry=carry, ticks=997)
        parts.append(out.log)
        carry, k = out.carry, k + 1
    assert k > 6
    assert np.array_equal(np.concatenate(parts, axis=1), whole.log, equal_nan=True)
    assert np.array_equal(out.state, whole.state)
    assert np.array_equal(out.fire_time, whole.fire_time, equal_nan=True)
    assert np.array_equal(out.law_state, whole.law_state)


@pytest.mark.parametrize(
    "change",
    [
        {"comms.latency_own": 0.02},
        {"comms.latency_neighbour": 0.05},
        {"comms.loss": 0.1},
        {"noise.position": 0.01},
        {"comms.order": "sequential"},
        {"model.name": "diff_drive"},
        {"model.integrator": "rk4"},
    ],
)
def test_what_the_lanes_do_not_model_runs_in_the_general_kernel(change):
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    assert _qualifies(_inputs(_seeds(sc)))
    assert not _qualifies(_inputs(_seeds(sc.with_overrides(change))))


def test_small_batches_and_a_ring_from_a_run_with_latency_stay_in_the_general_kernel():
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    assert not _qualifies(_inputs(_seeds(sc, lanes.MIN_TEAMS - 1)))
    inp = _inputs(_seeds(sc))
    deep = start_carry(inp, depth=16)  # a chunk of the run had latency
    assert not lanes.lanes_apply(inp, deep)


@nb.njit(LAW_SIGNATURE, cache=True)
def _own_p(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    for i in range(i0, i1):
        nu[i, 0] = -params[0] * eh[i, 0]
        nu[i, 1] = -params[0] * eh[i, 1]


def test_a_law_registered_at_run_time_runs_in_the_general_kernel():
    """The lanes run the built-in laws' formulas; a plug-in's kernel is the general kernel's
    to call (the registration is undone after the test, tests/conftest.py)."""
    template = get_law("coupled")
    register_law(
        dataclasses.replace(
            template, name="test-lanes-own-p",
            gains=(dataclasses.replace(template.gains[0], name="g", default=0.7),),
            kernel=_own_p, pack=lambda gains, period: np.array([gains["g"]]), check=None,
            resolve=None, linear=None,
        )
    )  # fmt: skip
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 1.0, "law": {"name": "test-lanes-own-p", "g": 0.7}}
    )
    assert not _qualifies(_inputs(_seeds(sc)))

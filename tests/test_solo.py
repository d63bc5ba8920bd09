"""The one-team tick (formationlab.solo) computes what the general kernel computes, bit for bit.

``run_engine`` runs a qualifying batch of fewer than ``lanes.MIN_TEAMS`` teams there; each test
runs the same inputs again with it switched off and compares every array the run leaves:
final states, logs, switch times, status, the messages each edge last delivered and the
measurement ring.
"""

from __future__ import annotations

import numpy as np
import pytest

import formationlab as fl
import formationlab.lanes as lanes
import formationlab.solo as solo
from formationlab.engine import run_engine, start_carry
from formationlab.models.unicycle import MAX_PIECE_BEND, MAX_PIECE_TURN
from formationlab.simulation import engine_inputs, prepare
from tests.test_lanes import _assert_same


def _inputs(scenarios):
    return engine_inputs([prepare(s) for s in scenarios])


def _general(monkeypatch, inp, **kw):
    with monkeypatch.context() as m:
        m.setattr(solo, "solo_apply", lambda *a, **k: False)
        return run_engine(inp, **kw)


def _qualifies(inp) -> bool:
    return solo.solo_apply(inp, start_carry(inp))


def test_run_engine_takes_the_one_team_tick_for_small_batches_and_only_then(monkeypatch):
    """The comparisons below would pass trivially if run_engine never took it."""
    calls = []
    run = solo.run_solo
    monkeypatch.setattr(solo, "run_solo", lambda *a, **k: (calls.append(1), run(*a, **k)))
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    run_engine(_inputs([sc]), ticks=30)
    run_engine(_inputs([sc.with_seed(k) for k in range(lanes.MIN_TEAMS - 1)]), ticks=30)
    assert len(calls) == 2
    run_engine(_inputs([sc.with_seed(k) for k in range(lanes.MIN_TEAMS)]), ticks=30)  # lanes
    run_engine(_inputs([sc.with_overrides({"comms.latency_own": 0.02})]), ticks=30)
    assert len(calls) == 2


@pytest.mark.parametrize("name", fl.scenario_names())
def test_every_catalogue_scenario_runs_alone_as_in_the_general_kernel(name, monkeypatch):
    """Every scenario of the catalogue it takes (whole runs, planned switches and worlds
    included) gives the general kernel's arrays; the others are refused for a reason it does
    not model (another law, latency)."""
    sc = fl.get_scenario(name)
    inp = _inputs([sc])
    if not _qualifies(inp):
        assert sc.law.name not in lanes._LAWS or sc.comms.latency_own or sc.comms.latency_neighbour
        return
    _assert_same(run_engine(inp), _general(monkeypatch, inp))


_VARIANTS = {  # gains that differ from team to team, per law
    "coupled": [{"law.kf": 2.0, "law.df": 1.5}, {"law.kg": 3.0, "law.dg": 0.5}],
    "passivity": [{"law.kf": 2.0, "law.d": 0.5, "law.A": -8.0}, {"law.kg": 3.0, "law.Q": 50.0}],
    "saturated": [{"law.kf": 2.0, "law.k": 2.0}, {"law.kg": 3.0, "law.d": 1.0}],
}


@pytest.mark.parametrize("law", sorted(_VARIANTS))
def test_per_team_settings_in_one_small_batch(law, monkeypatch):
    """Gains, feed-forward, robots and actuator limits differ from team to team, and some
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
    inp = _inputs([base.with_overrides({**v, "seed": 3 + k}) for k, v in enumerate(variants)])
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    assert np.isclose(np.abs(a.log[4, :, :, 5]).max(), 2.0)  # a force sits on its limit


def test_fast_turns_take_the_several_piece_tick(monkeypatch):
    """Robots far from their slots under stiff gains turn and bend faster than one quadrature
    piece integrates exactly: those ticks take the unicycle's piecewise tick."""
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 4.0, "initial.offset": [-6.0, 4.0], "initial.heading_noise": 2.5,
         "law.kg": 10.0, "law.dg": 6.0}
    )  # fmt: skip
    inp = _inputs([sc])
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    h = inp.dt * inp.steps_per_tick
    turn = np.nanmax(np.abs(a.log[:, :, :, 4])) * h  # ω h
    bend = 0.5 * np.nanmax(np.abs(a.log[:, :, :, 6])) / 1.0 * h * h  # |τ / J| h² / 2, J = 1
    assert turn > MAX_PIECE_TURN or bend > MAX_PIECE_BEND


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
def test_a_diverging_team_stops_and_the_others_go_on(law, monkeypatch):
    base = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 20.0, "law.name": law}
    )
    scenarios = [
        base.with_overrides({"seed": k, **({"law.kf": 400.0} if k != 1 else {})}) for k in range(3)
    ]
    inp = _inputs(scenarios)
    assert _qualifies(inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, inp))
    assert a.diverged.tolist() == [True, False, True]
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


@pytest.mark.parametrize(
    "name", ["door-crossing", "door-crossing-passivity", "door-crossing-saturated"]
)
def test_chunks_and_a_switch_of_kernel_between_them(name, monkeypatch):
    """Alone chunk by chunk, and alone then the general kernel then alone: the whole run in
    the general kernel, to the bit (the door crossing: its switches fire across chunks; the
    passivity law's filter states go through the carry)."""
    inp = _inputs([fl.get_scenario(name)])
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
    for field in ("state", "fire_time", "law_state"):
        assert np.array_equal(getattr(out, field), getattr(whole, field), equal_nan=True), field
    for field in ("recv_h", "recv_v", "status", "history"):
        assert np.array_equal(getattr(out.carry, field), getattr(whole.carry, field),
                              equal_nan=True), field  # fmt: skip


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
def test_what_it_does_not_model_runs_in_the_general_kernel(change):
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    assert _qualifies(_inputs([sc]))
    assert not _qualifies(_inputs([sc.with_overrides(change)]))


def test_a_ring_from_a_run_with_latency_stays_in_the_general_kernel():
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    inp = _inputs([sc])
    assert not solo.solo_apply(inp, start_carry(inp, depth=16))  # a chunk had latency


def test_failures_run_in_the_general_kernel():
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 2.0, "events": [{"at": 1.0, "robot": 2, "fails": "stop"}]}
    )
    assert not _qualifies(_inputs([sc]))

"""The plain tick's two fast kernels compute what the general kernel computes, bit for bit.

``run_engine`` runs a batch of plain unicycle teams (a built-in law, no latency, loss, noise,
sequential updates, failures or joins) in lanes (formationlab.lanes: ≥ 8 teams side by side)
or alone (formationlab.solo: fewer teams, one at a time). Each test runs the same inputs
again with that kernel switched off and compares every array the run leaves: final states,
logs, switch times, status, the messages each edge last delivered and the measurement ring.
"""

from __future__ import annotations

import dataclasses
from types import ModuleType

import numba as nb
import numpy as np
import pytest

import formationlab as fl
import formationlab.lanes as lanes
import formationlab.solo as solo
from formationlab.engine import kernel_for, run_engine, start_carry
from formationlab.laws import LAW_SIGNATURE, get_law, register_law
from formationlab.models.unicycle import MAX_PIECE_BEND, MAX_PIECE_TURN
from formationlab.simulation import engine_inputs, prepare


@dataclasses.dataclass(frozen=True)
class Kernel:
    """One fast kernel: its name (engine.kernel_for), its module, the test's batch size (the
    lanes' is above MIN_TEAMS and not a whole number of groups, so padding lanes run too)."""

    name: str
    module: ModuleType
    applies: str  # the function that says whether a batch runs there
    teams: int


KERNELS = [Kernel("lanes", lanes, "lanes_apply", 9), Kernel("solo", solo, "solo_apply", 1)]


@pytest.fixture(params=KERNELS, ids=lambda k: k.name)
def kernel(request) -> Kernel:
    return request.param


def _inputs(scenarios):
    return engine_inputs([prepare(s) for s in scenarios])


def _seeds(scenario, count):
    return [scenario.with_seed(scenario.seed + k) for k in range(count)]


def _general(monkeypatch, kernel, inp, **kw):
    with monkeypatch.context() as m:
        m.setattr(kernel.module, kernel.applies, lambda *a, **k: False)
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


def _takes(kernel, inp) -> bool:
    return kernel_for(inp, start_carry(inp)) == kernel.name


@pytest.mark.parametrize(("kernel", "others"), [(k, o) for k in KERNELS for o in KERNELS if o != k],
                         ids=lambda k: k.name)  # fmt: skip
def test_run_engine_takes_each_kernel_for_its_batches_and_only_then(kernel, others, monkeypatch):
    """The comparisons below would pass trivially if run_engine never took the kernel."""
    runner = {"lanes": "run_lanes", "solo": "run_solo"}[kernel.name]
    calls = []
    run = getattr(kernel.module, runner)
    monkeypatch.setattr(kernel.module, runner, lambda *a, **k: (calls.append(1), run(*a, **k)))
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    sizes = {"lanes": (lanes.MIN_TEAMS, 9, 64), "solo": (1, 2, lanes.MIN_TEAMS - 1)}
    for count in sizes[kernel.name]:
        run_engine(_inputs(_seeds(sc, count)), ticks=30)
    assert len(calls) == 3
    for count in sizes[others.name]:  # the other kernel's batch sizes
        run_engine(_inputs(_seeds(sc, count)), ticks=30)
    run_engine(_inputs(_seeds(sc.with_overrides({"comms.latency_own": 0.02}), kernel.teams)),
               ticks=30)  # fmt: skip
    assert len(calls) == 3


@pytest.mark.parametrize("name", fl.scenario_names())
def test_every_catalogue_scenario_runs_as_in_the_general_kernel(name, kernel, monkeypatch):
    """Every scenario of the catalogue the kernel takes (whole runs, planned switches and
    worlds included) gives the general kernel's arrays; the others are refused for a reason
    it does not model (another law, latency)."""
    sc = fl.get_scenario(name)
    inp = _inputs(_seeds(sc, kernel.teams))
    if not _takes(kernel, inp):
        assert sc.law.name not in lanes._LAWS or sc.comms.latency_own or sc.comms.latency_neighbour
        return
    _assert_same(run_engine(inp), _general(monkeypatch, kernel, inp))


_VARIANTS = {  # gains that differ from team to team, per law
    "coupled": [{"law.kf": 2.0, "law.df": 1.5}, {"law.kg": 3.0, "law.dg": 0.5}],
    "passivity": [{"law.kf": 2.0, "law.d": 0.5, "law.A": -8.0}, {"law.kg": 3.0, "law.Q": 50.0}],
    "saturated": [{"law.kf": 2.0, "law.k": 2.0}, {"law.kg": 3.0, "law.d": 1.0}],
}


@pytest.mark.parametrize("law", sorted(_VARIANTS))
def test_per_team_settings_in_one_batch(law, kernel, monkeypatch):
    """Gains, feed-forward, robots and actuator limits differ from team to team (lane to lane
    in the lanes), and some robots saturate."""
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
    ] * (2 if kernel.name == "lanes" else 1)
    inp = _inputs([base.with_overrides({**v, "seed": 3 + k}) for k, v in enumerate(variants)])
    assert _takes(kernel, inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, kernel, inp))
    assert np.isclose(np.abs(a.log[4, :, :, 5]).max(), 2.0)  # a force sits on its limit


def test_fast_turns_take_the_several_piece_tick(kernel, monkeypatch):
    """Robots far from their slots under stiff gains turn and bend faster than one quadrature
    piece integrates exactly: those ticks take the unicycle's piecewise tick."""
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 4.0, "initial.offset": [-6.0, 4.0], "initial.heading_noise": 2.5,
         "law.kg": 10.0, "law.dg": 6.0}
    )  # fmt: skip
    inp = _inputs(_seeds(sc, kernel.teams))
    assert _takes(kernel, inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, kernel, inp))
    h = inp.dt * inp.steps_per_tick
    turn = np.nanmax(np.abs(a.log[:, :, :, 4])) * h  # ω h
    bend = 0.5 * np.nanmax(np.abs(a.log[:, :, :, 6])) / 1.0 * h * h  # |τ / J| h² / 2, J = 1
    assert turn > MAX_PIECE_TURN or bend > MAX_PIECE_BEND


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
def test_diverging_teams_stop_and_the_others_go_on(law, kernel, monkeypatch):
    base = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 20.0, "law.name": law}
    )
    count = max(3, kernel.teams)
    scenarios = [
        base.with_overrides({"seed": k, **({"law.kf": 400.0} if k % 3 == 0 else {})})
        for k in range(count)
    ]
    inp = _inputs(scenarios)
    assert _takes(kernel, inp)
    a = run_engine(inp)
    _assert_same(a, _general(monkeypatch, kernel, inp))
    assert a.diverged.tolist() == [k % 3 == 0 for k in range(count)]
    # in chunks, one of them starting at the tick a team diverges (what its edges delivered
    # last is then the carry's, from the chunk before)
    period = inp.dt * inp.steps_per_tick
    first = round(float(np.nanmin(a.diverged_at)) / period)
    b = run_engine(inp, ticks=first)
    c = run_engine(inp, carry=b.carry, ticks=first + 3)
    d = run_engine(inp, carry=c.carry)
    ahead = _general(monkeypatch, kernel, inp, ticks=2 * first + 3)
    _assert_same(d, _general(monkeypatch, kernel, inp, carry=ahead.carry))
    assert np.array_equal(np.concatenate([b.log, c.log, d.log], axis=1), a.log, equal_nan=True)


def test_teams_following_different_frames(kernel, monkeypatch):
    names = ["line-forward", "line-turn-left", "wedge-turn-right"]
    scenarios = [
        fl.get_scenario(names[k % 3]).with_overrides({"seed": k, "integration.duration": 15.0})
        for k in range(max(3, kernel.teams))
    ]
    inp = _inputs(scenarios)
    assert len(np.unique(inp.team_int[:, 5])) == 3  # TI_FRAME: three frame tables
    assert _takes(kernel, inp)
    _assert_same(run_engine(inp), _general(monkeypatch, kernel, inp))


@pytest.mark.parametrize(
    "name", ["door-crossing", "door-crossing-passivity", "door-crossing-saturated"]
)
def test_chunks_and_a_switch_of_kernel_between_them(name, kernel, monkeypatch):
    """Chunk by chunk, and the fast kernel then the general kernel then the fast one: the
    whole run in the general kernel, to the bit (the door crossing: its switches fire across
    chunks; the passivity law's filter states go through the carry)."""
    inp = _inputs(_seeds(fl.get_scenario(name), kernel.teams))
    assert _takes(kernel, inp)
    whole = _general(monkeypatch, kernel, inp)
    parts, carry, k = [], start_carry(inp), 0
    while carry.tick <= inp.n_ticks:
        if k % 3 == 1:
            out = _general(monkeypatch, kernel, inp, carry=carry, ticks=997)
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
        {"events": [{"at": 0.5, "robot": 2, "fails": "stop"}]},
    ],
)
def test_what_the_fast_kernels_do_not_model_runs_in_the_general_kernel(change, kernel):
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    assert _takes(kernel, _inputs(_seeds(sc, kernel.teams)))
    teams = 1 if "events" in change else kernel.teams  # a team with failures runs alone
    inp = _inputs(_seeds(sc.with_overrides(change), teams))
    assert kernel_for(inp, start_carry(inp)) == "general"


def test_a_ring_from_a_run_with_latency_stays_in_the_general_kernel(kernel):
    sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    inp = _inputs(_seeds(sc, kernel.teams))
    assert kernel_for(inp, start_carry(inp)) == kernel.name
    assert kernel_for(inp, start_carry(inp, depth=16)) == "general"  # a chunk had latency


@nb.njit(LAW_SIGNATURE, cache=True)
def _own_p(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    for i in range(i0, i1):
        nu[i, 0] = -params[0] * eh[i, 0]
        nu[i, 1] = -params[0] * eh[i, 1]


def test_a_law_registered_at_run_time_runs_in_the_general_kernel(kernel):
    """The fast kernels run the built-in laws' formulas; a plug-in's kernel is the general
    kernel's to call (the registration is undone after the test, tests/conftest.py)."""
    template = get_law("coupled")
    register_law(
        dataclasses.replace(
            template, name="test-plain-own-p",
            gains=(dataclasses.replace(template.gains[0], name="g", default=0.7),),
            kernel=_own_p, pack=lambda gains, period: np.array([gains["g"]]), check=None,
            resolve=None, linear=None,
        )
    )  # fmt: skip
    sc = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 1.0, "law": {"name": "test-plain-own-p", "g": 0.7}}
    )
    inp = _inputs(_seeds(sc, kernel.teams))
    assert kernel_for(inp, start_carry(inp)) == "general"

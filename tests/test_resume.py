"""A run cut into chunks is the run: resuming from the engine's carry gives the same numbers,
bit for bit, whatever the chunk lengths — with latency, packet loss, noise, the sequential
order, actuator limits and planned switches (random numbers are pure functions of what they
are for, :mod:`formationlab.rng`)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.engine import run_engine
from formationlab.simulation import engine_inputs

STRESS = {
    "integration.duration": 6.0,
    "comms.latency_own": 0.02,
    "comms.latency_neighbour": 0.05,
    "comms.loss": 0.2,
    "noise.position": 0.01,
    "noise.heading": 0.01,
    "noise.speed": 0.01,
    "limits.force": 8.0,
}


def _inputs(law: str, order: str, name: str = "door-crossing"):
    sc = fl.get_scenario(name).with_overrides(
        {**STRESS, "law.name": law, "comms.order": order, "integration.duration": 70.0}
    )
    return engine_inputs([sc.compile()])


def _chunked(inp, cuts):
    """Run ticks in chunks ending at ``cuts`` (then to the end); concatenate the logs."""
    out = None
    logs = []
    previous = 0
    for cut in [*cuts, inp.n_ticks + 1]:
        out = run_engine(inp, carry=None if out is None else out.carry, ticks=cut - previous)
        logs.append(out.log)
        previous = cut
    return out, np.concatenate(logs, axis=1)


@pytest.mark.parametrize("law", fl.law_names())
@pytest.mark.parametrize("order", ["synchronous", "sequential"])
def test_chunks_equal_one_run(law, order):
    inp = _inputs(law, order)
    whole = run_engine(inp)
    part, log = _chunked(inp, [1, 2, 57, 300, 301, 2999])
    np.testing.assert_array_equal(log, whole.log)
    np.testing.assert_array_equal(part.state, whole.state)
    np.testing.assert_array_equal(part.law_state, whole.law_state)
    np.testing.assert_array_equal(part.fire_time, whole.fire_time)
    np.testing.assert_array_equal(part.rows, whole.rows)
    assert not np.isnan(whole.fire_time).any()  # the door's two switches fired


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(1, 1200), min_size=1, max_size=6, unique=True))
def test_any_cut_points_give_the_same_run(cuts):
    inp = _inputs("passivity", "sequential")
    whole = run_engine(inp)
    _, log = _chunked(inp, sorted(cuts))
    np.testing.assert_array_equal(log, whole.log)


def test_a_diverged_team_stays_stopped_across_chunks():
    sc = fl.get_scenario("latency-oscillation").with_overrides(
        {
            "comms.latency_own": 0.5,
            "comms.latency_neighbour": 0.5,
            "metrics.divergence_threshold": 2.0,
            "integration.duration": 30.0,
        }
    )
    inp = engine_inputs([sc.compile()])
    whole = run_engine(inp)
    assert whole.diverged[0]
    part, log = _chunked(inp, [100, 2000])
    assert part.diverged[0] and part.diverged_at[0] == whole.diverged_at[0]
    rows = int(whole.rows[0])
    np.testing.assert_array_equal(log[:, :rows], whole.log[:, :rows])
    assert np.isnan(log[:, rows:]).all()


def test_random_numbers_do_not_depend_on_the_batch_or_the_threads():
    """A noisy, lossy team gives the same trajectory alone and inside a batch of others."""
    sc = fl.get_scenario("line-forward").with_overrides({**STRESS, "seed": 3})
    others = [fl.get_scenario("line-forward").with_overrides({**STRESS, "seed": s})
              for s in (1, 2)]  # fmt: skip
    alone = fl.simulate(sc)
    together = fl.simulate_batch([others[0], sc, others[1]])[1]
    np.testing.assert_array_equal(alone.log, together.log)

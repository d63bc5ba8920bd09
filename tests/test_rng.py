"""The kernel's counter-based random numbers: right distributions, no visible correlation
between neighbouring counters, a pure function of the counter."""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy import stats

from formationlab.rng import LOSS, NOISE, normal, uniform


@nb.njit(cache=True)
def _grid(seed, stream, n_a, n_b, gaussian):
    out = np.empty((n_a, n_b))
    s = np.uint64(seed)
    for a in range(n_a):
        for b in range(n_b):
            out[a, b] = normal(s, stream, a, b) if gaussian else uniform(s, stream, a, b)
    return out


def test_uniforms_are_uniform_and_normals_normal():
    u = _grid(11, LOSS, 2000, 50, False).ravel()
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    z = _grid(11, NOISE, 2000, 50, True).ravel()
    assert abs(z.mean()) < 5 / np.sqrt(z.size) and abs(z.std() - 1.0) < 5e-3
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(stats.kurtosis(z)) < 0.05 and abs(stats.skew(z)) < 0.03


def test_neighbouring_counters_and_streams_are_uncorrelated():
    z = _grid(5, NOISE, 4000, 8, True)
    n = z.size
    along_a = np.corrcoef(z[:-1].ravel(), z[1:].ravel())[0, 1]  # step n vs n + 1
    along_b = np.corrcoef(z[:, :-1].ravel(), z[:, 1:].ravel())[0, 1]  # robot/column i vs i + 1
    other = _grid(5, LOSS, 4000, 8, True)  # the same counters in another stream
    seeds = _grid(6, NOISE, 4000, 8, True)  # and under another seed
    for r in (along_a, along_b, np.corrcoef(z.ravel(), other.ravel())[0, 1],
              np.corrcoef(z.ravel(), seeds.ravel())[0, 1]):  # fmt: skip
        assert abs(r) < 5 / np.sqrt(n), r


def test_a_draw_is_a_pure_function_of_its_counter():
    a = _grid(9, NOISE, 30, 7, True)
    b = _grid(9, NOISE, 60, 7, True)[:30]  # computed in another order and amount
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _grid(10, NOISE, 30, 7, True))

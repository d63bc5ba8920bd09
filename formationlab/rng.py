"""Counter-based random numbers for the kernel: a draw is a pure function of what it is for.

Every random number of a run — the sensor noise on robot i's state column c at physics step n,
whether the message over edge e at control tick k is lost — is computed from the team's seed
and those integers alone: ``uniform(seed, stream, a, b)``. Nothing is carried from one draw to
the next, so a team's numbers do not depend on the order robots are processed in, on the blocks
of the synchronous pass, on the thread that runs it, or on where a run is cut into chunks (a
resumed run is bit-identical to an uninterrupted one). This is the idea of counter-based
generators (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011); the mixing
function is SplitMix64's finaliser (Steele, Lea & Flood, OOPSLA 2014), applied once per input
word, and normal draws use the Box–Muller transform of two such uniforms.
``tests/test_random.py`` checks the distributions (moments, Kolmogorov–Smirnov) and the
independence of neighbouring counters.

Examples
--------
>>> u = uniform(np.uint64(7), NOISE, 3, 4)
>>> 0.0 <= u < 1.0, u == uniform(np.uint64(7), NOISE, 3, 4)
(True, True)
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["LOSS", "NOISE", "normal", "uniform"]

#: Streams: what a draw is for (the second word of its counter).
NOISE = 1
LOSS = 2

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 2.0**-53


@nb.njit(cache=True, inline="always", error_model="numpy")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _bits(seed, stream, a, b):
    # a plain int seed would mix int64 with uint64 through float64: the seed's bits as uint64
    z = _mix(np.uint64(seed) + _GAMMA * np.uint64(stream))
    z = _mix(z + _GAMMA * np.uint64(a))
    return _mix(z + _GAMMA * np.uint64(b))


@nb.njit(cache=True, inline="always", error_model="numpy")
def uniform(seed, stream, a, b):
    """A uniform number in [0, 1) for the counter ``(seed, stream, a, b)`` (a, b ≥ 0).

    Examples
    --------
    The seed is an unsigned 64-bit integer, as the kernel holds it (a plain int is taken as
    one):

    >>> seed = np.uint64(7)
    >>> u = uniform(seed, NOISE, 3, 4)
    >>> round(u, 6), u == uniform(seed, NOISE, 3, 4), u == uniform(7, NOISE, 3, 4)
    (0.172596, True, True)
    >>> draws = np.array([uniform(seed, LOSS, k, 0) for k in range(4000)])
    >>> bool(abs(draws.mean() - 0.5) < 0.02), bool(draws.min() >= 0.0 and draws.max() < 1.0)
    (True, True)
    """
    return float(_bits(seed, stream, a, b) >> _S11) * _TWO_M53


@nb.njit(cache=True, inline="always", error_model="numpy")
def normal(seed, stream, a, b):
    """A standard normal number for the counter ``(seed, stream, a, b)`` (Box–Muller).

    Examples
    --------
    >>> seed = np.uint64(7)
    >>> round(normal(seed, NOISE, 3, 4), 6)
    -0.027263
    >>> draws = np.array([normal(seed, NOISE, k, 0) for k in range(4000)])
    >>> bool(abs(draws.mean()) < 0.05), bool(abs(draws.std() - 1.0) < 0.05)
    (True, True)
    """
    z = _bits(seed, stream, a, b)
    # the counter's bits and one more mix of them: two uniforms, in (0, 1] and [0, 1)
    w = _mix(z + _GAMMA)
    u1 = (float(z >> _S11) + 1.0) * _TWO_M53
    u2 = float(w >> _S11) * _TWO_M53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)

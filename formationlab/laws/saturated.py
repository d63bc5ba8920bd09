"""Law "saturated": coupled dynamics with saturation (paper Eq. 5).

    ν_i = −k_g tanh(k h̃_i) − d tanh(k ḣ̃_i) − Σ_{j∈N(i)} k_f tanh(k (h̃_i − h̃_j))

tanh acts per component, so ``|ν_i| ≤ k_g + d + deg(i)·k_f`` per axis (plus the feed-forward).
This bounds ν, not F and τ (they still contain Lω² and vω). Defaults ``kg = 1, d = 2, kf = 0.5,
k = 1`` linearise (small errors) to the coupled law's defaults without velocity coupling.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from formationlab.laws.base import LAW_SIGNATURE, GainSpec, Law, LinearLaw, register_law

__all__ = ["GAINS", "SATURATED", "saturated_kernel", "saturated_nu"]

GAINS = (
    GainSpec("kg", 1.0, False, "positive", "k_g, saturated pull to the own slot [m/s²]"),
    GainSpec("d", 2.0, False, "nonnegative", "d, saturated damping [m/s²]"),
    GainSpec("kf", 0.5, False, "nonnegative", "k_f, saturated neighbour coupling [m/s²]"),
    GainSpec("k", 1.0, False, "positive", "k, slope of tanh [1/m, 1/(m/s)]", False),
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def saturated_nu(p, h, v, coupling):
    """Eq. 5 of one robot along one axis: ``ν`` from the packed gains ``p`` (k_g, d, k_f, k),
    its own errors ``h, v`` along the axis and ``coupling = Σ_j tanh(k (h_i − h_j))`` over its
    neighbours (the law kernel's and the lanes' tick's one formula, :mod:`formationlab.lanes`).

    Examples
    --------
    >>> p = SATURATED.pack(SATURATED.parse_gains({}), 0.01)
    >>> round(float(saturated_nu(p, 1.0, 0.0, 0.0)), 6)  # −k_g tanh(1)
    -0.761594
    """
    k = p[3]
    return -p[0] * math.tanh(k * h) - p[1] * math.tanh(k * v) - p[2] * coupling


@nb.njit(LAW_SIGNATURE, cache=True, error_model="numpy")
def saturated_kernel(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    """Eq. 5 for robots ``i0 ≤ i < i1`` of a team at one control tick (see
    :data:`~formationlab.laws.base.LAW_SIGNATURE` for the arguments); stateless.

    Examples
    --------
    Two robots in a chain, robot 1's hand 1 m ahead of its slot along x:

    >>> from formationlab.comms import build_topology
    >>> top = build_topology("chain", 2)
    >>> eh, ev, nu = np.array([[1.0, 0.0], [0.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2))
    >>> params = SATURATED.pack(SATURATED.parse_gains({}), 0.01)
    >>> saturated_kernel(params, eh, ev, top.ptr, top.idx, eh[top.idx], ev[top.idx],
    ...                  np.zeros((2, 0)), nu, 0, 2)
    >>> nu[:, 0].round(6).tolist()  # −(k_g + k_f)·tanh(1), k_f·tanh(1)
    [-1.142391, 0.380797]
    """
    k = params[3]
    for i in range(i0, i1):
        for a in range(2):
            coupling = 0.0
            for e in range(ptr[i], ptr[i + 1]):
                coupling += math.tanh(k * (eh[i, a] - nh[e, a]))
            nu[i, a] = saturated_nu(params, eh[i, a], ev[i, a], coupling)


def _pack(gains: dict, control_period: float) -> np.ndarray:
    return np.array([gains["kg"], gains["d"], gains["kf"], gains["k"]], dtype=float)


def _bound(gains: dict, max_degree: int) -> float:
    return gains["kg"] + gains["d"] + max_degree * gains["kf"]


def _linear(gains: dict) -> LinearLaw:
    # tanh(k x) ≈ k x near zero
    eye = np.eye(2) * gains["k"]
    return LinearLaw(gains["kg"] * eye, gains["d"] * eye, gains["kf"] * eye, 0.0 * eye)


SATURATED = register_law(
    Law(
        name="saturated",
        description="saturated coupled dynamics: tanh on every term, bounded ν",
        equation="paper Eq. 5",
        gains=GAINS,
        kernel=saturated_kernel,
        state_size=0,
        pack=_pack,
        nu_bound=_bound,
        linear=_linear,
    )
)

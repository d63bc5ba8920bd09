"""Law "coupled": coupled dynamics formation control (paper Eq. 3, Lawton et al. 2003).

    ν_i = −K_G h̃_i − D_G ḣ̃_i − Σ_{j∈N(i)} [K_F (h̃_i − h̃_j) + D_F (ḣ̃_i − ḣ̃_j)]

Default gains ``kg = 1, dg = 2, kf = 0.5, df = 0.5``: the team mode (λ = 0) is critically damped
(s² + 2s + 1) with a 1 s time constant, and every ring mode (λ ≤ 4) stays well damped
(ζ = (2 + 0.5λ)/(2√(1 + 0.5λ)) ≥ 1). The fastest mode has k_d = 4 s⁻¹, so zero-order-hold
sampling is stable up to T = 0.5 s — fifty times the default 10 ms.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from formationlab.laws.base import (
    LAW_SIGNATURE,
    GainSpec,
    Law,
    LinearLaw,
    as_matrix,
    register_law,
)

__all__ = ["COUPLED", "GAINS", "coupled_kernel", "coupled_nu"]

GAINS = (
    GainSpec("kg", 1.0, True, "pd", "K_G, stiffness towards the own slot [1/s²]"),
    GainSpec("dg", 2.0, True, "pd", "D_G, damping of the own velocity error [1/s]"),
    GainSpec("kf", 0.5, True, "psd", "K_F, stiffness towards the neighbours [1/s²]"),
    GainSpec("df", 0.5, True, "psd", "D_F, damping of velocity differences [1/s]"),
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def coupled_nu(p, hx, hy, vx, vy, dx, dy, dvx, dvy):
    """Eq. 3 of one robot: ``ν`` from the packed gains ``p`` (K_G, D_G, K_F, D_F, each 2 × 2
    row by row), its own errors and the sums ``d = Σ_j (e_i − e_j)`` over its neighbours (the
    law kernel's and the lanes' tick's one formula, :mod:`formationlab.lanes`).

    Examples
    --------
    The default gains (K_G = I): a robot 1 m ahead of its slot along x, alone.

    >>> p = COUPLED.pack(COUPLED.parse_gains({}), 0.01)
    >>> [float(v) for v in coupled_nu(p, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    [-1.0, -0.0]
    """
    return (
        -(
            p[0] * hx + p[1] * hy + p[4] * vx + p[5] * vy
            + p[8] * dx + p[9] * dy + p[12] * dvx + p[13] * dvy
        ),
        -(
            p[2] * hx + p[3] * hy + p[6] * vx + p[7] * vy
            + p[10] * dx + p[11] * dy + p[14] * dvx + p[15] * dvy
        ),
    )  # fmt: skip


@nb.njit(LAW_SIGNATURE, cache=True, error_model="numpy")
def coupled_kernel(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    """Eq. 3 for robots ``i0 ≤ i < i1`` of a team at one control tick (see
    :data:`~formationlab.laws.base.LAW_SIGNATURE` for the arguments); stateless.

    Examples
    --------
    Two robots in a chain, robot 1's hand 1 m ahead of its slot along x:

    >>> from formationlab.comms import build_topology
    >>> top = build_topology("chain", 2)
    >>> eh, ev, nu = np.array([[1.0, 0.0], [0.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2))
    >>> params = COUPLED.pack(COUPLED.parse_gains({}), 0.01)
    >>> coupled_kernel(params, eh, ev, top.ptr, top.idx, eh[top.idx], ev[top.idx],
    ...                np.zeros((2, 0)), nu, 0, 2)
    >>> nu[:, 0].tolist()  # −(k_G + k_F)·1 for robot 1, k_F·1 pulls robot 2 along
    [-1.5, 0.5]
    """
    p = params
    for i in range(i0, i1):
        deg = ptr[i + 1] - ptr[i]
        # Σ_j (h̃_i − h̃_j) = deg·h̃_i − Σ_j h̃_j: the gain matrices act on the sums once.
        dx = deg * eh[i, 0]
        dy = deg * eh[i, 1]
        dvx = deg * ev[i, 0]
        dvy = deg * ev[i, 1]
        for e in range(ptr[i], ptr[i + 1]):
            dx -= nh[e, 0]
            dy -= nh[e, 1]
            dvx -= nv[e, 0]
            dvy -= nv[e, 1]
        nu[i, 0], nu[i, 1] = coupled_nu(p, eh[i, 0], eh[i, 1], ev[i, 0], ev[i, 1], dx, dy, dvx,
                                        dvy)  # fmt: skip


def _pack(gains: dict, control_period: float) -> np.ndarray:
    return np.concatenate([as_matrix(gains[k]).ravel() for k in ("kg", "dg", "kf", "df")])


def _linear(gains: dict) -> LinearLaw:
    return LinearLaw(*(as_matrix(gains[k]) for k in ("kg", "dg", "kf", "df")))


COUPLED = register_law(
    Law(
        name="coupled",
        description="coupled dynamics: PD to the slot plus PD coupling to the neighbours",
        equation="paper Eq. 3",
        gains=GAINS,
        kernel=coupled_kernel,
        state_size=0,
        pack=_pack,
        linear=_linear,
    )
)

"""Law "passivity": passivity-based, velocity-free inter-robot damping (paper Eq. 4).

    x̂̇_i = A x̂_i + h̃_i
    ν_i  = −(K_G + P) h̃_i − D ḣ̃_i − Σ_{j∈N(i)} K_F (h̃_i − h̃_j) − P A x̂_i

with A Hurwitz and P = Pᵀ > 0 solving AᵀP + PA = −Q. Since
``−(K_G + P) h̃ − P A x̂ = −K_G h̃ − P x̂̇``, the filter is a dirty derivative: with D = 0 the
law uses no velocity at all, its own or the neighbours'.

The controller runs at the control period T, so the filter is discretised exactly for an error
held over the period: ``x̂ ← Φ x̂ + Γ h̃`` with ``Φ = e^{AT}``, ``Γ = A⁻¹(Φ − I)``. It starts at
``x̂(0) = −A⁻¹ h̃(0)`` (so x̂̇(0) = 0).

Defaults ``kg = 1, d = 0, kf = 0.5, A = −5·I, Q = 100·I`` (so P = 10·I): velocity-free, and for
slow errors the filter acts like a damping ``P/5 = 2`` — the coupled law's ``dg``. Per ring mode
the characteristic polynomial is ``(s² + k_p)(s + 5) + 10 s``, Hurwitz for every k_p > 0.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from formationlab.errors import ConfigError
from formationlab.laws.base import (
    LAW_SIGNATURE,
    GainSpec,
    Law,
    LinearLaw,
    as_matrix,
    filter_matrices,
    register_law,
)

__all__ = ["GAINS", "PASSIVITY", "passivity_kernel", "passivity_nu", "solve_p"]

GAINS = (
    GainSpec("kg", 1.0, True, "pd", "K_G, stiffness towards the own slot [1/s²]"),
    GainSpec("d", 0.0, True, "psd", "D, damping of the own velocity error (0 = velocity-free)"),
    GainSpec("kf", 0.5, True, "psd", "K_F, stiffness towards the neighbours [1/s²]"),
    GainSpec("A", -5.0, True, "hurwitz", "A, Hurwitz matrix of the error filter [1/s]", False),
    GainSpec("Q", 100.0, True, "pd", "Q > 0, right-hand side of AᵀP + PA = −Q", False),
)


def solve_p(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solve ``AᵀP + PA = −Q`` for P and check it is symmetric positive definite.

    Examples
    --------
    >>> solve_p(-5.0 * np.eye(2), 100.0 * np.eye(2))
    array([[10.,  0.],
           [ 0., 10.]])
    """
    A = as_matrix(A)
    Q = as_matrix(Q)
    # scipy solves a X + X aᴴ = q, so pass a = Aᵀ and q = −Q.
    import scipy.linalg  # lazy: keeps start-up short

    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    P = 0.5 * (P + P.T)
    residual = A.T @ P + P @ A + Q
    if not np.allclose(residual, 0.0, atol=1e-9 * max(1.0, float(np.abs(Q).max()))):
        raise ConfigError("law.P", P.tolist(), "a solution of AᵀP + PA = −Q")
    if not np.all(np.linalg.eigvalsh(P) > 0):
        raise ConfigError("law.P", P.tolist(), "a positive definite P (A Hurwitz, Q > 0)")
    return P


@nb.njit(cache=True, inline="always", error_model="numpy")
def passivity_nu(p, hx, hy, vx, vy, dx, dy, x0, x1):
    """Eq. 4 of one robot: ``(ν_x, ν_y)`` and its filter state after the period ``(x̂₀, x̂₁)``,
    from the packed gains ``p`` (K_G + P, D, K_F, P A, Φ, Γ, each 2 × 2 row by row), its own
    errors, the sums ``d = Σ_j (h̃_i − h̃_j)`` over its neighbours and its filter state (the law
    kernel's and the lanes' tick's one formula, :mod:`formationlab.lanes`).

    Examples
    --------
    The default gains, a robot 1 m ahead of its slot along x, its filter at rest:

    >>> p = PASSIVITY.pack(PASSIVITY.parse_gains({}), 0.01)
    >>> [round(float(v), 6) for v in passivity_nu(p, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    [-11.0, -0.0, 0.009754, 0.0]
    """
    return (
        -(
            p[0] * hx + p[1] * hy + p[4] * vx + p[5] * vy
            + p[8] * dx + p[9] * dy + p[12] * x0 + p[13] * x1
        ),
        -(
            p[2] * hx + p[3] * hy + p[6] * vx + p[7] * vy
            + p[10] * dx + p[11] * dy + p[14] * x0 + p[15] * x1
        ),
        p[16] * x0 + p[17] * x1 + p[20] * hx + p[21] * hy,
        p[18] * x0 + p[19] * x1 + p[22] * hx + p[23] * hy,
    )  # fmt: skip


@nb.njit(LAW_SIGNATURE, cache=True, error_model="numpy")
def passivity_kernel(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    """Eq. 4 for robots ``i0 ≤ i < i1`` of a team at one control tick (see
    :data:`~formationlab.laws.base.LAW_SIGNATURE` for the arguments); ``state`` holds each
    robot's filter state x̂ (N, 2), advanced in place by one period.

    Examples
    --------
    Two robots in a chain, robot 1's hand 1 m ahead of its slot, the filter started as the
    engine starts it (x̂̇(0) = 0):

    >>> from formationlab.comms import build_topology
    >>> top = build_topology("chain", 2)
    >>> eh, ev, nu = np.array([[1.0, 0.0], [0.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2))
    >>> gains = PASSIVITY.parse_gains({})
    >>> state = np.ascontiguousarray(PASSIVITY.initial_state(gains, eh))
    >>> passivity_kernel(PASSIVITY.pack(gains, 0.01), eh, ev, top.ptr, top.idx, eh[top.idx],
    ...                  ev[top.idx], state, nu, 0, 2)
    >>> nu[:, 0].tolist(), state[:, 0].round(6).tolist()
    ([-1.5, 0.5], [0.2, 0.0])
    """
    # params: KG+P (0:4), D (4:8), KF (8:12), PA (12:16), Φ (16:20), Γ (20:24), row-major 2×2
    p = params
    for i in range(i0, i1):
        deg = ptr[i + 1] - ptr[i]
        dx = deg * eh[i, 0]
        dy = deg * eh[i, 1]
        for e in range(ptr[i], ptr[i + 1]):
            dx -= nh[e, 0]
            dy -= nh[e, 1]
        nu[i, 0], nu[i, 1], state[i, 0], state[i, 1] = passivity_nu(
            p, eh[i, 0], eh[i, 1], ev[i, 0], ev[i, 1], dx, dy, state[i, 0], state[i, 1]
        )


def _check(gains: dict, prefix: str) -> dict:
    """A Hurwitz, Q > 0 and the P they give: solved once, kept with the gains as ``P``."""
    return {"P": solve_p(gains["A"], gains["Q"])}


def _p(gains: dict) -> np.ndarray:
    return gains["P"] if "P" in gains else solve_p(gains["A"], gains["Q"])


def _pack(gains: dict, control_period: float) -> np.ndarray:
    A = as_matrix(gains["A"])
    P = _p(gains)
    phi, gamma = filter_matrices(A, control_period)
    blocks = [as_matrix(gains["kg"]) + P, as_matrix(gains["d"]), as_matrix(gains["kf"]), P @ A]
    return np.concatenate([b.ravel() for b in [*blocks, phi, gamma]])


def _initial_state(gains: dict, position_error: np.ndarray) -> np.ndarray:
    A = as_matrix(gains["A"])
    return -np.linalg.solve(A, np.asarray(position_error, dtype=float).T).T


def _resolve(gains: dict) -> dict:
    return {"P": _p(gains)}


def _linear(gains: dict) -> LinearLaw:
    A = as_matrix(gains["A"])
    P = _p(gains)
    kg, d, kf = (as_matrix(gains[k]) for k in ("kg", "d", "kf"))
    return LinearLaw(kg + P, d, kf, np.zeros((2, 2)), filter_A=A, filter_out=P @ A)


PASSIVITY = register_law(
    Law(
        name="passivity",
        description="passivity-based: a filtered error replaces the velocity terms",
        equation="paper Eq. 4",
        gains=GAINS,
        kernel=passivity_kernel,
        state_size=2,
        pack=_pack,
        initial_state=_initial_state,
        check=_check,
        resolve=_resolve,
        derived=("P",),
        linear=_linear,
    )
)

"""Mean-square stability under packet loss: does the team's error stay bounded on average?

The engine loses each message (one directed edge, one control tick) with probability p,
independently, and the receiver keeps the last message it got (DESIGN §"comms"). Each edge
then carries a held message ``r_e`` (the neighbour's position and velocity error) in the state,
and one tick is ``Y_{k+1} = F(δ_k) Y_k``, ``Y = [X, r_1 … r_E]``, with δ_e = 1 when e's
message arrives:

    r_e⁺ = r_e + δ_e (m_e X − r_e),   ν = own X + Σ_e K_e r_e⁺,   X' = base X + B ν

(:class:`~formationlab.analysis.predict.Lifted` gives base, B, own, the message rows m_e and
the weights K_e). F is affine in δ: ``F(δ) = F₀ + Σ_e δ_e T_e Q_e`` with each term of rank
2d. With the δ_e independent Bernoulli(q = 1 − p), the second moment ``P_k = E[Y_k Y_kᵀ]``
evolves by a linear operator

    𝓛(P) = F̄ P F̄ᵀ + q (1 − q) Σ_e (T_e Q_e) P (T_e Q_e)ᵀ,    F̄ = F₀ + q Σ_e T_e Q_e

and the team is mean-square stable iff ρ(𝓛) < 1 (Costa, Fragoso & Marques, *Discrete-Time
Markov Jump Linear Systems*, 2005, Thm. 3.9, for i.i.d. jumps). E‖e_k‖² then decays as
ρ(𝓛)^k: at ``ln ρ(𝓛) / (2T)`` per second for the error itself. F̄ alone (the mean) can be
stable while 𝓛 is not: a run converges on average and yet its spread grows.

𝓛 is applied without forming it (``dim(Y)²`` unknowns; ARPACK for its few eigenvalues of
largest modulus). Only the synchronous order is modelled: in sequential order a robot's
input depends on the messages its earlier neighbours received this tick, so F is not
affine in δ.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> needy = {"law": {"name": "coupled", "kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2},
...          "integration": {"control_period": 0.1}}
>>> m = mean_square(parse_scenario({**needy, "comms": {"loss": 0.3}}))
>>> m.stable, m.critical_loss, round(m.decay_rate_per_s, 3)
(True, 0.42, 0.061)
>>> mean_square(parse_scenario({**needy, "comms": {"loss": 0.5}})).stable
False
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.analysis.predict import (
    Lifted,
    _decoupled,
    _moving_axes,
    _setting,
    lift,
    lifted_size,
)
from formationlab.scenario import Scenario

__all__ = [
    "JumpModel",
    "MeanSquare",
    "critical_loss",
    "jump_model",
    "kronecker_operator",
    "mean_square",
    "mean_square_stable",
    "second_moment_radius",
]

#: Largest jump-model state solved (its second moment has dim² unknowns).
MAX_STATES = 700
#: Loss probabilities scanned for the critical loss before bisection.
_SCAN = np.round(np.arange(0.05, 1.0, 0.05), 2)


@dataclass(frozen=True)
class JumpModel:
    """``F(δ) = F₀ + Σ_e δ_e T_e Q_e`` of one setting (see the module docstring).

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> model.n_x, model.period, model.T.shape  # 6 states, 6 directed edges
    (6, 0.1, (6, 18, 2))
    """

    hold: np.ndarray  # F₀: every message lost, the held ones kept
    T: np.ndarray  # E × dim × 2d
    Q: np.ndarray  # E × 2d × dim
    n_x: int  # states of the no-loss model (the rest are held messages)
    period: float

    @property
    def dim(self) -> int:
        return len(self.hold)

    def matrix(self, arrived: np.ndarray) -> np.ndarray:
        """``F(δ)`` for the arrivals ``arrived`` (E booleans)."""
        out = self.hold.copy()
        for e in np.flatnonzero(arrived):
            out += self.T[e] @ self.Q[e]
        return out

    def mean(self, q: float) -> np.ndarray:
        """F̄ at arrival probability q."""
        return self.hold + q * np.einsum("eij,ejk->ik", self.T, self.Q)


def jump_model(lifted: Lifted) -> JumpModel:
    """The jump model of a synchronous lifted model (see the module docstring).

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> model.hold.shape  # Y = [X, r_1 … r_6]: 6 + 6·2 states
    (18, 18)
    """
    n_x = len(lifted.base)
    n_e, two_d = len(lifted.edges), 2 * lifted.d
    dim = n_x + n_e * two_d
    held = slice(n_x, dim)
    # ν = own X + K r⁺, r⁺ = r + D (S X − r): C maps r⁺ into Y' = [base X + B ν, r⁺]
    K = np.zeros((lifted.own.shape[0], n_e * two_d))
    for e, (i, _) in enumerate(lifted.edges):
        K[i * lifted.d : (i + 1) * lifted.d, e * two_d : (e + 1) * two_d] = lifted.gains[e]
    C = np.zeros((dim, n_e * two_d))
    C[:n_x] = lifted.inputs @ K
    C[held] = np.eye(n_e * two_d)
    hold = np.zeros((dim, dim))
    hold[:n_x, :n_x] = lifted.base + lifted.inputs @ lifted.own
    hold[:, held] += C  # r⁺ = r when nothing arrives
    T = np.stack([C[:, e * two_d : (e + 1) * two_d] for e in range(n_e)]) if n_e else (
        np.zeros((0, dim, two_d))
    )  # fmt: skip
    Q = np.zeros((n_e, two_d, dim))
    for e in range(n_e):
        Q[e, :, :n_x] = lifted.messages[e]
        Q[e, :, n_x + e * two_d : n_x + (e + 1) * two_d] = -np.eye(two_d)
    return JumpModel(hold, T, Q, n_x, lifted.period)


def _read(model: JumpModel) -> np.ndarray:
    """The states another state reads. The rest never act: the oldest inputs of a delay line
    no latency reaches, or a held message's velocity under a law without velocity gains
    (it only decays, at 1 − q, the faster the more arrives). Dropping them keeps F̄ from
    being defective (repeated eigenvalues 0 and 1 − q)."""
    pattern = (np.abs(model.hold) + np.abs(np.einsum("eij,ejk->ik", model.T, model.Q))) > 0
    np.fill_diagonal(pattern, False)
    keep = np.ones(model.dim, dtype=bool)
    while True:
        used = keep & pattern[keep].any(axis=0)
        if np.array_equal(used, keep):
            return np.flatnonzero(keep)
        keep = used


def kronecker_operator(model: JumpModel, loss: float) -> np.ndarray:
    """𝓛 as a ``dim² × dim²`` matrix (row-major vec): for checking, and tiny models.

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 2}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> import numpy as np
    >>> L = kronecker_operator(model, 0.3)  # two robots: 4 + 2·2 states, 12² unknowns
    >>> L.shape, round(float(np.abs(np.linalg.eigvals(L)).max()), 6)
    ((144, 144), 0.991349)
    >>> round(second_moment_radius(model, 0.3), 6)  # the same, without forming 𝓛
    0.991349
    """
    q = 1.0 - loss
    jumps = [t @ qq for t, qq in zip(model.T, model.Q, strict=True)]
    return _dense_operator(model.mean(q), jumps, q * (1.0 - q))


def _dense_operator(mean: np.ndarray, jumps: list[np.ndarray], spread: float) -> np.ndarray:
    """``F̄⊗F̄ + q(1−q) Σ_e (T_eQ_e)⊗(T_eQ_e)``."""
    out = np.kron(mean, mean)
    for tq in jumps:
        out += spread * np.kron(tq, tq)
    return out


def _reachable(hold: np.ndarray, T: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """An orthonormal basis of the smallest subspace that holds the range of T and is
    invariant under F₀ — hence under every F(δ), whose jumps write into the range of T.
    What lies outside evolves by F₀ alone, whatever arrives: a delay line's copies of a
    state that are not consistent with its inputs, which die out (a Jordan block at 0,
    which no eigenvector basis resolves)."""
    scale = max(float(np.linalg.norm(hold, 2)), 1.0)
    U, sv, _ = np.linalg.svd(T, full_matrices=False)
    basis = U[:, sv > tol * max(float(sv.max(initial=0.0)), 1e-300)]
    new = basis
    while new.shape[1] and basis.shape[1] < len(hold):
        V = hold @ new
        for _ in range(2):  # twice is enough (Kahan): orthogonal to the basis to rounding
            V -= basis @ (basis.T @ V)
        U, sv, _ = np.linalg.svd(V, full_matrices=False)
        new = U[:, sv > tol * scale]
        basis = np.hstack([basis, new])
    return basis


@dataclass(frozen=True)
class _Reduced:
    """The jump model on its acting, reachable states, and the second-moment radius of all
    that was left out (it evolves without jumps, or only decays)."""

    mean: np.ndarray
    T: np.ndarray  # dim × R, every edge's columns
    Q: np.ndarray  # R × dim
    left_out: float


def _reduce(model: JumpModel, q: float) -> _Reduced:
    mean_full = model.mean(q)
    spread = q * (1.0 - q)
    keep = _read(model)
    dropped = np.setdiff1d(np.arange(model.dim), keep)
    # a state nobody reads evolves by its own diagonal: E[F_jj(δ)²]
    tq_diag = np.einsum("eij,eji->ei", model.T, model.Q) if len(model.T) else np.zeros((0, 0))
    own = [mean_full[j, j] ** 2 + spread * float(np.sum(tq_diag[:, j] ** 2)) for j in dropped]
    R = model.Q.shape[0] * model.Q.shape[1]
    T = model.T[:, keep, :].transpose(1, 0, 2).reshape(len(keep), R)
    Q = model.Q[:, :, keep].reshape(R, len(keep))
    hold = model.hold[np.ix_(keep, keep)]
    W = _reachable(hold, T)
    if W.shape[1] < len(keep):
        import scipy.linalg

        rest = scipy.linalg.null_space(W.T)
        own.append(float(np.max(np.abs(np.linalg.eigvals(rest.T @ hold @ rest)))) ** 2)
    mean = W.T @ mean_full[np.ix_(keep, keep)] @ W
    return _Reduced(mean, W.T @ T, Q @ W, max(own, default=0.0))


class _Loop:
    """The losses' loop around the mean at one arrival probability q.

    With ``Y_e = Q_e P Q_eᵀ``, a λ > ρ(F̄)² is an eigenvalue of 𝓛 when the
    ``E (2d)²``-square matrix G(λ) of ``Y_e = q(1−q) Σ_f Q_e (λ − F̄·F̄ᵀ)⁻¹(T_f Y_f T_fᵀ) Q_eᵀ``
    has the eigenvalue 1. G(λ) is positive and decreases with λ, so ρ(𝓛) is where ρ(G(λ))
    falls through 1, and ρ(𝓛) < 1 iff ρ(F̄) < 1 and ρ(G(1)) < 1. With ``F̄ = V Λ V⁻¹`` the
    Stein inverse is elementwise, ``1/(λ − Λ_i Λ_j)``: a few dense products per λ on the
    reachable, acting states (:func:`_reduce`) instead of an eigenproblem with dim²
    unknowns (tested equal to the dense operator).
    """

    def __init__(self, model: JumpModel, loss: float):
        q = 1.0 - loss
        self.spread = q * (1.0 - q)
        red = _reduce(model, q)
        lam, V = np.linalg.eig(red.mean)
        self.floor = max(float(np.max(np.abs(lam), initial=0.0)) ** 2, red.left_out)
        two_d = model.Q.shape[1]
        R = model.Q.shape[0] * two_d
        self.dense = None
        self.A = None
        if self.spread == 0.0 or R == 0:
            return
        if np.linalg.cond(V) > 1e10:  # no eigenvector basis: the dense operator, if small
            if len(lam) > 40:
                raise ValueError(f"no eigenvector basis of the {len(lam)}-state mean model")
            blocks = [slice(e * two_d, (e + 1) * two_d) for e in range(model.Q.shape[0])]
            jumps = [red.T[:, b] @ red.Q[b] for b in blocks]
            dense = _dense_operator(red.mean, jumps, self.spread)
            self.dense = max(float(np.max(np.abs(np.linalg.eigvals(dense)))), red.left_out)
            return
        U = np.linalg.solve(V, red.T)  # dim × R
        QV = red.Q @ V  # R × dim
        self.A = (QV[:, None, :] * U.T[None, :, :]).reshape(R * R, -1)  # [(r, α), i]
        self.outer = lam[:, None] * lam[None, :]
        block = np.arange(R) // two_d
        self.same = block[:, None] == block[None, :]  # r and s on one edge
        self.R = R

    def small_gain(self, value: float) -> float:
        """ρ(G(λ)) for λ = ``value`` > ρ(F̄)²."""
        R = self.R
        full = self.A @ (1.0 / (value - self.outer)) @ self.A.T  # [(r, α), (s, β)]
        g = full.reshape(R, R, R, R).transpose(0, 2, 1, 3)[self.same][:, self.same]
        return float(np.max(np.abs(np.linalg.eigvals(self.spread * g.real))))

    def stable(self) -> bool:
        if self.dense is not None:
            return self.dense < 1.0 - 1e-12
        if self.floor >= 1.0 - 1e-12:
            return False
        return self.A is None or self.small_gain(1.0) < 1.0

    def radius(self) -> float:
        """ρ(𝓛): where ρ(G(λ)) falls through 1 (Brent's method, to 1e-9 relative)."""
        import scipy.optimize

        if self.dense is not None:
            return self.dense
        if self.A is None:
            return self.floor
        lo = max(self.floor * (1 + 1e-12), 1e-12)
        if self.small_gain(lo) < 1.0:
            return self.floor  # the losses do not reach the slowest mode of the mean
        hi = max(1.0, 2.0 * lo)
        while self.small_gain(hi) >= 1.0:
            lo, hi = hi, 2.0 * hi
        return float(
            scipy.optimize.brentq(
                lambda value: self.small_gain(value) - 1.0, lo, hi, xtol=1e-12, rtol=1e-9
            )
        )


def second_moment_radius(model: JumpModel, loss: float) -> float:
    """ρ(𝓛) of the jump model at loss probability ``loss`` (see :class:`_Loop`).

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> round(second_moment_radius(model, 0.3), 6)  # the same as kronecker_operator's
    0.98272
    """
    return _Loop(model, loss).radius()


def mean_square_stable(model: JumpModel, loss: float) -> bool:
    """Whether ρ(𝓛) < 1 at loss probability ``loss`` (one small-gain test).

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> mean_square_stable(model, 0.3), mean_square_stable(model, 0.6)
    (True, False)
    """
    return _Loop(model, loss).stable()


@dataclass(frozen=True)
class MeanSquare:
    """Mean-square stability of a setting under its packet loss.

    Examples
    --------
    >>> m = MeanSquare(loss=0.1, spectral_radius=0.99, period=0.1, critical_loss=0.4)
    >>> m.stable, round(m.decay_rate_per_s, 4)
    (True, 0.0503)
    >>> m.as_dict()["second_moment_radius"]
    0.99
    """

    loss: float
    spectral_radius: float | None  # ρ(𝓛) per tick (None: not computed, see ``why``)
    period: float
    critical_loss: float | None  # smallest loss that is not mean-square stable (None: none)
    why: str | None = None  # why it was not computed

    @property
    def stable(self) -> bool | None:
        return None if self.spectral_radius is None else self.spectral_radius < 1.0 - 1e-12

    @property
    def decay_rate_per_s(self) -> float | None:
        """Of the error's root mean square: −ln ρ(𝓛) / (2T)."""
        if self.spectral_radius is None:
            return None
        return -math.log(max(self.spectral_radius, 1e-300)) / (2.0 * self.period)

    def as_dict(self) -> dict[str, Any]:
        return {
            "loss": self.loss,
            "stable": self.stable,
            "second_moment_radius": None if self.spectral_radius is None else round(
                self.spectral_radius, 9
            ),
            "decay_rate_per_s": None if self.decay_rate_per_s is None else round(
                self.decay_rate_per_s, 6
            ),
            "critical_loss": self.critical_loss,
            "why_not": self.why,
        }  # fmt: skip


def _jump_models(scenario: Scenario) -> list[JumpModel] | str:
    """One jump model per axis of the operating point, or why there is none."""
    if scenario.comms.order != "synchronous":
        return "sequential order: a robot's input depends on this tick's arrivals of others"
    axes = _moving_axes(_setting(scenario))
    states = max(_states(axis) for axis in axes)
    if states > MAX_STATES:
        return (
            f"{states} states with the held messages (more than {MAX_STATES}): too large to "
            "solve for its second moment"
        )
    return [jump_model(lift(axis)) for axis in axes]


def _states(s) -> int:
    """The jump model's size, before building it (a large team's would not fit): the lifted
    model's and a held message per directed edge."""
    d = 1 if _decoupled(s) else 2
    return lifted_size(s) + len(s.idx) * 2 * d


def mean_square(scenario: Scenario, critical: bool = True) -> MeanSquare:
    """ρ(𝓛) at the scenario's loss, and (``critical``) the smallest loss probability that is
    not mean-square stable, to 0.01 (scanned in steps of 0.05, then bisected: the stable
    losses need not be an interval; None when every loss below 1 is stable; 0.0 when not
    even p = 0 is). The worst axis decides.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2},
    ...                      "comms": {"loss": 0.3}})
    >>> m = mean_square(sc)
    >>> m.stable, m.critical_loss, round(m.decay_rate_per_s, 4)
    (True, 0.51, 0.0872)
    >>> mean_square(sc.with_overrides({"comms.order": "sequential"})).why
    "sequential order: a robot's input depends on this tick's arrivals of others"
    """
    loss = float(scenario.comms.loss)
    models = _jump_models(scenario)
    T = scenario.compile().timing.control_period
    if isinstance(models, str):
        return MeanSquare(loss, None, T, None, models)
    rho = max(second_moment_radius(m, loss) for m in models)
    crit = critical_loss(models) if critical else None
    return MeanSquare(loss, rho, T, crit)


def critical_loss(models: list[JumpModel]) -> float | None:
    """The smallest loss probability at which one of ``models`` is not mean-square stable
    (see :func:`mean_square`).

    Examples
    --------
    >>> from formationlab.analysis.predict import _setting, lift
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "law": {"kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2}})
    >>> model = jump_model(lift(_setting(sc)))
    >>> critical_loss([model])
    0.51
    """

    def stable(p: float) -> bool:
        return all(mean_square_stable(m, p) for m in models)

    if not stable(0.0):
        return 0.0
    lo = 0.0
    for p in _SCAN:
        if not stable(float(p)):
            hi = float(p)
            break
        lo = float(p)
    else:
        return None
    while hi - lo > 0.01 + 1e-12:
        mid = round(0.5 * (lo + hi), 4)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return round(hi, 2)

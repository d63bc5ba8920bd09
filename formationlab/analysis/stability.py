"""Closed-form stability bounds of PD formation laws, mode by mode.

With scalar gains on a ring, the error dynamics split into N decoupled modes (the ring
Laplacian's eigenvectors), each a double integrator under PD (:func:`closed_form` applies the
same to any law whose linearization is PD, on any undirected topology):

    ẍ = −k_p x − k_d ẋ,   k_p = k_g + k_f λ_k,   k_d = d_g + d_f λ_k,   λ_k = 2 − 2cos(2πk/N).

- continuous time: stable for every positive gain;
- zero-order-hold sampling at period T (exact discretisation of ḧ = ν held): stable iff
  ``k_p T/2 < k_d < 2/T`` — the bound ``T* = min_k min(2/k_d, 2k_d/k_p)``;
- a delay τ on the whole control: stable iff ``τ < arctan(k_d ω/k_p)/ω`` with
  ``ω² = (k_d² + sqrt(k_d⁴ + 4k_p²))/2`` (the crossover frequency) — the bound τ*.

Examples
--------
>>> round(sampling_bound(1.0, 2.0, 0.5, 0.5, 5), 4)
0.5251
>>> round(delay_margin(1.0, 2.0, 0.5, 0.5, 5), 4)
0.3567
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from formationlab.comms import ring_eigenvalues

if TYPE_CHECKING:
    from formationlab.compiled import CompiledScenario

__all__ = [
    "ModeBounds",
    "closed_form",
    "delay_margin",
    "mode_gains",
    "sampling_bound",
    "stability_report",
]


def mode_gains(kg: float, dg: float, kf: float, df: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(k_p, k_d)`` of every ring mode k = 0…N−1.

    Examples
    --------
    The paper's default gains on a ring of five (mode k has Laplacian eigenvalue λ_k):

    >>> kp, kd = mode_gains(kg=1.0, dg=2.0, kf=0.5, df=0.5, n=5)
    >>> kp.round(3).tolist(), kd.round(3).tolist()
    ([1.0, 1.691, 2.809, 2.809, 1.691], [2.0, 2.691, 3.809, 3.809, 2.691])
    """
    lam = ring_eigenvalues(n)
    return kg + kf * lam, dg + df * lam


def _mode_sampling_bound(kp: float, kd: float) -> float:
    return min(2.0 / kd, 2.0 * kd / kp)


def _mode_delay_margin(kp: float, kd: float) -> float:
    omega = math.sqrt((kd * kd + math.sqrt(kd**4 + 4.0 * kp * kp)) / 2.0)
    return math.atan(kd * omega / kp) / omega


def sampling_bound(kg: float, dg: float, kf: float, df: float, n: int) -> float:
    """Largest zero-order-hold control period T* [s] keeping every mode stable.

    Examples
    --------
    >>> round(sampling_bound(kg=1.0, dg=2.0, kf=0.5, df=0.5, n=5), 4)  # the fastest mode binds
    0.5251
    """
    kp, kd = mode_gains(kg, dg, kf, df, n)
    return float(min(_mode_sampling_bound(p, d) for p, d in zip(kp, kd, strict=True)))


def delay_margin(kg: float, dg: float, kf: float, df: float, n: int) -> float:
    """Largest delay τ* [s] on the whole control keeping every mode stable.

    Examples
    --------
    >>> round(delay_margin(kg=1.0, dg=2.0, kf=0.5, df=0.5, n=5), 4)
    0.3567
    """
    kp, kd = mode_gains(kg, dg, kf, df, n)
    return float(min(_mode_delay_margin(p, d) for p, d in zip(kp, kd, strict=True)))


@dataclass(frozen=True)
class ModeBounds:
    """Per-mode gains, continuous-time roots and bounds, and which mode limits each bound.

    Examples
    --------
    >>> b = stability_report(kg=1.0, dg=2.0, kf=0.5, df=0.5, n=5)
    >>> round(b.slowest_decay, 3), round(b.sampling_limit[0], 4), b.sampling_limit[1]
    (1.0, 0.5251, 2)
    >>> b.explain(control_period=0.4, latency=0.0).split(". ")[-1]
    'control period 0.4 s > T*/2: poorly damped'
    """

    eigenvalues: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    decay_rate: np.ndarray  # −max Re(root) per mode [1/s]
    damping_ratio: np.ndarray
    sampling: np.ndarray  # T* per mode
    delay: np.ndarray  # τ* per mode

    @property
    def slowest_decay(self) -> float:
        return float(self.decay_rate.min())

    @property
    def sampling_limit(self) -> tuple[float, int]:
        k = int(np.argmin(self.sampling))
        return float(self.sampling[k]), k

    @property
    def delay_limit(self) -> tuple[float, int]:
        k = int(np.argmin(self.delay))
        return float(self.delay[k]), k

    def explain(self, control_period: float, latency: float) -> str:
        """One paragraph saying whether (and through which mode) a setting is stable."""
        t_star, kt = self.sampling_limit
        d_star, kd = self.delay_limit
        parts = [
            f"slowest mode decays at {self.slowest_decay:.3g}/s",
            f"sampling stable up to T* = {t_star:.3g} s "
            f"(mode {kt}, λ = {self.eigenvalues[kt]:.3g})",
            f"delay stable up to τ* = {d_star:.3g} s (mode {kd}, λ = {self.eigenvalues[kd]:.3g})",
        ]
        verdicts = []
        if control_period >= t_star:
            verdicts.append(f"control period {control_period:g} s ≥ T*: diverges")
        elif control_period > 0.5 * t_star:
            verdicts.append(f"control period {control_period:g} s > T*/2: poorly damped")
        if latency >= d_star:
            verdicts.append(f"latency {latency:g} s ≥ τ*: oscillates and diverges")
        elif latency > 0.5 * d_star:
            verdicts.append(f"latency {latency:g} s > τ*/2: oscillatory")
        return "; ".join(parts) + (". " + "; ".join(verdicts) if verdicts else ". Stable.")


def stability_report(kg: float, dg: float, kf: float, df: float, n: int) -> ModeBounds:
    """Every mode's gains, roots and bounds for the coupled law with scalar gains on a ring.

    Examples
    --------
    >>> b = stability_report(kg=1.0, dg=2.0, kf=0.5, df=0.5, n=5)
    >>> b.eigenvalues.round(3).tolist()  # the ring's Laplacian eigenvalues
    [0.0, 1.382, 3.618, 3.618, 1.382]
    >>> round(b.delay_limit[0], 4)
    0.3567
    """
    return _mode_bounds(ring_eigenvalues(n), kg, dg, kf, df)


def closed_form(compiled: CompiledScenario) -> ModeBounds | None:
    """The per-mode closed-form bounds of a compiled scenario, when they exist.

    They exist for any law whose small-error linearization
    (:class:`~formationlab.laws.base.LinearLaw`) is a PD law without a filter, with gains that
    are multiples of I, on any undirected topology: the modes are then the Laplacian's
    eigenvectors, ``k_p = own_p + nbr_p λ``, ``k_d = own_d + nbr_d λ``. None otherwise (the
    linear predictor still applies).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> bounds = closed_form(parse_scenario({"law": {"name": "saturated"}}).compile())
    >>> round(bounds.sampling_limit[0], 4)                    # mode 0: k_d = 2, k_p = 1
    1.0
    >>> closed_form(parse_scenario({"law": {"name": "passivity"}}).compile()) is None
    True
    """
    law = compiled.law
    if law.linear is None:
        return None
    lin = law.linear(dict(compiled.gains))
    if lin.filter_A is not None:
        return None
    mats = (lin.own_p, lin.own_d, lin.nbr_p, lin.nbr_d)
    if not all(np.array_equal(m, m[0, 0] * np.eye(2)) for m in mats):
        return None
    if compiled.scenario.topology == "ring":
        lam = ring_eigenvalues(compiled.n_robots)  # mode k is the k-th Fourier mode
    else:
        lap = compiled.topology.laplacian()
        if not np.array_equal(lap, lap.T):
            return None
        lam = np.clip(np.linalg.eigvalsh(lap), 0.0, None)
    kg, dg, kf, df = (float(m[0, 0]) for m in mats)
    return _mode_bounds(lam, kg, dg, kf, df)


def _mode_bounds(lam: np.ndarray, kg: float, dg: float, kf: float, df: float) -> ModeBounds:
    kp, kd = kg + kf * lam, dg + df * lam
    roots = [np.roots([1.0, d, p]) for p, d in zip(kp, kd, strict=True)]
    return ModeBounds(
        eigenvalues=lam,
        kp=kp,
        kd=kd,
        decay_rate=np.array([-max(r.real) for r in roots]),
        damping_ratio=kd / (2.0 * np.sqrt(kp)),
        sampling=np.array([_mode_sampling_bound(p, d) for p, d in zip(kp, kd, strict=True)]),
        delay=np.array([_mode_delay_margin(p, d) for p, d in zip(kp, kd, strict=True)]),
    )

"""Rest-to-rest speed profiles built from the quintic smoothstep.

With ``σ(u) = 10u³ − 15u⁴ + 6u⁵`` (:func:`smoothstep5`) and its integral
``Σ(u) = u⁴(5/2 − 3u + u²)``, a length ``L`` is covered by (:class:`SpeedProfile`)::

    ṡ(t) = V_p [σ(t/T) − σ((t − t₁)/T)]
    s(t) = V_p T [Σ(t/T) − Σ((t − t₁)/T)]
    s̈(t) = (V_p/T) [σ'(t/T) − σ'((t − t₁)/T)]

with ``T = 15 V_p / (8 a_max)`` and ``t₁ = L / V_p``; see :mod:`formationlab.reference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SpeedProfile", "smoothstep5"]


def smoothstep5(u: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep ``σ(u) = 10u³ − 15u⁴ + 6u⁵`` and its first two derivatives.

    ``u`` is clipped to ``[0, 1]``, so ``σ`` is 0 before and 1 after the step and both
    derivatives are 0 outside it (they vanish at the ends, so the result is C² in ``u``).

    Parameters
    ----------
    u : array_like
        Normalised time.

    Returns
    -------
    sigma, dsigma, ddsigma : numpy.ndarray
        ``σ(u)``, ``σ'(u)`` and ``σ''(u)``, shaped like ``u``. The peak of ``σ'`` is 15/8 at
        ``u = 1/2``.

    Examples
    --------
    >>> s, ds, dds = smoothstep5([-1.0, 0.0, 0.5, 1.0, 2.0])
    >>> s.tolist()
    [0.0, 0.0, 0.5, 1.0, 1.0]
    >>> ds.tolist()
    [0.0, 0.0, 1.875, 0.0, 0.0]
    >>> dds.tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0]
    """
    x = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    w = 1.0 - x
    sigma = np.clip(x**3 * (10.0 - 15.0 * x + 6.0 * x * x), 0.0, 1.0)
    dsigma = 30.0 * x * x * w * w
    # + 0.0 turns the −0.0 produced at u = 1 into 0.0.
    ddsigma = 60.0 * x * w * (1.0 - 2.0 * x) + 0.0
    return sigma, dsigma, ddsigma


def _smoothstep5_integral(u: np.ndarray) -> np.ndarray:
    """``∫₀ᵘ σ``, continued as 0 before the step and linearly (slope 1) after it."""
    x = np.clip(u, 0.0, 1.0)
    inside = x**4 * (2.5 - 3.0 * x + x * x)
    return np.where(u >= 1.0, u - 0.5, inside)


@dataclass(frozen=True)
class SpeedProfile:
    """Rest-to-rest time law ``s(t)`` along a length, with quintic smoothstep ramps.

    Build it with :meth:`fit`; see the module docstring for the formulas.

    Parameters
    ----------
    length : float
        Distance (or angle) covered, > 0.
    peak_speed : float
        ``V_p``, the speed reached (the cruise speed, or less for a short length).
    ramp_time : float
        ``T``, the duration of each ramp.

    Examples
    --------
    >>> p = SpeedProfile.fit(24.0, cruise_speed=0.5, max_accel=0.25)
    >>> p.peak_speed, p.ramp_time, p.duration
    (0.5, 3.75, 51.75)
    >>> short = SpeedProfile.fit(1.0, cruise_speed=0.5, max_accel=0.25)
    >>> round(short.peak_speed, 6), short.cruises
    (0.365148, False)
    >>> s, v, a = short(np.array([0.0, short.duration / 2, short.duration]))
    >>> s.round(9).tolist(), v.round(6).tolist()
    ([0.0, 0.5, 1.0], [0.0, 0.365148, 0.0])
    """

    length: float
    peak_speed: float
    ramp_time: float

    @classmethod
    def fit(cls, length: float, cruise_speed: float, max_accel: float) -> SpeedProfile:
        """The fastest profile with speed ≤ ``cruise_speed`` and ``|s̈|`` ≤ ``max_accel``.

        Parameters
        ----------
        length, cruise_speed, max_accel : float
            All > 0 and finite (already validated by the caller).

        Returns
        -------
        SpeedProfile
        """
        # The two ramps together cover V·T = 15 V² / (8 a); below that there is no cruise.
        peak = min(cruise_speed, math.sqrt(8.0 * max_accel * length / 15.0))
        return cls(length, peak, 15.0 * peak / (8.0 * max_accel))

    @property
    def cruise_time(self) -> float:
        """``t₁``: the time at which the ramp down starts."""
        return self.length / self.peak_speed

    @property
    def duration(self) -> float:
        """Total time from rest to rest."""
        return self.cruise_time + self.ramp_time

    @property
    def cruises(self) -> bool:
        """Whether the profile has a constant-speed phase."""
        # Without a cruise phase t₁ = T mathematically; rounding must not invent one.
        return self.peak_speed * self.ramp_time < self.length * (1.0 - 1e-12)

    def __call__(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate ``s, ṡ, s̈`` at local times ``tau`` (clamped to the profile's span).

        Parameters
        ----------
        tau : numpy.ndarray
            Time since the start of the profile.

        Returns
        -------
        s, s_dot, s_ddot : numpy.ndarray
        """
        tau = np.asarray(tau, dtype=np.float64)
        big_t = self.ramp_time
        up = tau / big_t
        down = (tau - self.cruise_time) / big_t
        sig_up, dsig_up, _ = smoothstep5(up)
        sig_dn, dsig_dn, _ = smoothstep5(down)
        s = self.peak_speed * big_t * (_smoothstep5_integral(up) - _smoothstep5_integral(down))
        # Pin the end exactly: the difference above is only equal to L up to rounding.
        s = np.where(tau >= self.duration, self.length, np.clip(s, 0.0, self.length))
        s = np.where(tau <= 0.0, 0.0, s)
        done = tau >= self.duration
        s_dot = np.where(done, 0.0, self.peak_speed * (sig_up - sig_dn))
        s_ddot = np.where(done, 0.0, self.peak_speed / big_t * (dsig_up - dsig_dn))
        return s, s_dot, s_ddot

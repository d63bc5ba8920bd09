"""Path geometry: chains of lines, arcs and smoothstep curvature ramps.

A path is a chain of :class:`Piece`, each parametrised by its arc length ``σ``. The position
along a line or an arc is in closed form; along a curvature ramp it is a 16-point
Gauss–Legendre quadrature of the unit tangent (error below ``1e-15`` times the piece length).
:func:`smooth_corner` sizes the pair of ramps that replaces a polyline corner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formationlab.reference.profiles import _smoothstep5_integral, smoothstep5

__all__ = ["Piece", "clothoid_corner", "smooth_corner"]

# Gauss–Legendre rule on [0, 1]. On a ramp piece the phase change is at most |Δ|/2 < π/2 and
# the integrand is entire, so 16 nodes give ~2e-16 times the piece length (14 give 3e-15).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(16)
_GL_NODES = 0.5 * (1.0 + _GL_NODES)
_GL_WEIGHTS = 0.5 * _GL_WEIGHTS
# Samples per vectorised quadrature block (bounds the (block, 16) temporaries to ~4 MB).
_GL_BLOCK = 32768


def _ramp_offset(
    phi0: np.ndarray,
    kappa0: np.ndarray,
    ramp: np.ndarray,
    length: np.ndarray,
    sigma: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``∫₀^σ (cos φ, sin φ)`` for ``φ(s) = φ₀ + κ₀ s + Δκ L Σ(s/L)``, by Gauss–Legendre."""
    dx = np.empty(sigma.shape)
    dy = np.empty(sigma.shape)
    for lo in range(0, sigma.size, _GL_BLOCK):
        part = slice(lo, lo + _GL_BLOCK)
        span, size = sigma[part], length[part]
        s = span[:, None] * _GL_NODES  # (n, 16) quadrature points
        u = s / size[:, None]
        # Heading change from the piece start (rotated by φ₀ afterwards: no loss for large φ₀).
        dphi = kappa0[part, None] * s + (ramp[part] * size)[:, None] * (
            u**4 * (2.5 - 3.0 * u + u * u)
        )
        cx = span * (np.cos(dphi) @ _GL_WEIGHTS)
        cy = span * (np.sin(dphi) @ _GL_WEIGHTS)
        cos_0, sin_0 = np.cos(phi0[part]), np.sin(phi0[part])
        dx[part] = cx * cos_0 - cy * sin_0
        dy[part] = cx * sin_0 + cy * cos_0
    return dx, dy


def smooth_corner(turn: float, corner_length: float) -> tuple[float, float]:
    """Size of a corner smoothed by a symmetric pair of smoothstep curvature ramps.

    The corner is ``2 · corner_length`` long. Along the first half the curvature rises from 0
    to ``κ_max = turn / corner_length`` as the quintic smoothstep ``σ(s/ℓ)`` (see
    :func:`smoothstep5`), along the second it falls back as ``σ(2 − s/ℓ)``; since
    ``∫₀¹ σ = 1/2`` the heading turns by exactly ``turn``, and ``κ'`` is 0 at both ends and at
    the apex.

    Parameters
    ----------
    turn : float
        Signed turning angle of the corner (rad), ``|turn| < π``.
    corner_length : float
        Length ``ℓ`` of each of the two ramps (m), > 0.

    Returns
    -------
    tangent_length : float
        Distance from the corner point, along each of its two segments, at which the smoothed
        path leaves the polyline.
    deviation : float
        Distance from the corner point to the smoothed path (reached at the apex).

    Examples
    --------
    >>> [round(v, 6) for v in smooth_corner(math.pi / 2, 1.0)]
    [1.161394, 0.302926]
    >>> smooth_corner(0.0, 1.0)
    (0.0, 0.0)
    """
    angle = abs(turn)
    if angle == 0.0:
        return 0.0, 0.0
    one = np.ones(1)
    # The first ramp, from the origin along +x: its end is the apex.
    x, y = _ramp_offset(
        0.0 * one, 0.0 * one, angle / corner_length * one, corner_length * one, corner_length * one
    )
    # By symmetry the apex lies on the bisector, which is normal to the apex tangent (turn/2).
    half = angle / 2.0
    return float(x[0] + y[0] * math.tan(half)), float(y[0] / math.cos(half))


#: Former name of :func:`smooth_corner`, from when corners were Euler-spiral (clothoid) pairs.
clothoid_corner = smooth_corner


@dataclass(frozen=True)
class Piece:
    """A path piece from ``(x0, y0)``, ``σ ∈ [0, length]``, with curvature and heading

    ``κ(σ) = κ₀ + Δκ σ(σ/L)`` and ``φ(σ) = φ₀ + κ₀σ + Δκ L Σ(σ/L)`` (``L = length``,
    ``σ(·)``, ``Σ(·)`` the quintic smoothstep and its integral). ``ramp = Δκ = 0`` gives lines
    and arcs.

    Examples
    --------
    A half circle of radius 1 (κ₀ = 1) from the origin heading along +x, and a 2 m line:

    >>> half = Piece(length=math.pi, x0=0.0, y0=0.0, phi0=0.0, kappa0=1.0)
    >>> [round(v, 9) + 0.0 for v in half.end()]  # x, y, heading, curvature at its end
    [0.0, 2.0, 3.141592654, 1.0]
    >>> Piece(2.0, x0=1.0, y0=0.0, phi0=0.0).end()
    (3.0, 0.0, 0.0, 0.0)
    """

    length: float
    x0: float
    y0: float
    phi0: float
    kappa0: float = 0.0
    ramp: float = 0.0

    def end(self) -> tuple[float, float, float, float]:
        """Position, tangent angle and curvature at the end of the piece."""
        x, y, phi, kappa, _ = _Path((self,)).evaluate(np.array([self.length]))
        return float(x[0]), float(y[0]), float(phi[0]), float(kappa[0])


class _Path:
    """Arc-length parametrised chain of :class:`Piece` (vectorised evaluation)."""

    def __init__(self, pieces: Sequence[Piece]):
        self.pieces = tuple(pieces)
        lengths = np.array([p.length for p in self.pieces])
        self.length = float(lengths.sum())
        self._s0 = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
        self._len = lengths
        self._x0 = np.array([p.x0 for p in self.pieces])
        self._y0 = np.array([p.y0 for p in self.pieces])
        self._phi0 = np.array([p.phi0 for p in self.pieces])
        self._kappa0 = np.array([p.kappa0 for p in self.pieces])
        self._ramp = np.array([p.ramp for p in self.pieces])

    @property
    def max_abs_curvature(self) -> float:
        # σ is monotone, so κ is monotone along each piece: the extremes are at its ends.
        ends = np.abs(self._kappa0 + self._ramp)
        return float(max(np.abs(self._kappa0).max(), ends.max()))

    @property
    def max_abs_curvature_rate_jump(self) -> float:
        """Largest step of ``dκ/ds`` between consecutive pieces (and at the path's ends).

        ``dκ/ds = (Δκ/L) σ'(σ/L)`` and ``σ'(0) = σ'(1) = 0``, so this is 0 for every path.
        """
        _, d_start, _ = smoothstep5(0.0)
        _, d_end, _ = smoothstep5(1.0)
        rate = self._ramp / self._len
        starts = np.concatenate((rate * d_start, [0.0]))
        ends = np.concatenate(([0.0], rate * d_end))
        return float(np.abs(starts - ends).max())

    def evaluate(
        self, s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, tangent angle, curvature and ``dκ/ds`` at arc lengths ``s``."""
        i = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self.pieces) - 1)
        size = self._len[i]
        sigma = np.clip(s - self._s0[i], 0.0, size)
        phi0, kappa0, ramp = self._phi0[i], self._kappa0[i], self._ramp[i]
        u = sigma / size
        step, dstep, _ = smoothstep5(u)
        phi = phi0 + kappa0 * sigma + ramp * size * _smoothstep5_integral(u)
        kappa = kappa0 + ramp * step
        dkappa = ramp / size * dstep
        x = self._x0[i].copy()
        y = self._y0[i].copy()
        curved = ramp != 0.0
        flat = ~curved
        # Lines and arcs: the chord 2 sin(κσ/2)/κ along the mean direction is exact, has no
        # cancellation for small κσ and reduces to σ for κ = 0.
        half = 0.5 * kappa0[flat] * sigma[flat]
        chord = sigma[flat] * np.sinc(half / np.pi)
        x[flat] += chord * np.cos(phi0[flat] + half)
        y[flat] += chord * np.sin(phi0[flat] + half)
        if curved.any():
            dx, dy = _ramp_offset(
                phi0[curved], kappa0[curved], ramp[curved], size[curved], sigma[curved]
            )
            x[curved] += dx
            y[curved] += dy
        return x, y, phi, kappa, dkappa

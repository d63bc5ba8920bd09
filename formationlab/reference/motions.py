"""Motion of the formation frame: paths, smooth speed profiles and the sampled frame table.

The formation frame has a pose ``(p(t), ψ(t))``. The compiled engine places robot ``i``'s
desired hand point at ``p + R(ψ) d_i`` and only needs the frame sampled on the physics time
grid, as a float64 table with the columns :data:`FRAME_COLUMNS`::

    px, py, vx, vy, ax, ay, psi, psi_dot, psi_ddot

Every column is computed analytically, never by finite differences: in closed form, except
the position along a :class:`Waypoints` corner, which is a 16-point Gauss–Legendre quadrature
of the unit tangent (error below ``1e-15`` times the corner length).

Motions
-------
:class:`Stationary`, :class:`ConstantVelocity` and :class:`PathMotion`, all following the
:class:`Motion` protocol. A :class:`PathMotion` chains primitives: :class:`Forward`,
:class:`Backward`, :class:`TurnLeft`, :class:`TurnRight`, :class:`Waypoints` and :class:`Wait`.

Speed profile
-------------
Each primitive of length ``L`` is traversed with its own rest-to-rest profile
(:class:`SpeedProfile`). With the quintic smoothstep ``σ(u) = 10u³ − 15u⁴ + 6u⁵`` and its
integral ``Σ(u) = u⁴(5/2 − 3u + u²)`` (both clipped: ``σ = 0, Σ = 0`` for ``u ≤ 0`` and
``σ = 1, Σ = u − 1/2`` for ``u ≥ 1``)::

    ṡ(t) = V_p [σ(t/T) − σ((t − t₁)/T)]
    s(t) = V_p T [Σ(t/T) − Σ((t − t₁)/T)]
    s̈(t) = (V_p/T) [σ'(t/T) − σ'((t − t₁)/T)]

with ``T = 15 V_p / (8 a_max)`` (so the peak ``|s̈| = (V_p/T)·15/8`` is exactly ``a_max``),
``t₁ = L / V_p`` and duration ``t₁ + T``. The peak speed is ``V_p = V`` (the cruise speed) when
the two ramps fit, i.e. ``L ≥ 15 V² / (8 a_max)``; otherwise there is no cruise phase and
``V_p = sqrt(8 a_max L / 15)``, which makes ``t₁ = T``. The profile is C² in time, so the
curvature jump between a straight and an arc happens at rest and ``p̈`` stays continuous.

Kinematics along the path ``(t̂, n̂ = t̂ rotated by +90°, curvature κ(s))``::

    ṗ = ṡ t̂,   p̈ = s̈ t̂ + ṡ² κ n̂,   ψ̇ = κ ṡ,   ψ̈ = κ'(s) ṡ² + κ s̈

for the tangent-following primitives; :class:`Backward` and :class:`Wait` keep ``ψ`` fixed.

Limits worth knowing
--------------------
* ``max_accel`` limits ``|s̈|`` only. :class:`Waypoints` corners are not stopped at, so the
  lateral acceleration ``ṡ² κ`` peaks at ``V_p² |Δ| / ℓ`` at the apex of a corner turning by
  ``Δ`` with ramps of length ``ℓ`` (``V_p²/r`` on an arc of radius ``r``); see
  ``PathMotion.lateral_accel_bound``. It is reported, never clamped.
* A :class:`Waypoints` corner turning by ``Δ`` has length ``2ℓ`` (``ℓ = corner_length``) and
  curvature ``κ = (Δ/ℓ) σ(u)`` for ``u = s/ℓ ∈ [0, 1]``, ``(Δ/ℓ) σ(2 − u)`` for ``u ∈ [1, 2]``:
  ``κ``, ``κ'`` and ``κ''`` all vanish at the corner's ends and ``κ'`` vanishes at its apex, so
  every column, ``ψ̈`` included, is continuous (``PathMotion.heading_accel_jump_bound`` is 0).
  ``|κ'|`` peaks at ``(15/8)|Δ|/ℓ²``, so ``|ψ̈|`` reaches about ``(15/8) V_p² |Δ|/ℓ²`` in a
  corner: a slot at distance ``|d|`` from the reference point sees ``|d|`` times that in its
  desired acceleration. Longer ``corner_length`` or a lower cruise speed shrinks it
  quadratically.
* :class:`Waypoints` starts along its first segment. If that is not the current heading, the
  frame first pivots in place (at rest, ``ψ`` following the same smooth profile with
  ``pivot_rate`` and ``pivot_accel``), so ``ψ`` never jumps.

Examples
--------
>>> motion = PathMotion([Forward(4.0), TurnLeft(2.0), Wait(1.0)])
>>> [round(v, 6) + 0.0 for v in motion.final_pose()]
[6.0, 2.0, 1.570796]
>>> table = frame_table(motion, dt=0.01, n_steps=100)
>>> table.shape, table.flags.c_contiguous
((101, 9), True)
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from formationlab.columns import FRAME_COLUMNS
from formationlab.errors import ConfigError
from formationlab.registry import Registry

__all__ = [
    "FRAME_COLUMNS",
    "Backward",
    "ConstantVelocity",
    "Forward",
    "Motion",
    "PathMotion",
    "Primitive",
    "SpeedProfile",
    "Stationary",
    "TurnLeft",
    "TurnRight",
    "Wait",
    "Waypoints",
    "clothoid_corner",
    "frame_table",
    "make_primitive",
    "primitive_kinds",
    "smooth_corner",
    "smoothstep5",
]

Pose = tuple[float, float, float]

# Two waypoints closer than this have no usable direction between them.
_MIN_SEGMENT = 1e-9
# Turns (rad) below this are rounding noise: treated as exactly straight / aligned.
_MIN_TURN = 1e-12
# A corner this close to 180° has no finite smoothing.
_MAX_TURN = math.pi - 1e-9


# --------------------------------------------------------------------------------------------
# Validation helpers


def _real(value: Any, field: str, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(field, value, expected)
    return float(value)


def _positive(value: Any, field: str, what: str, unit: str, hint_zero: str | None = None) -> float:
    expected = f"a finite {what} > 0 {unit}"
    x = _real(value, field, expected)
    if not (math.isfinite(x) and x > 0.0):
        raise ConfigError(field, value, expected, hint_zero if x == 0.0 else None)
    return x


def _finite(value: Any, field: str, what: str) -> float:
    expected = f"a finite {what}"
    x = _real(value, field, expected)
    if not math.isfinite(x):
        raise ConfigError(field, value, expected)
    return x


def _vector(value: Any, size: int, field: str, what: str) -> tuple[float, ...]:
    expected = f"{what} ({size} finite numbers)"
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ConfigError(field, value, expected)
    items = list(value)
    if len(items) != size:
        raise ConfigError(field, value, expected)
    out = []
    for item in items:
        if isinstance(item, bool) or not isinstance(item, numbers.Real):
            raise ConfigError(field, value, expected)
        if not math.isfinite(float(item)):
            raise ConfigError(field, value, expected)
        out.append(float(item))
    return tuple(out)


def _sibling(field: str, name: str) -> str:
    """The path of parameter ``name`` next to the primitive list called ``field``."""
    parent, dot, _ = field.rpartition(".")
    return f"{parent}{dot}{name}"


def _as_times(t: Any) -> np.ndarray:
    times = np.asarray(t, dtype=np.float64)
    if times.ndim == 0:
        times = times[None]
    if times.ndim != 1:
        raise ConfigError("t", f"array of shape {times.shape}", "a 1-D array of times")
    if np.isnan(times).any():
        raise ConfigError("t", "an array containing NaN", "times that are numbers (±inf is fine)")
    return times


def _wrap(angle: float) -> float:
    """Angle in (−π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))


# --------------------------------------------------------------------------------------------
# Smoothstep and speed profile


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


# --------------------------------------------------------------------------------------------
# Geometry: a path is a chain of lines, arcs and smoothstep curvature ramps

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
class _Piece:
    """A path piece from ``(x0, y0)``, ``σ ∈ [0, length]``, with curvature and heading

    ``κ(σ) = κ₀ + Δκ σ(σ/L)`` and ``φ(σ) = φ₀ + κ₀σ + Δκ L Σ(σ/L)`` (``L = length``,
    ``σ(·)``, ``Σ(·)`` the quintic smoothstep and its integral). ``ramp = Δκ = 0`` gives lines
    and arcs.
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
    """Arc-length parametrised chain of :class:`_Piece` (vectorised evaluation)."""

    def __init__(self, pieces: Sequence[_Piece]):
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


# --------------------------------------------------------------------------------------------
# Phases: what a primitive turns into once its start pose is known


class _Phase(ABC):
    duration: float
    length: float

    @abstractmethod
    def evaluate(self, tau: np.ndarray) -> np.ndarray:
        """The frame table rows at local times ``tau`` (already clamped to the phase)."""

    @abstractmethod
    def travelled(self, tau: np.ndarray) -> np.ndarray:
        """Path length covered since the start of the phase."""

    @abstractmethod
    def end_pose(self) -> Pose: ...


class _Travel(_Phase):
    """Motion along a path; ``heading=None`` follows the tangent, a number keeps it fixed."""

    def __init__(self, path: _Path, profile: SpeedProfile, heading: float | None = None):
        self.path = path
        self.profile = profile
        self.heading = heading
        self.duration = profile.duration
        self.length = path.length

    def evaluate(self, tau: np.ndarray) -> np.ndarray:
        s, s_dot, s_ddot = self.profile(tau)
        x, y, phi, kappa, dkappa = self.path.evaluate(s)
        cos_p, sin_p = np.cos(phi), np.sin(phi)
        lateral = s_dot * s_dot * kappa
        out = np.empty((tau.size, 9))
        out[:, 0] = x
        out[:, 1] = y
        out[:, 2] = s_dot * cos_p
        out[:, 3] = s_dot * sin_p
        out[:, 4] = s_ddot * cos_p - lateral * sin_p
        out[:, 5] = s_ddot * sin_p + lateral * cos_p
        if self.heading is None:
            out[:, 6] = phi
            out[:, 7] = kappa * s_dot
            out[:, 8] = dkappa * s_dot * s_dot + kappa * s_ddot
        else:
            out[:, 6] = self.heading
            out[:, 7:] = 0.0
        return out

    def travelled(self, tau: np.ndarray) -> np.ndarray:
        return self.profile(tau)[0]

    def end_pose(self) -> Pose:
        x, y, phi, _ = self.path.pieces[-1].end()
        return x, y, (phi if self.heading is None else self.heading)


class _Pivot(_Phase):
    """Rotation in place by ``angle`` (signed, rad), at rest before and after."""

    def __init__(self, pose: Pose, angle: float, rate: float, accel: float):
        self.pose = pose
        self.sign = math.copysign(1.0, angle)
        self.profile = SpeedProfile.fit(abs(angle), rate, accel)
        self.duration = self.profile.duration
        self.length = 0.0

    def evaluate(self, tau: np.ndarray) -> np.ndarray:
        a, a_dot, a_ddot = self.profile(tau)
        out = np.zeros((tau.size, 9))
        out[:, 0] = self.pose[0]
        out[:, 1] = self.pose[1]
        out[:, 6] = self.pose[2] + self.sign * a
        out[:, 7] = self.sign * a_dot
        out[:, 8] = self.sign * a_ddot
        return out

    def travelled(self, tau: np.ndarray) -> np.ndarray:
        return np.zeros(tau.shape)

    def end_pose(self) -> Pose:
        return self.pose[0], self.pose[1], self.pose[2] + self.sign * self.profile.length


class _Rest(_Phase):
    def __init__(self, pose: Pose, duration: float):
        self.pose = pose
        self.duration = duration
        self.length = 0.0

    def evaluate(self, tau: np.ndarray) -> np.ndarray:
        return _rest_rows(self.pose, tau.size)

    def travelled(self, tau: np.ndarray) -> np.ndarray:
        return np.zeros(tau.shape)

    def end_pose(self) -> Pose:
        return self.pose


def _rest_rows(pose: Pose, n: int) -> np.ndarray:
    out = np.zeros((n, 9))
    out[:, 0], out[:, 1], out[:, 6] = pose
    return out


@dataclass(frozen=True)
class _Limits:
    speed: float
    accel: float
    pivot_rate: float
    pivot_accel: float


def _travel(path: _Path, limits: _Limits, heading: float | None = None) -> _Travel:
    return _Travel(path, SpeedProfile.fit(path.length, limits.speed, limits.accel), heading)


# --------------------------------------------------------------------------------------------
# Primitives


@dataclass(frozen=True)
class Primitive(ABC):
    """A piece of a :class:`PathMotion`, placed where the previous one ended.

    Subclasses are frozen dataclasses validated on construction; a bad value raises
    :class:`~formationlab.errors.ConfigError` naming ``ClassName.field`` (or, through
    :class:`PathMotion` / :func:`make_primitive`, ``motion[i].field``).
    """

    kind: ClassVar[str]

    @abstractmethod
    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        """The phases this primitive is made of when it starts at ``pose``."""

    def _name(self, attribute: str) -> str:
        return f"{type(self).__name__}.{attribute}"

    def _set(self, attribute: str, value: Any) -> None:
        object.__setattr__(self, attribute, value)


_ZERO_LENGTH_HINT = "a zero-length path cannot be traversed; use Wait to stay in place"


@dataclass(frozen=True)
class Forward(Primitive):
    """Straight ahead along the current heading.

    Parameters
    ----------
    distance : float
        Length of the straight (m), finite and > 0.

    Examples
    --------
    >>> PathMotion([Forward(24.0)]).final_pose()
    (24.0, 0.0, 0.0)
    >>> Forward(0.0)
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: Forward.distance: got 0.0, expected a finite distance > 0 m \
(a zero-length path cannot be traversed; use Wait to stay in place)
    """

    kind: ClassVar[str] = "forward"
    distance: float

    def __post_init__(self) -> None:
        name = self._name("distance")
        self._set("distance", _positive(self.distance, name, "distance", "m", _ZERO_LENGTH_HINT))

    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        x, y, psi = pose
        return [_travel(_Path([_Piece(self.distance, x, y, psi)]), limits)]


@dataclass(frozen=True)
class Backward(Primitive):
    """Straight backwards without turning: ``ψ`` stays, the velocity points along ``−ψ``.

    Parameters
    ----------
    distance : float
        Length of the straight (m), finite and > 0.

    Examples
    --------
    >>> motion = PathMotion([Backward(5.0)])
    >>> [round(v, 9) + 0.0 for v in motion.final_pose()]
    [-5.0, 0.0, 0.0]
    """

    kind: ClassVar[str] = "backward"
    distance: float

    def __post_init__(self) -> None:
        name = self._name("distance")
        self._set("distance", _positive(self.distance, name, "distance", "m", _ZERO_LENGTH_HINT))

    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        x, y, psi = pose
        return [_travel(_Path([_Piece(self.distance, x, y, psi + math.pi)]), limits, psi)]


@dataclass(frozen=True)
class _Turn(Primitive):
    radius: float
    angle_deg: float = 90.0
    _sign: ClassVar[float] = 1.0

    def __post_init__(self) -> None:
        self._set("radius", _positive(self.radius, self._name("radius"), "radius", "m"))
        name = self._name("angle_deg")
        expected = "an angle in (0, 360] degrees"
        angle = _real(self.angle_deg, name, expected)
        if not 0.0 < angle <= 360.0:
            raise ConfigError(name, self.angle_deg, expected)
        self._set("angle_deg", angle)

    @property
    def length(self) -> float:
        """Arc length (m)."""
        return self.radius * math.radians(self.angle_deg)

    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        x, y, psi = pose
        piece = _Piece(self.length, x, y, psi, kappa0=self._sign / self.radius)
        return [_travel(_Path([piece]), limits)]


@dataclass(frozen=True)
class TurnLeft(_Turn):
    """Circular arc turning counter-clockwise; the heading follows the tangent.

    Parameters
    ----------
    radius : float
        Arc radius (m), > 0.
    angle_deg : float, default 90
        Turning angle in degrees, in (0, 360].

    Examples
    --------
    >>> [round(v, 9) + 0.0 for v in PathMotion([TurnLeft(3.0)]).final_pose()]
    [3.0, 3.0, 1.570796327]
    """

    kind: ClassVar[str] = "turn_left"
    _sign: ClassVar[float] = 1.0


@dataclass(frozen=True)
class TurnRight(_Turn):
    """Circular arc turning clockwise; the heading follows the tangent.

    Parameters
    ----------
    radius : float
        Arc radius (m), > 0.
    angle_deg : float, default 90
        Turning angle in degrees, in (0, 360].

    Examples
    --------
    >>> [round(v, 9) + 0.0 for v in PathMotion([TurnRight(3.0)]).final_pose()]
    [3.0, -3.0, -1.570796327]
    """

    kind: ClassVar[str] = "turn_right"
    _sign: ClassVar[float] = -1.0


@dataclass(frozen=True)
class Wait(Primitive):
    """Stay at rest.

    Parameters
    ----------
    duration : float
        Time at rest (s), finite and > 0.

    Examples
    --------
    >>> PathMotion([Forward(1.0), Wait(2.5)]).spans[1][1] - PathMotion([Forward(1.0)]).duration
    2.5
    """

    kind: ClassVar[str] = "wait"
    duration: float

    def __post_init__(self) -> None:
        self._set("duration", _positive(self.duration, self._name("duration"), "duration", "s"))

    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        return [_Rest(pose, self.duration)]


@dataclass(frozen=True)
class Waypoints(Primitive):
    """A polyline from the current position through ``points``, with smoothed corners.

    Each corner turning by ``Δ`` is replaced by a symmetric pair of curvature ramps, each
    ``corner_length`` long: the curvature rises from 0 to ``κ_max = |Δ| / corner_length`` as
    the quintic smoothstep and falls back the same way, so the curvature and its derivative
    (hence ``p̈`` and ``ψ̈``) are continuous and the speed does not drop at the corners. The
    heading follows the tangent. The path goes exactly through the last point and passes each
    corner point at the distance given by :func:`smooth_corner`. If the first segment does not
    start along the current heading, the frame first pivots in place (see :class:`PathMotion`).

    Parameters
    ----------
    points : sequence of (x, y)
        World coordinates (m), at least one; consecutive points (and the first point and the
        current position) must differ.
    corner_length : float, default 1.0
        Length of each of the two curvature ramps of a corner (m), > 0: a corner is
        ``2 · corner_length`` long. The two tangent lengths of the corners at
        both ends of a segment must fit on it.

    Examples
    --------
    >>> motion = PathMotion([Waypoints([(10.0, 0.0), (10.0, 10.0)], corner_length=2.0)])
    >>> [round(v, 9) + 0.0 for v in motion.final_pose()]
    [10.0, 10.0, 1.570796327]
    >>> Waypoints([(1.0, 2.0), (1.0, 2.0)])
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: Waypoints.points[1]: got (1.0, 2.0), expected a point \
different from points[0]
    """

    kind: ClassVar[str] = "waypoints"
    points: Sequence[tuple[float, float]]
    corner_length: float = 1.0

    def __post_init__(self) -> None:
        name = self._name("points")
        raw = self.points
        if isinstance(raw, str | bytes) or not isinstance(raw, Sequence | np.ndarray):
            raise ConfigError(name, raw, "a list of (x, y) points")
        points = tuple(_vector(p, 2, f"{name}[{k}]", "a point (x, y)") for k, p in enumerate(raw))
        if not points:
            raise ConfigError(name, raw, "at least one (x, y) point")
        for k in range(1, len(points)):
            gap = math.dist(points[k], points[k - 1])
            if gap <= _MIN_SEGMENT:
                raise ConfigError(
                    f"{name}[{k}]", points[k], f"a point different from points[{k - 1}]"
                )
        self._set("points", points)
        length = _positive(self.corner_length, self._name("corner_length"), "length", "m")
        self._set("corner_length", length)

    def _phases(self, pose: Pose, limits: _Limits, field: str) -> list[_Phase]:
        x, y, psi = pose
        vertices = np.array(((x, y), *self.points))
        seg = np.diff(vertices, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        if lengths[0] <= _MIN_SEGMENT:
            raise ConfigError(
                f"{field}.points[0]",
                self.points[0],
                f"a point different from the current position ({x:.6g}, {y:.6g})",
            )
        units = seg / lengths[:, None]
        turns = self._turns(units, field)
        ell = self.corner_length
        tangents = [0.0, *(smooth_corner(d, ell)[0] for d in turns), 0.0]
        self._check_fit(lengths, tangents, field)

        phases: list[_Phase] = []
        offset = _wrap(math.atan2(units[0, 1], units[0, 0]) - psi)
        if abs(offset) > _MIN_TURN:
            phases.append(_Pivot(pose, offset, limits.pivot_rate, limits.pivot_accel))
            psi += offset
        # Headings accumulate the signed turns so ψ stays continuous (never re-wrapped).
        headings = psi + np.concatenate(([0.0], np.cumsum(turns)))
        pieces: list[_Piece] = []
        for j in range(len(lengths)):
            start = vertices[j] + tangents[j] * units[j]
            straight = lengths[j] - tangents[j] - tangents[j + 1]
            if straight > 0.0:
                pieces.append(_Piece(straight, *start, headings[j]))
            if j + 1 < len(lengths) and turns[j] != 0.0:
                pieces.extend(
                    self._corner(
                        vertices[j + 1] - tangents[j + 1] * units[j], headings[j], turns[j]
                    )
                )
        phases.append(_travel(_Path(pieces), limits))
        return phases

    def _turns(self, units: np.ndarray, field: str) -> np.ndarray:
        """Signed turning angle at every interior vertex (0 for collinear points)."""
        a, b = units[:-1], units[1:]
        turns = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))
        for k, turn in enumerate(turns):
            if abs(turn) > _MAX_TURN:
                raise ConfigError(
                    f"{field}.points[{k + 1}]",
                    self.points[k + 1],
                    f"a point that does not double back onto the segment from "
                    f"{_vertex_name(k)} to points[{k}] (corner turns must be < 180°)",
                )
        return np.where(np.abs(turns) <= _MIN_TURN, 0.0, turns)

    def _check_fit(self, lengths: np.ndarray, tangents: list[float], field: str) -> None:
        for j, length in enumerate(lengths):
            need = tangents[j] + tangents[j + 1]
            if need > length * (1.0 + 1e-12):
                raise ConfigError(
                    f"{field}.corner_length",
                    self.corner_length,
                    f"smoothed corners that fit on the segment {_vertex_name(j)} → points[{j}] "
                    f"({length:.4g} m long, the corners need {need:.4g} m)",
                    "use a smaller corner_length or points farther apart",
                )

    def _corner(self, start: np.ndarray, heading: float, turn: float) -> list[_Piece]:
        ell = self.corner_length
        kappa_max = turn / ell
        rise = _Piece(ell, float(start[0]), float(start[1]), heading, 0.0, kappa_max)
        x, y, phi, _ = rise.end()
        # κ₀ + Δκ σ(u) = κ_max (1 − σ(u)) = κ_max σ(1 − u): the mirror image of the rise.
        return [rise, _Piece(ell, x, y, phi, kappa_max, -kappa_max)]


def _vertex_name(j: int) -> str:
    """User-facing name of polyline vertex ``j`` (vertex 0 is the current position)."""
    return "the current position" if j == 0 else f"points[{j - 1}]"


def primitive_kinds() -> Registry[type[Primitive]]:
    """A registry of the primitive classes under their scenario names.

    Returns
    -------
    Registry
        ``forward``, ``backward``, ``turn_left``, ``turn_right``, ``waypoints``, ``wait``.
        A fresh registry on every call (the module keeps no mutable state).

    Examples
    --------
    >>> primitive_kinds().get("turn_left")
    <class 'formationlab.reference.TurnLeft'>
    """
    kinds: Registry[type[Primitive]] = Registry("motion primitive", field="kind")
    for cls in (Forward, Backward, TurnLeft, TurnRight, Waypoints, Wait):
        kinds.register(cls.kind, cls)
    return kinds


def make_primitive(spec: Primitive | Mapping[str, Any], field: str = "motion[1]") -> Primitive:
    """Build a primitive from a mapping such as ``{"kind": "forward", "distance": 24}``.

    Parameters
    ----------
    spec : Primitive or mapping
        A primitive (returned as is) or a mapping with a ``kind`` key (see
        :func:`primitive_kinds`) and the primitive's parameters.
    field : str, default "motion[1]"
        Path of ``spec`` used in error messages.

    Returns
    -------
    Primitive

    Raises
    ------
    ConfigError
        Naming ``field.kind`` or ``field.<parameter>``.

    Examples
    --------
    >>> make_primitive({"kind": "turn_right", "radius": 5})
    TurnRight(radius=5.0, angle_deg=90.0)
    >>> make_primitive({"kind": "forward", "distance": -2}, "motion[2]")
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: motion[2].distance: got -2, expected a finite distance > 0 m
    """
    if isinstance(spec, Primitive):
        return spec
    if not isinstance(spec, Mapping):
        raise ConfigError(field, spec, "a motion primitive or a mapping with a 'kind' key")
    params = dict(spec)
    kind = params.pop("kind", None)
    cls = primitive_kinds().get(kind, field=f"{field}.kind")
    names = [f.name for f in fields(cls)]
    for key in params:
        if key not in names:
            raise ConfigError(
                f"{field}.{key}", params[key], f"a parameter of {kind}: {', '.join(names)}"
            )
    for f in fields(cls):
        if f.name not in params and f.default is f.default_factory:  # no default at all
            raise ConfigError(f"{field}.{f.name}", None, f"a value (required by {kind})")
    try:
        return cls(**params)
    except ConfigError as error:
        raise _reprefixed(error, cls.__name__, field) from None


def _reprefixed(error: ConfigError, old: str, new: str) -> ConfigError:
    name = error.field
    if name.startswith(old):
        name = new + name[len(old) :]
    return ConfigError(name, error.value, error.expected, error.hint)


# --------------------------------------------------------------------------------------------
# Motions


@runtime_checkable
class Motion(Protocol):
    """Anything that can tell where the formation frame is at given times."""

    @property
    def duration(self) -> float:
        """Time (s) after which the frame is at rest for good (``math.inf`` if never)."""
        ...

    @property
    def length(self) -> float:
        """Path length travelled (m; ``math.inf`` if unbounded)."""
        ...

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Frame table rows (columns :data:`FRAME_COLUMNS`) at times ``t``, shape (len(t), 9)."""
        ...

    def final_pose(self) -> Pose:
        """``(x, y, heading)`` once the motion is over."""
        ...


class Stationary:
    """A frame at rest forever.

    Parameters
    ----------
    x, y : float, default 0
        Position (m).
    heading : float, default 0
        Heading (rad).
    field : str, default "motion"
        Path used in error messages.

    Examples
    --------
    >>> Stationary(1.0, 2.0, 0.5).sample(np.array([0.0, 10.0]))[:, [0, 1, 2, 6]].tolist()
    [[1.0, 2.0, 0.0, 0.5], [1.0, 2.0, 0.0, 0.5]]
    """

    duration: float = 0.0
    length: float = 0.0

    def __init__(
        self, x: float = 0.0, y: float = 0.0, heading: float = 0.0, *, field: str = "motion"
    ):
        self.pose: Pose = (
            _finite(x, f"{field}.x", "position (m)"),
            _finite(y, f"{field}.y", "position (m)"),
            _finite(heading, f"{field}.heading", "heading (rad)"),
        )

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Frame table rows at times ``t``; see :class:`Motion`."""
        return _rest_rows(self.pose, _as_times(t).size)

    def final_pose(self) -> Pose:
        """The constant pose."""
        return self.pose

    def __repr__(self) -> str:
        x, y, h = self.pose
        return f"Stationary(x={x!r}, y={y!r}, heading={h!r})"


class ConstantVelocity:
    """A frame translating at constant velocity forever, ``p = p₀ + v t``, fixed heading.

    For ``t < 0`` the frame waits at ``p₀`` at rest, like every motion here.

    Parameters
    ----------
    x, y : float
        Position at ``t = 0`` (m).
    heading : float
        Constant heading (rad); independent of the direction of ``velocity``.
    velocity : (float, float)
        World-frame velocity (m/s).
    field : str, default "motion"
        Path used in error messages.

    Examples
    --------
    >>> cv = ConstantVelocity(0.0, 1.0, 0.0, velocity=(0.5, 0.0))
    >>> cv.sample(np.array([2.0]))[0, :4].tolist()
    [1.0, 1.0, 0.5, 0.0]
    >>> cv.duration, cv.length, cv.final_pose()
    (inf, inf, (inf, 1.0, 0.0))
    """

    duration: float = math.inf

    def __init__(
        self,
        x: float,
        y: float,
        heading: float,
        velocity: tuple[float, float],
        *,
        field: str = "motion",
    ):
        self.pose: Pose = (
            _finite(x, f"{field}.x", "position (m)"),
            _finite(y, f"{field}.y", "position (m)"),
            _finite(heading, f"{field}.heading", "heading (rad)"),
        )
        vx, vy = _vector(velocity, 2, f"{field}.velocity", "a velocity (vx, vy) in m/s")
        self.velocity = (vx, vy)

    @property
    def length(self) -> float:
        """``math.inf`` when moving, 0 for a zero velocity."""
        return math.inf if any(self.velocity) else 0.0

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Frame table rows at times ``t``; see :class:`Motion`."""
        times = _as_times(t)
        out = _rest_rows(self.pose, times.size)
        moving = times > 0.0
        for axis, speed in enumerate(self.velocity):
            # Skipping still axes keeps 0 · inf (t = inf) from turning a fixed coordinate NaN.
            if speed != 0.0:
                out[moving, axis] += speed * times[moving]
                out[moving, 2 + axis] = speed
        return out

    def final_pose(self) -> Pose:
        """The limit as ``t → ∞``: infinite along each moving axis, heading unchanged."""
        x, y, heading = self.pose
        vx, vy = self.velocity
        return (
            x if vx == 0.0 else math.copysign(math.inf, vx),
            y if vy == 0.0 else math.copysign(math.inf, vy),
            heading,
        )

    def __repr__(self) -> str:
        x, y, h = self.pose
        return f"ConstantVelocity(x={x!r}, y={y!r}, heading={h!r}, velocity={self.velocity!r})"


class PathMotion:
    """A chain of primitives, each traversed rest to rest with a smooth speed profile.

    Parameters
    ----------
    primitives : sequence of Primitive or mapping
        At least one; mappings go through :func:`make_primitive`.
    start : (x, y, heading), default (0, 0, 0)
        Initial pose (m, m, rad).
    cruise_speed : float, default 0.5
        Speed limit along the path (m/s), > 0.
    max_accel : float, default 0.25
        Limit of the tangential acceleration ``|s̈|`` (m/s²), > 0. The lateral acceleration
        ``ṡ²κ`` on arcs and :class:`Waypoints` corners is not limited (see
        :attr:`lateral_accel_bound`).
    pivot_rate : float, default 0.25
        Angular speed limit (rad/s) of the in-place pivot that aligns the frame with the first
        segment of a :class:`Waypoints`. The defaults equal the linear ones 2 m from the
        reference point (the default neighbour spacing).
    pivot_accel : float, default 0.125
        Angular acceleration limit of that pivot (rad/s²).
    field : str, default "motion"
        Path of the primitive list in error messages: primitive ``i`` is ``field[i]``; the
        scalar parameters are reported as its siblings (``"reference.motion"`` →
        ``"reference.cruise_speed"``).

    Attributes
    ----------
    primitives : tuple of Primitive
    start : (float, float, float)
    spans : tuple of (float, float)
        Start and end time of each primitive.

    Examples
    --------
    >>> m = PathMotion([Forward(24.0), TurnRight(5.0), Backward(2.0)])
    >>> round(m.duration, 4), round(m.length, 4)
    (78.958, 33.854)
    >>> rows = m.sample(np.array([-1.0, 30.0, 1e9]))
    >>> rows[:, [0, 1, 2]].round(4).tolist()
    [[0.0, 0.0, 0.0], [14.0625, 0.0, 0.5], [29.0, -3.0, 0.0]]
    """

    def __init__(
        self,
        primitives: Sequence[Primitive | Mapping[str, Any]],
        start: Sequence[float] = (0.0, 0.0, 0.0),
        cruise_speed: float = 0.5,
        max_accel: float = 0.25,
        *,
        pivot_rate: float = 0.25,
        pivot_accel: float = 0.125,
        field: str = "motion",
    ):
        if isinstance(primitives, str | bytes | Mapping) or not isinstance(primitives, Sequence):
            raise ConfigError(field, primitives, "a list of motion primitives")
        if len(primitives) == 0:
            raise ConfigError(field, list(primitives), "at least one motion primitive")
        x, y, heading = _vector(start, 3, _sibling(field, "start"), "a pose (x, y, heading)")
        self.start: Pose = (x, y, heading)
        self.cruise_speed = _positive(cruise_speed, _sibling(field, "cruise_speed"), "speed", "m/s")
        self.max_accel = _positive(max_accel, _sibling(field, "max_accel"), "acceleration", "m/s²")
        limits = _Limits(
            self.cruise_speed,
            self.max_accel,
            _positive(pivot_rate, _sibling(field, "pivot_rate"), "angular speed", "rad/s"),
            _positive(
                pivot_accel, _sibling(field, "pivot_accel"), "angular acceleration", "rad/s²"
            ),
        )
        self.pivot_rate, self.pivot_accel = limits.pivot_rate, limits.pivot_accel
        self.primitives = tuple(
            make_primitive(item, f"{field}[{i + 1}]") for i, item in enumerate(primitives)
        )

        phases: list[_Phase] = []
        spans: list[tuple[float, float]] = []
        pose, clock = self.start, 0.0
        for i, primitive in enumerate(self.primitives):
            begin = clock
            for phase in primitive._phases(pose, limits, f"{field}[{i + 1}]"):
                phases.append(phase)
                clock += phase.duration
                pose = phase.end_pose()
            spans.append((begin, clock))
        self._phases = tuple(phases)
        starts = np.array([0.0, *np.cumsum([p.duration for p in phases])[:-1]])
        covered = np.array([0.0, *np.cumsum([p.length for p in phases])[:-1]])
        starts.setflags(write=False)
        covered.setflags(write=False)
        self._starts, self._covered = starts, covered
        self.spans = tuple(spans)
        self._final = pose

    @property
    def duration(self) -> float:
        """End of the last primitive (s); a trailing :class:`Wait` is included."""
        return self.spans[-1][1]

    @property
    def length(self) -> float:
        """Total path length (m); pivots and waits add nothing."""
        return float(sum(p.length for p in self._phases))

    @property
    def lateral_accel_bound(self) -> float:
        """Upper bound of the lateral acceleration ``ṡ²|κ|`` (m/s²), over the whole motion.

        It is ``V_p² κ_max`` of the worst primitive. Arcs are driven at the peak speed in their
        middle, and so are Waypoints corners that lie on the cruise part, so the bound is
        usually attained. It is reported, not enforced: it may exceed ``max_accel``.
        """
        bounds = [
            p.profile.peak_speed**2 * p.path.max_abs_curvature
            for p in self._phases
            if isinstance(p, _Travel)
        ]
        return max(bounds, default=0.0)

    @property
    def heading_accel_jump_bound(self) -> float:
        """Upper bound of the steps of ``ψ̈`` (rad/s²) along the motion: 0.

        ``ψ̈ = κ' ṡ² + κ s̈`` would step by ``|Δκ'| ṡ²`` where ``dκ/ds`` steps while moving. The
        pieces of every path join with ``dκ/ds = 0`` on both sides (and curvature only steps
        at rest), so this is 0 and every column of the table is continuous. Kept so callers
        can check it.
        """
        bounds = [
            p.profile.peak_speed**2 * p.path.max_abs_curvature_rate_jump
            for p in self._phases
            if isinstance(p, _Travel)
        ]
        return max(bounds, default=0.0)

    def _locate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phase index of every time, local (clamped) times, and the order grouping them."""
        times = _as_times(t)
        index = np.searchsorted(self._starts, times, side="right") - 1
        index = np.clip(index, 0, len(self._phases) - 1)
        durations = np.array([p.duration for p in self._phases])
        local = np.clip(times - self._starts[index], 0.0, durations[index])
        return index, local, np.argsort(index, kind="stable")

    def _groups(self, index: np.ndarray, order: np.ndarray) -> Iterator[tuple[_Phase, np.ndarray]]:
        bounds = np.searchsorted(index[order], np.arange(len(self._phases) + 1))
        for k, phase in enumerate(self._phases):
            rows = order[bounds[k] : bounds[k + 1]]
            if rows.size:
                yield phase, rows

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Frame table rows at times ``t``.

        Parameters
        ----------
        t : numpy.ndarray
            1-D array of times (s), any order; before 0 the frame rests at ``start``, after
            :attr:`duration` at :meth:`final_pose`.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t), 9)``, columns :data:`FRAME_COLUMNS`.
        """
        index, local, order = self._locate(t)
        out = np.empty((index.size, 9))
        for phase, rows in self._groups(index, order):
            out[rows] = phase.evaluate(local[rows])
        return out

    def travelled(self, t: np.ndarray) -> np.ndarray:
        """Path length covered by time ``t`` (m), non-decreasing in ``t``.

        Parameters
        ----------
        t : numpy.ndarray
            1-D array of times (s).

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t),)``.

        Examples
        --------
        >>> m = PathMotion([Forward(2.0), Backward(1.0)])
        >>> m.travelled(np.array([0.0, m.spans[0][1], 1e6])).tolist()
        [0.0, 2.0, 3.0]
        """
        index, local, order = self._locate(t)
        out = np.empty(index.size)
        for phase, rows in self._groups(index, order):
            out[rows] = self._covered[index[rows]] + phase.travelled(local[rows])
        return out

    def final_pose(self) -> Pose:
        """``(x, y, heading)`` at the end; the heading is not wrapped."""
        return self._final

    def __repr__(self) -> str:
        return (
            f"PathMotion({list(self.primitives)!r}, start={self.start!r}, "
            f"cruise_speed={self.cruise_speed!r}, max_accel={self.max_accel!r})"
        )


def frame_table(motion: Motion, dt: float, n_steps: int) -> np.ndarray:
    """The frame sampled at every physics step ``t_n = n·dt``, ``n = 0 … n_steps``.

    Parameters
    ----------
    motion : Motion
        The frame's motion.
    dt : float
        Physics time step (s), > 0.
    n_steps : int
        Number of steps, ≥ 0.

    Returns
    -------
    numpy.ndarray
        C-contiguous float64 array of shape ``(n_steps + 1, 9)``, columns
        :data:`FRAME_COLUMNS`.

    Examples
    --------
    >>> table = frame_table(Stationary(1.0), dt=0.001, n_steps=3)
    >>> table.shape, table.dtype.name, float(table[-1, 0])
    ((4, 9), 'float64', 1.0)
    """
    step = _positive(dt, "dt", "time step", "s")
    if isinstance(n_steps, bool) or not isinstance(n_steps, numbers.Integral) or n_steps < 0:
        raise ConfigError("n_steps", n_steps, "an integer ≥ 0")
    times = np.arange(int(n_steps) + 1, dtype=np.float64) * step
    return np.ascontiguousarray(motion.sample(times), dtype=np.float64)

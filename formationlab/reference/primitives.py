"""The built-in path primitives, registered in :data:`~.base.PRIMITIVES` on import.

:class:`Forward`, :class:`Backward`, :class:`TurnLeft`, :class:`TurnRight`, :class:`Waypoints`
and :class:`Wait`; scenario files name them ``forward``, ``backward``, ``turn_left``,
``turn_right``, ``waypoints`` and ``wait``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from formationlab.errors import ConfigError
from formationlab.reference._checks import _positive, _real, _vector, _wrap
from formationlab.reference.base import Primitive, parameter, register_primitive
from formationlab.reference.geometry import Piece, smooth_corner
from formationlab.reference.phases import Limits, Phase, Pivot, Pose, Rest, travel

__all__ = ["Backward", "Forward", "TurnLeft", "TurnRight", "Wait", "Waypoints"]

# Two waypoints closer than this have no usable direction between them.
_MIN_SEGMENT = 1e-9
# Turns (rad) below this are rounding noise: treated as exactly straight / aligned.
_MIN_TURN = 1e-12
# A corner this close to 180° has no finite smoothing.
_MAX_TURN = math.pi - 1e-9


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
    >>> from formationlab.reference import PathMotion
    >>> PathMotion([Forward(24.0)]).final_pose()
    (24.0, 0.0, 0.0)
    >>> Forward(0.0)
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: Forward.distance: got 0.0, expected a finite distance > 0 m \
(a zero-length path cannot be traversed; use Wait to stay in place)
    """

    kind: ClassVar[str] = "forward"
    distance: float = parameter("m", "length of the straight", gt=0)

    def __post_init__(self) -> None:
        name = self._name("distance")
        self._set("distance", _positive(self.distance, name, "distance", "m", _ZERO_LENGTH_HINT))

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        x, y, psi = pose
        return [travel([Piece(self.distance, x, y, psi)], limits)]


@dataclass(frozen=True)
class Backward(Primitive):
    """Straight backwards without turning: ``ψ`` stays, the velocity points along ``−ψ``.

    Parameters
    ----------
    distance : float
        Length of the straight (m), finite and > 0.

    Examples
    --------
    >>> from formationlab.reference import PathMotion
    >>> motion = PathMotion([Backward(5.0)])
    >>> [round(v, 9) + 0.0 for v in motion.final_pose()]
    [-5.0, 0.0, 0.0]
    """

    kind: ClassVar[str] = "backward"
    distance: float = parameter("m", "length of the straight, driven backwards", gt=0)

    def __post_init__(self) -> None:
        name = self._name("distance")
        self._set("distance", _positive(self.distance, name, "distance", "m", _ZERO_LENGTH_HINT))

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        x, y, psi = pose
        return [travel([Piece(self.distance, x, y, psi + math.pi)], limits, psi)]


@dataclass(frozen=True)
class _Turn(Primitive):
    radius: float = parameter("m", "radius of the arc", gt=0)
    angle_deg: float = parameter("°", "turning angle", 90.0, gt=0, le=360)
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

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        x, y, psi = pose
        piece = Piece(self.length, x, y, psi, kappa0=self._sign / self.radius)
        return [travel([piece], limits)]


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
    >>> from formationlab.reference import PathMotion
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
    >>> from formationlab.reference import PathMotion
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
    >>> from formationlab.reference import PathMotion
    >>> PathMotion([Forward(1.0), Wait(2.5)]).spans[1][1] - PathMotion([Forward(1.0)]).duration
    2.5
    """

    kind: ClassVar[str] = "wait"
    duration: float = parameter("s", "time at rest", gt=0)

    def __post_init__(self) -> None:
        self._set("duration", _positive(self.duration, self._name("duration"), "duration", "s"))

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        return [Rest(pose, self.duration)]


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
    >>> from formationlab.reference import PathMotion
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
    points: Sequence[tuple[float, float]] = parameter(
        "m",
        "world points (x, y) the path goes through in order (each different from the one "
        "before); it ends at the last one",
        annotation=list[tuple[float, float]],
        min_length=1,
    )
    corner_length: float = parameter(
        "m", "length of each of the two curvature ramps of a smoothed corner", 1.0, gt=0
    )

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

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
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

        phases: list[Phase] = []
        offset = _wrap(math.atan2(units[0, 1], units[0, 0]) - psi)
        if abs(offset) > _MIN_TURN:
            phases.append(Pivot(pose, offset, limits.pivot_rate, limits.pivot_accel))
            psi += offset
        # Headings accumulate the signed turns so ψ stays continuous (never re-wrapped).
        headings = psi + np.concatenate(([0.0], np.cumsum(turns)))
        pieces: list[Piece] = []
        for j in range(len(lengths)):
            start = vertices[j] + tangents[j] * units[j]
            straight = lengths[j] - tangents[j] - tangents[j + 1]
            if straight > 0.0:
                pieces.append(Piece(straight, *start, headings[j]))
            if j + 1 < len(lengths) and turns[j] != 0.0:
                pieces.extend(
                    self._corner(
                        vertices[j + 1] - tangents[j + 1] * units[j], headings[j], turns[j]
                    )
                )
        phases.append(travel(pieces, limits))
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

    def _corner(self, start: np.ndarray, heading: float, turn: float) -> list[Piece]:
        ell = self.corner_length
        kappa_max = turn / ell
        rise = Piece(ell, float(start[0]), float(start[1]), heading, 0.0, kappa_max)
        x, y, phi, _ = rise.end()
        # κ₀ + Δκ σ(u) = κ_max (1 − σ(u)) = κ_max σ(1 − u): the mirror image of the rise.
        return [rise, Piece(ell, x, y, phi, kappa_max, -kappa_max)]


def _vertex_name(j: int) -> str:
    """User-facing name of polyline vertex ``j`` (vertex 0 is the current position)."""
    return "the current position" if j == 0 else f"points[{j - 1}]"


for _cls in (Forward, Backward, TurnLeft, TurnRight, Waypoints, Wait):
    register_primitive(_cls)
del _cls

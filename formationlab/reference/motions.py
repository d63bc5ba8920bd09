"""Motions of the formation frame and the frame table sampled from them.

:class:`Stationary`, :class:`ConstantVelocity` and :class:`PathMotion` follow the
:class:`Motion` protocol; :func:`frame_table` samples one on the physics time grid.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from formationlab.errors import ConfigError
from formationlab.layout import FRAME_COLUMNS
from formationlab.reference._checks import _as_times, _finite, _positive, _sibling, _vector
from formationlab.reference.base import Primitive, make_primitive
from formationlab.reference.phases import Limits, Phase, Pose, Travel, _rest_rows

__all__ = ["ConstantVelocity", "Motion", "PathMotion", "Stationary", "frame_table"]


@runtime_checkable
class Motion(Protocol):
    """Anything that can tell where the formation frame is at given times.

    Examples
    --------
    A protocol (checked at run time): every motion of this module follows it.

    >>> from formationlab.reference import Forward
    >>> isinstance(Stationary(), Motion), isinstance(PathMotion([Forward(2.0)]), Motion)
    (True, True)
    >>> m = PathMotion([Forward(2.0)])
    >>> m.duration, m.length, m.sample(np.array([m.duration]))[0, :2].tolist()
    (7.75, 2.0, [2.0, 0.0])
    """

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
    >>> from formationlab.reference import Backward, Forward, TurnRight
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
        limits = Limits(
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

        phases: list[Phase] = []
        spans: list[tuple[float, float]] = []
        pose, clock = self.start, 0.0
        for i, primitive in enumerate(self.primitives):
            begin = clock
            for phase in primitive.phases(pose, limits, f"{field}[{i + 1}]"):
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
            if isinstance(p, Travel)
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
            if isinstance(p, Travel)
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

    def _groups(self, index: np.ndarray, order: np.ndarray) -> Iterator[tuple[Phase, np.ndarray]]:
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
        >>> from formationlab.reference import Backward, Forward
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
    n = int(n_steps)
    rest = motion.duration
    # Past its duration the frame is at rest for good, so the rows from there on are one row
    # repeated: sampling them all cost a 20 000-s run 12 s of a 50-s path. The first row
    # repeated is two steps past the duration (every clamp of a motion to its end has taken
    # hold there, whatever the rounding of k·dt), and it is sampled like the others.
    last = n if not math.isfinite(rest) else min(n, math.ceil(rest / step) + 2)
    out = np.empty((n + 1, len(FRAME_COLUMNS)))
    out[: last + 1] = motion.sample(np.arange(last + 1, dtype=np.float64) * step)
    out[last + 1 :] = out[last]
    return out

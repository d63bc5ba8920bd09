"""Phases: what a path primitive turns into once its start pose is known.

A :class:`~formationlab.reference.base.Primitive` placed at a pose becomes one or more phases,
each rest to rest: a :class:`Travel` along a chain of :class:`~.geometry.Piece` with its own
speed profile, a :class:`Pivot` in place, or a :class:`Rest`. A primitive builds them with
:func:`travel`, :class:`Pivot` and :class:`Rest`, within the :class:`Limits` of its path.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formationlab.reference.geometry import Piece, _Path
from formationlab.reference.profiles import SpeedProfile

__all__ = ["Limits", "Phase", "Pivot", "Pose", "Rest", "Travel", "travel"]

#: ``(x, y, heading)`` in m, m, rad.
Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Limits:
    """The limits a path is driven with (all > 0, validated by :class:`PathMotion`).

    Parameters
    ----------
    speed : float
        Cruise speed (m/s).
    accel : float
        Limit of the tangential acceleration ``|s̈|`` (m/s²).
    pivot_rate : float
        Angular speed limit of a pivot in place (rad/s).
    pivot_accel : float
        Angular acceleration limit of a pivot in place (rad/s²).

    Examples
    --------
    >>> limits = Limits(speed=0.5, accel=0.25, pivot_rate=0.25, pivot_accel=0.125)
    >>> travel([Piece(2.0, 0.0, 0.0, 0.0)], limits).duration  # 2 m from rest to rest
    7.75
    """

    speed: float
    accel: float
    pivot_rate: float
    pivot_accel: float


class Phase(ABC):
    """A stretch of a motion, at rest at both ends: ``duration`` (s) and path ``length`` (m).

    Examples
    --------
    The three kinds of phase; each starts and ends at rest:

    >>> phases = [travel([Piece(2.0, 0.0, 0.0, 0.0)], Limits(0.5, 0.25, 0.25, 0.125)),
    ...           Pivot((2.0, 0.0, 0.0), math.pi / 2, rate=0.25, accel=0.125),
    ...           Rest((2.0, 0.0, math.pi / 2), duration=1.0)]
    >>> [(type(p).__name__, round(p.duration, 3), p.length) for p in phases]
    [('Travel', 7.75, 2.0), ('Pivot', 10.033, 0.0), ('Rest', 1.0, 0.0)]
    >>> all(isinstance(p, Phase) for p in phases)
    True
    """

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


class Travel(Phase):
    """Motion along a path; ``heading=None`` follows the tangent, a number keeps it fixed.

    Examples
    --------
    >>> limits = Limits(speed=0.5, accel=0.25, pivot_rate=0.25, pivot_accel=0.125)
    >>> phase = travel([Piece(2.0, 0.0, 0.0, 0.0)], limits)
    >>> phase.travelled(np.array([0.0, phase.duration])).tolist()
    [0.0, 2.0]
    >>> phase.evaluate(np.array([phase.duration / 2]))[0, :3].round(9).tolist()  # x, y, vx
    [1.0, 0.0, 0.5]
    """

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


class Pivot(Phase):
    """Rotation in place by ``angle`` (signed, rad), at rest before and after.

    Examples
    --------
    A quarter turn in place, at 0.25 rad/s at most:

    >>> pivot = Pivot((0.0, 0.0, 0.0), math.pi / 2, rate=0.25, accel=0.125)
    >>> round(pivot.duration, 3), [round(v, 9) + 0.0 for v in pivot.end_pose()]
    (10.033, [0.0, 0.0, 1.570796327])
    """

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


class Rest(Phase):
    """At rest at ``pose`` for ``duration`` seconds.

    Examples
    --------
    >>> rest = Rest((1.0, 2.0, 0.5), duration=3.0)
    >>> rest.end_pose(), rest.evaluate(np.array([0.0, 1.0]))[:, [0, 1, 6]].tolist()
    ((1.0, 2.0, 0.5), [[1.0, 2.0, 0.5], [1.0, 2.0, 0.5]])
    """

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


def travel(pieces: Sequence[Piece], limits: Limits, heading: float | None = None) -> Travel:
    """Drive along ``pieces`` rest to rest, as fast as ``limits`` allow.

    Parameters
    ----------
    pieces : sequence of Piece
        A chain of pieces, each starting where the previous one ends.
    limits : Limits
        Speed and acceleration limits.
    heading : float, optional
        ``None`` (default): the heading follows the tangent; a number: it stays at that value.

    Returns
    -------
    Travel

    Examples
    --------
    >>> phase = travel([Piece(2.0, 0.0, 0.0, math.pi / 2)], Limits(0.5, 0.25, 0.25, 0.125))
    >>> [round(v, 9) + 0.0 for v in phase.end_pose()], round(phase.duration, 4)
    ([0.0, 2.0, 1.570796327], 7.75)
    """
    path = _Path(pieces)
    return Travel(path, SpeedProfile.fit(path.length, limits.speed, limits.accel), heading)

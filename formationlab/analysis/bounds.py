"""The critical control period T* and critical latency τ* of a setting, found on the linear model.

Both are searched on the physics grid the engine runs on (a period and a latency are whole
numbers of steps of ``integration.dt``), by doubling and then bisection on the lifted model's
spectral radius (:mod:`formationlab.analysis.predict`; mode by mode when the team decouples,
so a search is a few dozen small eigenvalue problems):

- T*: the longest control period that still converges, with the latencies as set;
- τ*: the largest latency that still converges, with the control period as set, own and
  neighbour latency scaled together in the scenario's ratio (1 : 1 when both are zero).

None means no finite bound below the search cap (:data:`CAP_S`); 0.0 means not even the
shortest period (one step) or no latency converges.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> b = critical_values(parse_scenario({}))
>>> round(b.control_period, 3), round(b.latency, 3)  # closed form: 0.5251, 0.3567 - T/2
(0.525, 0.351)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.analysis.predict import (
    _moving_axes,
    _setting,
    adjacency_modes,
    mode_family,
    mode_setting,
    top_eigenvalue,
    transition_matrix,
)
from formationlab.scenario import Scenario

__all__ = ["CAP_S", "CriticalValues", "critical_values", "mode_margins"]

#: The longest period or latency searched [s].
CAP_S = 10.0


@dataclass(frozen=True)
class CriticalValues:
    """T* and τ* of one setting (see the module docstring); latencies in seconds.

    Examples
    --------
    >>> b = CriticalValues(control_period=0.525, latency_own=0.2, latency_neighbour=0.35)
    >>> b.latency  # the larger of the two latencies at the bound
    0.35
    >>> CriticalValues(None, None, None).latency is None  # no bound below CAP_S
    True
    """

    control_period: float | None
    latency_own: float | None
    latency_neighbour: float | None

    @property
    def latency(self) -> float | None:
        """τ*, as the larger of the own and neighbour latency at the bound."""
        if self.latency_own is None or self.latency_neighbour is None:
            return None
        return max(self.latency_own, self.latency_neighbour)


def _largest_stable(stable: Callable[[int], bool], start: int, cap: int) -> int | None:
    """The largest k in [0, cap] with stable(k) (assuming one crossing), searching up from
    ``start``; None when stable(cap); -1 when not stable(start) down to 0."""
    lo = start
    if not stable(lo):
        while lo > 0:  # the setting is past its bound: look below it
            hi, lo = lo, lo // 2
            if stable(lo):
                break
        else:
            return -1
    else:
        hi = max(1, 2 * lo)
        while hi <= cap and stable(hi):
            lo, hi = hi, 2 * hi
        if hi > cap:
            if stable(cap):
                return None
            hi = cap
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def critical_values(scenario: Scenario) -> CriticalValues:
    """T* and τ* of ``scenario`` on its linear model (see the module docstring).

    Examples
    --------
    A three-robot ring on a coarse grid (a period and a latency are whole steps of dt):

    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3},
    ...                      "integration": {"dt": 0.05, "control_period": 0.05}})
    >>> b = critical_values(sc)
    >>> round(b.control_period, 3), round(b.latency, 3)
    (0.55, 0.35)
    """
    s = _setting(scenario)
    failed_last: dict[tuple[bool, int], list[int]] = {}

    def converges(setting) -> bool:
        for axis in _moving_axes(setting):  # at rest one model; cruising, along and across
            modes = adjacency_modes(axis)
            if modes is None:
                if not _stable(top_eigenvalue(transition_matrix(axis)[0])):
                    return False
                continue
            # mode by mode, the one that failed last first: an unstable setting is told by one
            order = failed_last.setdefault((axis.lateral, axis.axis), list(range(len(modes))))
            matrix = mode_family(axis)
            for k in list(order):
                if not _stable(top_eigenvalue(matrix(modes[k]), small=True)):
                    order.remove(k)
                    order.insert(0, k)
                    return False
        return True

    return _search(s, converges)


def _search(s, converges: Callable[[Any], bool]) -> CriticalValues:
    """T* and τ* of setting ``s`` for a stability test ``converges(setting)``."""
    cap = max(1, round(CAP_S / s.dt))
    period = _largest_stable(
        lambda p: p >= 1 and converges(dataclasses.replace(s, steps=p)), s.steps, cap
    )
    if period == 0:  # a period of zero steps is no controller
        period = -1
    own, nbr = s.lat_own, s.lat_nbr
    larger = max(own, nbr)
    ratio_own, ratio_nbr = (own / larger, nbr / larger) if larger else (1.0, 1.0)

    def scaled(k: int) -> tuple[int, int]:
        return round(k * ratio_own), round(k * ratio_nbr)

    def latency_stable(k: int) -> bool:
        lo, ln = scaled(k)
        return converges(dataclasses.replace(s, lat_own=lo, lat_nbr=ln))

    latency = _largest_stable(latency_stable, larger, cap)
    t_star = None if period is None else max(period, 0) * s.dt
    if latency is None:
        return CriticalValues(t_star, None, None)
    if latency < 0:
        return CriticalValues(t_star, 0.0, 0.0)
    lo, ln = scaled(latency)
    return CriticalValues(t_star, lo * s.dt, ln * s.dt)


#: Modes given their own margins, at most (evenly spread over the adjacency spectrum).
MAX_MODES = 8
#: The gain margin is searched up to this factor, in steps of 1 %.
GAIN_CAP = 100.0


def mode_margins(scenario: Scenario) -> list[dict[str, Any]]:
    """Per adjacency mode of a team that decouples (see ``predict.adjacency_modes``), on the
    lifted model about the operating point: its spectral radius, its own T* and τ*, and its
    gain margin (the largest factor on all the law's gains that keeps the mode converging).
    Empty when the team does not decouple. At most :data:`MAX_MODES` modes, the extremes
    included.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3},
    ...                      "integration": {"dt": 0.05, "control_period": 0.05}})
    >>> [(m["laplacian_eigenvalue"], m["critical_latency_s"]) for m in mode_margins(sc)]
    [(3.0, 0.35), (0.0, 0.6)]
    >>> mode_margins(sc)[0]["gain_margin"]  # all gains ×11.42 and the fast mode stops converging
    11.42
    """
    s = _setting(scenario)
    modes = adjacency_modes(s)
    if modes is None or any(a.speeds is not None for a in _moving_axes(s)):
        return []  # no modes, or on an arc, where the robots differ: the modes are not it
    if len(modes) > MAX_MODES:
        modes = modes[np.unique(np.linspace(0, len(modes) - 1, MAX_MODES).round().astype(int))]
    degree = float(np.diff(s.ptr)[0])
    out = []
    for mu in modes:

        def radius(setting, mu=mu) -> float:
            return max(
                abs(top_eigenvalue(transition_matrix(mode_setting(a, mu))[0], small=True))
                for a in _moving_axes(setting)
            )

        def converges(setting, radius=radius) -> bool:
            return _stable(radius(setting))

        bounds = _search(s, converges)

        def scaled_gains(k: int) -> bool:
            g = k / 100.0
            return k >= 1 and converges(dataclasses.replace(
                s, own_p=g * s.own_p, own_d=g * s.own_d, nbr_p=g * s.nbr_p, nbr_d=g * s.nbr_d,
            ))  # fmt: skip

        gain = _largest_stable(scaled_gains, 100, round(100 * GAIN_CAP))
        out.append({
            "adjacency_eigenvalue": round(float(mu), 9),
            "laplacian_eigenvalue": round(degree - float(mu), 9),
            "spectral_radius": round(radius(s), 9),
            "critical_control_period_s": _rounded(bounds.control_period),
            "critical_latency_s": _rounded(bounds.latency),
            "gain_margin": None if gain is None else max(gain, 0) / 100.0,
        })  # fmt: skip
    return out


def _stable(eigenvalue: complex | float) -> bool:
    return abs(eigenvalue) < 1.0 - 1e-12


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 9)


def within(value: float, bound: float | None, fraction: float = 0.1) -> bool:
    """Whether ``value`` is within ``fraction`` of ``bound`` (on either side)."""
    return (
        bound is not None
        and bound > 0
        and math.isfinite(bound)
        and (abs(value - bound) <= fraction * bound)
    )

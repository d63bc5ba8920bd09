"""The critical control period and latency found by simulation, to hold the predictor to.

:func:`simulated_bound` brackets the value of one setting (a latency, a control period) at
which a team that starts from a small perturbation stops converging, by rounds of batched
simulations (one kernel call per round for a latency; one per period otherwise) on the
engine's dt grid. "Grows" means the run diverged or its formation error ended above where it
started. :func:`compare` puts it next to :func:`~formationlab.analysis.critical_values`.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> sc = parse_scenario({"initial": {"position_noise": 0.01}, "seed": 3,
...                      "integration": {"duration": 40.0}})
>>> simulated_bound(sc, latency_override, 0.2, 0.5)  # the predictor's τ*: 0.351 s
(0.36, 0.361)

Near a bound the error grows slowly, so a finite run errs on the stable side: the same
search over 120 s gives (0.354, 0.355).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.analysis.bounds import critical_values
from formationlab.metrics import formation_error, shape_error
from formationlab.scenario import Scenario

__all__ = [
    "BoundCheck",
    "compare",
    "latency_override",
    "period_override",
    "simulated_bound",
]


def latency_override(value: float) -> dict[str, Any]:
    """Own and neighbour latency both ``value``.

    Examples
    --------
    >>> latency_override(0.2)
    {'comms.latency_own': 0.2, 'comms.latency_neighbour': 0.2}
    """
    return {"comms.latency_own": value, "comms.latency_neighbour": value}


def period_override(value: float) -> dict[str, Any]:
    """The override setting the control period to ``value``.

    Examples
    --------
    >>> period_override(0.05)
    {'integration.control_period': 0.05}
    """
    return {"integration.control_period": value}


def _grows(result: Any, edges: np.ndarray | None = None) -> bool:
    """Whether a run diverged or its error ended above where it started: the formation
    error, or with ``edges`` the shape error over them (a common lag leaves it at zero)."""
    e = formation_error(result.log) if edges is None else shape_error(result.log, edges)
    return bool(result.diverged or not np.isfinite(e[-1]) or e[-1] > e[0])


def simulated_bound(
    scenario: Scenario,
    override: Callable[[float], dict[str, Any]],
    low: float,
    high: float,
    rounds: int = 3,
    per_round: int = 9,
) -> tuple[float, float] | None:
    """(largest value seen converging, smallest seen growing), searched in [low, high] on the
    dt grid; None when every value up to ``high`` converges. ``low`` must converge.

    Examples
    --------
    Two rounds of five runs of a three-robot team (the predictor's τ* is 0.37 s):

    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "initial": {"position_noise": 0.01},
    ...                      "seed": 3, "integration": {"dt": 0.01, "duration": 20.0}})
    >>> simulated_bound(sc, latency_override, 0.2, 0.6, rounds=2, per_round=5)
    (0.4, 0.43)
    """
    from formationlab.simulation import simulate_batch

    dt = scenario.integration.dt
    # without feed-forward (the paper's own form) a moving team settles lagging its slots:
    # judge it by its shape
    edges = None if scenario.law.feedforward else scenario.compile().topology.edges()
    lo, hi = low, high
    for _ in range(rounds):
        values = np.unique(np.round(np.linspace(lo, hi, per_round) / dt)) * dt
        runs = simulate_batch([scenario.with_overrides(override(float(v))) for v in values])
        grew = [_grows(r, edges) for r in runs]
        if not any(grew):
            return None if hi >= high else (float(values[-1]), hi)
        first = grew.index(True)
        if first == 0:
            raise ValueError(f"{override(float(values[0]))} does not converge: lower `low`")
        lo, hi = float(values[first - 1]), float(values[first])
        if hi - lo <= dt * 1.5:
            break
    return lo, hi


@dataclass(frozen=True)
class BoundCheck:
    """A predicted critical value next to the simulated bracket.

    Examples
    --------
    >>> c = BoundCheck("τ*", predicted=0.37, simulated=(0.36, 0.38))
    >>> round(c.error, 6)  # relative to the bracket's midpoint
    0.0
    >>> BoundCheck("T*", predicted=None, simulated=(0.5, 0.6)).error is None
    True
    """

    what: str
    predicted: float | None
    simulated: tuple[float, float] | None

    @property
    def error(self) -> float | None:
        """(predicted − simulated midpoint) / simulated midpoint."""
        if self.predicted is None or self.simulated is None:
            return None
        mid = 0.5 * sum(self.simulated)
        return (self.predicted - mid) / mid


def compare(scenario: Scenario) -> list[BoundCheck]:
    """T* (latency as set) and τ* (own = neighbour, period as set), predicted and simulated.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "initial": {"position_noise": 0.01},
    ...                      "seed": 3, "integration": {"dt": 0.01, "duration": 20.0}})
    >>> [(c.what, round(c.predicted, 3), c.simulated) for c in compare(sc)]  # doctest: +ELLIPSIS
    [('T*', 0.57, (0.58, 0.59)), ('τ*', 0.37, (0.4, 0.41...))]
    """
    b = critical_values(scenario)
    checks = []
    if b.control_period:
        t = b.control_period
        lo = max(scenario.integration.dt, 0.5 * t)
        checks.append(BoundCheck("T*", t, simulated_bound(scenario, period_override, lo, 1.5 * t)))
    if b.latency:
        tau = b.latency
        checks.append(
            BoundCheck("τ*", tau, simulated_bound(scenario, latency_override, 0.5 * tau, 1.5 * tau))
        )
    return checks

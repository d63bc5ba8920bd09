"""How large an initial error still converges: a region-of-attraction estimate by simulation.

The linear model says whether small errors die out, not how large an error may be: far from
the reference the tanh of Eq. (5) saturates, actuator limits bind, the heading turns round
and, near a bound, the margin a larger error eats is small. The estimate scales one pattern
of initial hand-point displacements (drawn once from the scenario's seed: the
``initial.position_noise`` draws, headings at their slots' course) by a factor and finds, by
two rounds of batched simulations, the largest initial formation error e(0) (DESIGN §6) whose
run converges: it does not diverge and its formation error at the end is within the settle
band or a tenth of where it started. One pattern is one direction of the state space: the
estimate is an upper bound on the radius of the region and a lower bound along that
direction; a larger error in another direction may fail first.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> sc = parse_scenario({"law": {"name": "saturated"}, "integration": {"duration": 30.0}})
>>> r = region_of_attraction(sc, cap_m=8.0)
>>> r.initial_error_m > 4.0, r.lower_bound, r.runs
(True, True, 8)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.errors import ConfigError
from formationlab.metrics import formation_error
from formationlab.scenario import Scenario

__all__ = ["RegionEstimate", "region_of_attraction"]


@dataclass(frozen=True)
class RegionEstimate:
    """The largest initial formation error found to converge along one pattern.

    ``initial_error_m`` is None when even the smallest tried diverged; ``lower_bound`` when
    the largest tried (``tested_up_to_m``) converged, so the region reaches further.

    Examples
    --------
    >>> r = RegionEstimate(initial_error_m=2.15666, tested_up_to_m=4.0, lower_bound=False, runs=6)
    >>> r.as_dict()
    {'initial_error_m': 2.1567, 'tested_up_to_m': 4.0, 'lower_bound': False, 'runs': 6}
    """

    initial_error_m: float | None
    tested_up_to_m: float
    lower_bound: bool
    runs: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "initial_error_m": None
            if self.initial_error_m is None
            else round(self.initial_error_m, 4),
            "tested_up_to_m": round(self.tested_up_to_m, 4),
            "lower_bound": self.lower_bound,
            "runs": self.runs,
        }


def _pattern(scenario: Scenario, scale: float) -> Scenario:
    return scenario.with_overrides(
        {"initial.offset": [0.0, 0.0], "initial.position_noise": scale,
         "initial.heading_noise": 0.0, "initial.states": None}
    )  # fmt: skip


def _converged(result: Any, band: float) -> tuple[bool, float]:
    e = formation_error(result.log)
    start, end = float(e[0]), float(e[-1])
    return (not result.diverged and np.isfinite(end) and end <= max(band, 0.1 * start)), start


def region_of_attraction(
    scenario: Scenario, cap_m: float = 20.0, per_round: int = 8
) -> RegionEstimate:
    """Estimate how large an initial formation error ``scenario`` still recovers from (see
    the module docstring): ``per_round`` runs from ``cap_m / 2^(per_round-1)`` to
    ``cap_m`` (doubling), then ``per_round`` between the last that converged and the first
    that did not.

    Examples
    --------
    Three short runs of a three-robot team (the estimate is a lower bound: all converged):

    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "law": {"name": "saturated"},
    ...                      "integration": {"dt": 0.01, "duration": 10.0}})
    >>> r = region_of_attraction(sc, cap_m=4.0, per_round=3)
    >>> round(r.initial_error_m, 2), r.lower_bound, r.runs
    (2.16, True, 3)
    """
    from formationlab.simulation import simulate_batch

    if not cap_m > 0:
        raise ConfigError("cap_m", cap_m, "a positive initial error [m]")
    band = scenario.metrics.settle_band
    scales = cap_m * 2.0 ** -np.arange(per_round - 1, -1, -1.0)

    def trial(values: np.ndarray) -> list[tuple[bool, float]]:
        results = simulate_batch([_pattern(scenario, float(v)) for v in values])
        return [_converged(r, band) for r in results]

    first = trial(scales)
    ok = [good for good, _ in first]
    errors = [e0 for _, e0 in first]
    if not ok[0]:
        return RegionEstimate(None, errors[-1], False, per_round)
    fails = [k for k, good in enumerate(ok) if not good]
    if not fails:
        return RegionEstimate(errors[-1], errors[-1], True, per_round)
    k = fails[0]  # the first failure from below: between scales[k-1] and scales[k]
    second = trial(np.linspace(scales[k - 1], scales[k], per_round + 2)[1:-1])
    best = errors[k - 1]
    for good, e0 in second:
        if not good:
            break
        best = e0
    return RegionEstimate(best, errors[-1], False, 2 * per_round)

"""Tune gains automatically: the fastest convergence that stays stable with a safety margin.

The objective is the linear model of :mod:`formationlab.analysis.predict`: the decay rate of
the team's slowest mode, taken in the worst of several *robustness cases* — the scenario
itself, and the same with its control period and latency stretched by ``margin`` (a setting
that only just converges is useless on a real robot whose delays vary). Gains are searched in
log space within bounds with scipy's differential evolution (seeded, so deterministic), and
the winner is checked by simulation.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> sc = parse_scenario({"comms": {"latency_own": 0.2, "latency_neighbour": 0.2},
...                      "integration": {"duration": 10.0}})
>>> res = tune(sc, gains=("kg", "dg"), bounds=(0.1, 5.0), maxiter=4)
>>> res.after_rate < res.before_rate    # faster worst-case decay than the defaults
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.analysis.predict import predict
from formationlab.errors import ConfigError
from formationlab.laws import get_law
from formationlab.scenario import Scenario

__all__ = ["MARGIN_RANGE", "TuneResult", "check_margin", "robustness_cases", "tune"]

#: Accepted robustness margins: 1 (none) to 10 (period and latency ten times longer).
MARGIN_RANGE = (1.0, 10.0)


def check_margin(margin: float, field: str = "margin") -> float:
    """``margin`` as a float within :data:`MARGIN_RANGE`, or a ConfigError naming ``field``.

    Examples
    --------
    >>> check_margin(2)
    2.0
    >>> try:
    ...     check_margin(20, field="--margin")
    ... except ConfigError as err:
    ...     print(err.field, err.value)
    --margin 20
    """
    low, high = MARGIN_RANGE
    try:
        value = float(margin)
    except (TypeError, ValueError):
        value = math.nan
    if not low <= value <= high:  # False for NaN too
        raise ConfigError(
            field, margin, f"a number from {low:g} (no margin) to {high:g}",
            "the factor on control period and latency the tuned gains must stand",
        )  # fmt: skip
    return value


def robustness_cases(scenario: Scenario, margin: float) -> list[Scenario]:
    """The scenario, and the same with control period and latencies stretched by ``margin``.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> cases = robustness_cases(parse_scenario({"comms": {"latency_own": 0.1}}), margin=1.5)
    >>> [(c.integration.control_period, round(c.comms.latency_own, 3)) for c in cases]
    [(0.01, 0.1), (0.015, 0.15)]
    """
    cases = [scenario]
    if margin <= 1.0:
        return cases
    g, c = scenario.integration, scenario.comms
    stretched: dict[str, Any] = {}
    if c.latency_own or c.latency_neighbour:
        stretched["comms.latency_own"] = c.latency_own * margin
        stretched["comms.latency_neighbour"] = c.latency_neighbour * margin
    period = round(g.control_period * margin / g.dt) * g.dt
    if period > g.control_period:
        stretched["integration.control_period"] = period
        stretched["integration.duration"] = max(g.duration, period)
    if stretched:
        cases.append(scenario.with_overrides(stretched))
    return cases


def _worst_rate(cases: list[Scenario], names: Sequence[str], values: np.ndarray) -> float:
    """Largest (slowest, or growing) dominant rate over the cases, for these gain values.

    The candidate replaces the named gains of the compiled (already validated) gains; it needs
    no validation of its own: the search bounds keep every tuned gain > 0.
    """
    gains = {**cases[0].compile().gains, **dict(zip(names, map(float, values), strict=True))}
    return max(predict(sc, gains).rate for sc in cases)


@dataclass(frozen=True)
class TuneResult:
    """Tuned gains, the worst-case rates before and after, and the simulated check.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({})
    >>> res = TuneResult(scenario=sc, tuned=sc.with_overrides({"law.kg": 2.0}), gains={"kg": 2.0},
    ...                  before_rate=-0.8, after_rate=-1.5, margin=1.5)
    >>> res.stable
    True
    >>> print(res.summary())
    tuned kg = 2
    worst-case decay (margin ×1.5 on period and latency): 0.8/s → 1.5/s
    """

    scenario: Scenario
    tuned: Scenario
    gains: dict[str, float]
    before_rate: float
    after_rate: float
    margin: float
    before_settling_s: float | None = None
    after_settling_s: float | None = None
    verified: bool = False

    @property
    def stable(self) -> bool:
        """Whether a stable setting was found: the tuned worst case decays (rate < 0) and, when
        it was simulated, the tuned run settles."""
        if not self.after_rate < 0:
            return False
        return self.after_settling_s is not None or not self.verified

    def summary(self) -> str:
        def settle(x):
            return "did not settle" if x is None else f"{x:.3g} s"

        gains = ", ".join(f"{k} = {v:.4g}" for k, v in self.gains.items())
        text = (
            f"tuned {gains}\n"
            f"worst-case decay (margin ×{self.margin:g} on period and latency): "
            f"{-self.before_rate:.3g}/s → {-self.after_rate:.3g}/s"
        )
        if self.verified:
            text += (
                f"\nsimulated settling time: {settle(self.before_settling_s)} → "
                f"{settle(self.after_settling_s)}"
            )
        if not self.stable:
            why = (
                "the worst case does not decay"
                if not self.after_rate < 0
                else "the tuned run does not settle within the simulated time"
            )
            advice = "a smaller margin or other bounds" if self.margin > 1 else "other bounds"
            text += f"\nno stable setting found: {why} (try {advice})"
        return text


def tune(
    scenario: Scenario,
    gains: Sequence[str] | None = None,
    bounds: tuple[float, float] = (0.05, 10.0),
    margin: float = 1.5,
    maxiter: int = 20,
    seed: int = 0,
    verify: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> TuneResult:
    """Search the law's scalar gains for the fastest worst-case decay (see module docstring).

    Parameters
    ----------
    scenario : Scenario
    gains : names of the law's gains to tune (default: all its scalar stiffness/damping gains)
    bounds : (low, high) for every tuned gain
    margin : robustness factor on control period and latency, 1 (none) to 10
    maxiter, seed : differential-evolution settings
    verify : also simulate before and after and report the settling times
    progress : called as ``progress(done, total)`` after each generation of the search and
        after the simulated check (``total = maxiter + 1``, or ``maxiter`` without ``verify``)

    Examples
    --------
    One generation of the search on a small team, without the simulated check:

    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 2},
    ...                      "integration": {"dt": 0.05, "control_period": 0.05}})
    >>> res = tune(sc, gains=("kg", "dg"), bounds=(0.1, 5.0), maxiter=1, verify=False)
    >>> sorted(res.gains), res.after_rate < res.before_rate, res.stable
    (['dg', 'kg'], True, True)
    >>> res.tuned.law.resolved()["kg"] == res.gains["kg"]
    True
    """
    import scipy.optimize

    law = scenario.law.resolved()
    names = list(gains) if gains is not None else _default_gains(scenario.law.name, law)
    for name in names:
        if name not in law or not isinstance(law[name], float):
            raise ConfigError("gains", name, "scalar gains of the law: " + ", ".join(
                k for k, v in law.items() if isinstance(v, float)))  # fmt: skip
    low, high = bounds
    if not 0 < low < high or not math.isfinite(high):
        raise ConfigError("bounds", bounds, "0 < low < high < ∞")
    margin = check_margin(margin)
    total = maxiter + (1 if verify else 0)
    done = 0

    def generation(*_: Any) -> None:
        nonlocal done
        done = min(done + 1, maxiter)
        if progress is not None:
            progress(done, total)

    if progress is not None:
        progress(0, total)
    cases = robustness_cases(scenario, margin)
    box = (math.log(low), math.log(high))
    # a start on a bound is moved a hair inside: scipy checks it after rescaling to [0, 1],
    # where rounding can put a bound just outside
    inset = 1e-9 * (box[1] - box[0])
    start = np.clip(np.log([law[n] for n in names]), box[0] + inset, box[1] - inset)

    def objective(x: np.ndarray) -> float:
        return _worst_rate(cases, names, np.exp(x))

    found = scipy.optimize.differential_evolution(
        objective, [box] * len(names), x0=start, seed=seed,
        maxiter=maxiter, popsize=8, tol=1e-6, polish=False, init="sobol", callback=generation,
    )  # fmt: skip
    if progress is not None:
        progress(maxiter, total)  # the search may converge before maxiter generations
    best = np.exp(found.x)
    before = _worst_rate(cases, names, np.array([law[n] for n in names]))
    after = float(found.fun)
    if after > before:  # the defaults were better than anything found: keep them
        best, after = np.array([law[n] for n in names]), before
    values = {n: float(v) for n, v in zip(names, best, strict=True)}
    tuned = scenario.with_overrides({f"law.{n}": v for n, v in values.items()})
    settle_before = settle_after = None
    if verify:
        from formationlab.simulation import simulate_batch

        res = simulate_batch([scenario, tuned])
        settle_before = res[0].metrics()["team"]["settling_time_s"]
        settle_after = res[1].metrics()["team"]["settling_time_s"]
        if progress is not None:
            progress(total, total)
    return TuneResult(
        scenario, tuned, values, before, after, margin, settle_before, settle_after, verify
    )


def _default_gains(law_name: str, law: dict[str, Any]) -> list[str]:
    """The law's declared tunable gains that are scalars in this scenario."""
    return [n for n in get_law(law_name).tunable_gains() if isinstance(law.get(n), float)]

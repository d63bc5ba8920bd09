"""Reproduce the paper's Results and Conclusion: every claim, quoted, against what we measure.

Each claim of Sections V and VI is quoted and tested on the formation and behaviour the paper
names, in both forms of the laws — the paper's own (``law.feedforward: false``: no ḧ^d
feed-forward, damping on the absolute hand velocity) and ours (feed-forward on) — under the
ideal default settings and under each condition the paper blames (a slow controller, latency,
the sequential calculation order, a large K_F, a large initial error), on several seeds (the
initial perturbation).

One verdict rule everywhere (:data:`MIN_EFFECT`, :data:`CONFIDENCE`): a claim's *effect* is a
log-ratio, positive when the claim holds (say ``log(settling backward / settling forward)``
for "the backward behaviour converges slowly"). Per condition, over the seeds: it **shows**
when its mean is at least the minimum effect and its confidence interval excludes zero; it is
**absent** when the whole interval lies below the minimum effect; otherwise the data are
**inconclusive**. Over the conditions a claim *agrees* when it shows under the ideal settings,
is *partly* true when it shows only under blamed conditions (named), *disagrees* when it is
absent under every condition tried, and is *inconclusive* otherwise. A causal claim ("…
results from the latency") is read the other way: it agrees when it shows under every
condition it names.

Examples
--------
>>> [c.id for c in CLAIMS][:3]
['C1', 'C2', 'C3']
>>> round(math.exp(MIN_EFFECT), 2), CONFIDENCE
(1.25, 0.95)
"""

from __future__ import annotations

import csv
import html
import io
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formationlab.errors import ConfigError
from formationlab.paper import BEHAVIOURS, LAWS
from formationlab.paper import FORMATIONS as SHAPES

__all__ = [
    "CLAIMS",
    "CONDITIONS",
    "CONFIDENCE",
    "FORMS",
    "MIN_EFFECT",
    "Claim",
    "Reproduction",
    "check_seeds",
    "reproduce",
]

#: Conditions the paper's Results section blames, as scenario overrides. The values sit inside
#: the default coupled gains' bounds (T* ≈ 0.5 s, τ* ≈ 0.36 s for N = 5) but close enough to
#: them to show their effect. ``matched_decay`` is not a blamed condition: every law's gains
#: scaled so that its predicted decay rate is the coupled law's (laws compared like for like).
CONDITIONS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "slow_sampling": {"integration.control_period": 0.25},
    "latency": {"comms.latency_own": 0.2, "comms.latency_neighbour": 0.2},
    "sequential": {"comms.order": "sequential"},
    "sequential+slow_sampling": {"comms.order": "sequential", "integration.control_period": 0.25},
    "high_kf": {"law.kf": 2.0},
    "latency+high_kf": {"comms.latency_own": 0.2, "comms.latency_neighbour": 0.2, "law.kf": 2.0},
    "large_error": {"initial.offset": [-4.0, 3.0]},
    "matched_decay": {},
}

#: The two forms of every law: the paper's equations as printed, and ours (DESIGN §3).
FORMS: dict[str, dict[str, Any]] = {
    "paper": {"law.feedforward": False},
    "ours": {"law.feedforward": True},
}

#: The smallest effect that counts: a ratio of 1.25 (25 %) between the two sides of a claim,
#: or a 25 % margin to the threshold a claim states.
MIN_EFFECT = math.log(1.25)
#: Confidence of the intervals over seeds (Student's t).
CONFIDENCE = 0.95
#: Seeds per cell by default (the initial perturbation of each run).
SEEDS = 3
#: Effects are clipped to ± this (a diverged run against a converged one is "very large").
_CLIP = math.log(1e4)
#: Runs simulated together (one batched call, their logs in memory at once: ~0.5 GB).
_BATCH = 128
#: Measures that ignore the start-up transient (the seeded initial perturbation): from this time.
LATE_FROM_S = 10.0
#: "Finishes" a behaviour: ends within this of its slots [m].
FINISH_TOL_M = 0.05
#: "Large swinging": a heading this far from the slot's course [rad] (about 11°).
LARGE_SWING_RAD = 0.2


# --- runs -------------------------------------------------------------------------------------


@dataclass
class Run:
    """One simulated case, its team metrics and its after-transient measures."""

    key: tuple[str, ...]  # (form, seed, law, shape, behaviour, condition, variant)
    team: dict[str, Any]
    late: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        names = ("form", "seed", "law", "formation", "behaviour", "condition", "variant")
        late = {k: v for k, v in self.late.items() if not isinstance(v, list)}
        return {**dict(zip(names, self.key, strict=True)), **self.team, **late}


def late_measures(res) -> dict[str, Any]:
    """Errors and swing after the start-up transient, where the behaviour itself shows.

    ``swing_rad`` is the largest angle between a robot's heading and the direction its slot
    moves (while the slot moves faster than 5 cm/s): a robot that weaves around its path.
    """
    import numpy as np

    from formationlab.layout import LOG_COLUMNS
    from formationlab.metrics import formation_error, shape_error, wrap_angle

    late = res.t >= LATE_FROM_S
    if not late.any():
        return {"late_max_error_m": None, "late_max_shape_error_m": None, "swing_rad": None,
                "robot_late_error_m": []}  # fmt: skip
    log = res.log[late]
    c = {name: k for k, name in enumerate(LOG_COLUMNS)}
    err = np.hypot(log[..., c["hx"]] - log[..., c["hx_d"]], log[..., c["hy"]] - log[..., c["hy_d"]])
    speed = np.hypot(log[..., c["hvx_d"]], log[..., c["hvy_d"]])
    course = np.arctan2(log[..., c["hvy_d"]], log[..., c["hvx_d"]])
    swing = np.abs(wrap_angle(log[..., c["theta"]] - course))
    moving = speed > 0.05
    return {
        "late_max_error_m": float(np.nanmax(formation_error(log))),
        "late_max_shape_error_m": float(np.nanmax(shape_error(log, res.edges))),
        "swing_rad": float(np.nanmax(np.where(moving, swing, 0.0))),
        "robot_late_error_m": [float(x) for x in np.nanmax(err, axis=0)],
    }


@dataclass(frozen=True)
class Need:
    """Runs a claim needs beyond the matrix: ``variant`` of (law, shape, behaviour) under
    ``conditions``; ``overrides(law, form, condition)`` gives the variant's settings."""

    variant: str
    cases: tuple[tuple[str, str, str], ...]
    conditions: tuple[str, ...]
    overrides: Callable[..., dict[str, Any]] = field(repr=False)


class Cell:
    """The runs of one form and seed, as a claim's effect reads them (one condition in view)."""

    def __init__(self, runs: dict[tuple, Run], form: str, seed: int, condition: str):
        self._runs, self.form, self.seed, self.condition = runs, form, seed, condition

    def run(self, law: str, shape: str, behaviour: str, variant: str = "",
            condition: str | None = None) -> Run:  # fmt: skip
        key = (self.form, self.seed, law, shape, behaviour, condition or self.condition, variant)
        return self._runs[key]

    def get(self, law: str, shape: str, behaviour: str, key: str, variant: str = "",
            condition: str | None = None) -> float:  # fmt: skip
        """A measure of one run; "never" becomes the run's worst case (a settling time that
        never came: the run's duration; a stable distance never reached: 1 cm)."""
        run = self.run(law, shape, behaviour, variant, condition)
        value = run.late[key] if key in run.late else run.team.get(key)
        if value is None and key == "settling_time_s":
            return float(run.team["duration_s"])
        if value is None and key == "stable_distance_m":
            return 0.01
        return math.nan if value is None else float(value)


def _log_ratio(a: float, b: float) -> float:
    """log(a / b), clipped (a diverged run makes either side huge)."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    tiny = 1e-12
    return max(-_CLIP, min(_CLIP, math.log(max(a, tiny)) - math.log(max(b, tiny))))


# --- claims -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Claim:
    """A sentence of the paper, quoted, and the effect that tests it.

    ``effect(cell)`` is a log-ratio, positive when the claim holds; ``conditions`` are the
    ones it is read under; ``causal`` claims must show under every one of them. A claim
    without an effect is listed with ``untestable``: why it is not a measurable statement.
    """

    id: str
    sentence: str
    where: str
    subject: str
    measure: str = ""
    effect: Callable[[Cell], float] | None = field(default=None, repr=False)
    conditions: tuple[str, ...] = ("ideal",)
    causal: bool = False
    needs: tuple[Need, ...] = ()
    untestable: str = ""


_BLAMED = ("slow_sampling", "latency", "sequential", "high_kf", "latency+high_kf")
_TURNS = ("forward", "turn_left", "turn_right")


def _finishes(cell: Cell, law: str, cases: list[tuple[str, str]]) -> float:
    worst = max(cell.get(law, s, b, "final_error_m") for s, b in cases)
    return _log_ratio(FINISH_TOL_M, worst)


def _c1(cell: Cell) -> float:
    return _finishes(cell, "coupled", [("line", b) for b in BEHAVIOURS])


def _cut_short(cell: Cell, law: str, shape: str, behaviour: str, variant: str = "") -> float:
    return _log_ratio(
        cell.get(law, shape, behaviour, "path_length_m", variant),
        cell.get(law, shape, behaviour, "stable_distance_m", variant),
    )


def _c2(cell: Cell) -> float:
    # the line (the sentence) and the column and reverse V that Figs. 7-8 show: the worst
    return max(_cut_short(cell, "coupled", s, "turn_right") for s in ("line", "column", "wedge"))


def _swing(cell: Cell, law: str, shape: str, behaviours=_TURNS, variant: str = "") -> float:
    return max(cell.get(law, shape, b, "swing_rad", variant) for b in behaviours)


def _c3(cell: Cell) -> float:
    return _log_ratio(_swing(cell, "coupled", "diamond"), _swing(cell, "coupled", "line"))


def _c4(cell: Cell) -> float:
    return _log_ratio(
        cell.get("coupled", "line", "backward", "settling_time_s"),
        cell.get("coupled", "line", "forward", "settling_time_s"),
    )


def _c5_cause(cell: Cell) -> float:
    # the misbehaviours of the paragraph (line turning right, diamond swinging, line backward)
    # are worse under the condition than with the ideal controller
    def worst(condition: str) -> list[float]:
        return [
            cell.get("coupled", "line", "turn_right", "late_max_error_m", condition=condition),
            _swing_at(cell, "coupled", "diamond", condition),
            cell.get("coupled", "line", "backward", "settling_time_s", condition=condition),
        ]

    return max(_log_ratio(a, b) for a, b in zip(worst(cell.condition), worst("ideal"), strict=True))


def _swing_at(cell: Cell, law: str, shape: str, condition: str) -> float:
    return max(cell.get(law, shape, b, "swing_rad", condition=condition) for b in _TURNS)


def _mean(cell: Cell, law: str, key: str) -> float:
    values = [cell.get(law, s, b, key) for s in SHAPES for b in BEHAVIOURS]
    return sum(values) / len(values)


def _c6(cell: Cell) -> float:
    others = min(_mean(cell, law, "settling_time_s") for law in ("coupled", "saturated"))
    return _log_ratio(others, _mean(cell, "passivity", "settling_time_s"))


def _c7(cell: Cell) -> float:
    return max(_cut_short(cell, "passivity", s, b) for s in SHAPES for b in BEHAVIOURS)


def _c8(cell: Cell) -> float:
    # robot 5's error grows most from the sequential order (against the synchronous one)
    base = "slow_sampling" if "slow_sampling" in cell.condition else "ideal"
    seq = cell.run("passivity", "column", "forward").late["robot_late_error_m"]
    syn = cell.run("passivity", "column", "forward", condition=base).late["robot_late_error_m"]
    if not seq or not syn:
        return math.nan
    growth = [_log_ratio(a, b) for a, b in zip(seq, syn, strict=True)]
    return min(growth[-1], growth[-1] - max(growth[:-1]))


def _c9(cell: Cell) -> float:
    # K_F = 2 against the default, line turning right: the shape error after the transient
    high = {"ideal": "high_kf", "latency": "latency+high_kf"}[cell.condition]
    return min(
        _log_ratio(
            cell.get(law, "line", "turn_right", "late_max_shape_error_m", condition=high),
            cell.get(law, "line", "turn_right", "late_max_shape_error_m"),
        )
        for law in LAWS
    )


def _c10(cell: Cell) -> float:
    # "PAx̂ corrected": the observer's weight P (from Q) cut to a quarter, where Eq. 4 fails
    return min(
        _log_ratio(
            cell.get("passivity", "column", b, "late_max_error_m"),
            cell.get("passivity", "column", b, "late_max_error_m", "q_quarter"),
        )
        for b in ("forward", "backward")
    )


def _c11(cell: Cell) -> float:
    # Figs. 9-10: Eq. 4 adjusted (K_F reduced, PAx̂ corrected) against as it was
    return min(
        _log_ratio(
            cell.get("passivity", "column", b, "late_max_error_m"),
            cell.get("passivity", "column", b, "late_max_error_m", "eq4_adjusted"),
        )
        for b in ("forward", "backward")
    )


def _c12(cell: Cell) -> float:
    swing = max(
        _swing(cell, "saturated", s, ("forward", "turn_left", "turn_right")) for s in SHAPES
    )
    return _log_ratio(LARGE_SWING_RAD, swing)


def _c13(cell: Cell) -> float:
    back = cell.get("saturated", "line", "backward", "heading_swing_rad")
    others = [
        cell.get("saturated", s, b, "heading_swing_rad")
        for s in SHAPES
        for b in BEHAVIOURS
        if (s, b) != ("line", "backward")
    ]
    return _log_ratio(back, max(others))


def _c14(cell: Cell) -> float:
    worst = math.inf
    for case in ("door_crossing", "obstacle_avoidance"):
        for shape in ("wedge", "diamond"):
            run = cell.run("saturated", shape, case)
            t = run.team
            contact = t["collisions"] or t.get("world_collisions", 0) or t["diverged"]
            clearance = 1e-6 if contact else (t["min_clearance_m"] or 0.0)
            worst = min(worst, _log_ratio(FINISH_TOL_M, t["final_error_m"] or math.inf),
                        _log_ratio(clearance, FINISH_TOL_M))  # fmt: skip
    return worst


def _c15(cell: Cell) -> float:
    return _log_ratio(
        _mean(cell, "passivity", "final_error_m"), _mean(cell, "coupled", "final_error_m")
    )


def _c16(cell: Cell) -> float:
    slowest_other = max(_mean(cell, law, "settling_time_s") for law in ("coupled", "passivity"))
    return _log_ratio(_mean(cell, "saturated", "settling_time_s"), slowest_other)


def _c17(cell: Cell) -> float:
    # halving K_G, D_G changes the settling time more than halving K_F, D_F, for every law
    def change(law: str, variant: str) -> float:
        return max(
            abs(_log_ratio(cell.get(law, "line", b, "settling_time_s", variant),
                           cell.get(law, "line", b, "settling_time_s")))
            for b in ("forward", "turn_right")
        )  # fmt: skip

    return min(_log_ratio(change(law, "goal_half"), change(law, "formation_half")) for law in LAWS)


def _c18(cell: Cell) -> float:
    return min(_finishes(cell, law, [(s, "forward") for s in SHAPES]) for law in LAWS)


def _c19(cell: Cell) -> float:
    return min(
        _log_ratio(
            cell.get(law, "line", "turn_right", "late_max_error_m", "wide"),
            cell.get(law, "line", "turn_right", "late_max_error_m"),
        )
        for law in LAWS
    )


def _c20(cell: Cell) -> float:
    # more robots swing more, and moving slower takes it back: both must hold
    def swing(law: str, variant: str) -> float:
        return cell.get(law, "column", "turn_right", "swing_rad", variant)

    return min(
        min(_log_ratio(swing(law, "n10"), swing(law, "")),
            _log_ratio(swing(law, "n10"), swing(law, "n10_slow")))
        for law in LAWS
    )  # fmt: skip


def _scaled(law: str, names: tuple[str, ...], factor: float) -> dict[str, Any]:
    from formationlab.laws import get_law

    defaults = {g.name: g.default for g in get_law(law).gains}
    return {f"law.{n}": defaults[n] * factor for n in names if n in defaults}


def _goal_half(law: str, form: str, condition: str) -> dict[str, Any]:
    return _scaled(law, ("kg", "dg", "d"), 0.5)


def _formation_half(law: str, form: str, condition: str) -> dict[str, Any]:
    return _scaled(law, ("kf", "df"), 0.5)


def _q_quarter(law: str, form: str, condition: str) -> dict[str, Any]:
    return _scaled(law, ("Q",), 0.25)


def _eq4_adjusted(law: str, form: str, condition: str) -> dict[str, Any]:
    return {**_scaled(law, ("Q",), 0.25), "law.kf": 0.1}


_ALL_CONDITIONS = ("ideal", *_BLAMED, "large_error")

CLAIMS: tuple[Claim, ...] = (
    Claim("C1", "The control law of Eq. (3) can finish all the behaviors of line formation.",
          "§V ¶1", "Eq. 3, line, all four behaviours",
          f"log({FINISH_TOL_M} m / largest final error)", _c1, _ALL_CONDITIONS),
    Claim("C2", "But, during turn right behavior, the performance of the multi-robot team "
          "becomes bad, only stable movement 10m.", "§V ¶1, Figs. 7–8",
          "Eq. 3 turning right: line, column, reverse V (wedge)",
          "log(path length / stable distance), the worst of the three", _c2, _ALL_CONDITIONS),
    Claim("C3", "The control law for diamond formation also has bad performance, and gets "
          "large swinging.", "§V ¶1", "Eq. 3, diamond vs line, forward and turns",
          "log(diamond's largest swing / line's)", _c3, _ALL_CONDITIONS),
    Claim("C4", "In addition, the backward behavior of line formation has slow convergence.",
          "§V ¶1", "Eq. 3, line", "log(settling time backward / forward)", _c4,
          _ALL_CONDITIONS),
    Claim("C5", "From the simulation results mentioned as above, the bad performance results "
          "from large calculation for angle and velocity and the latency between the robots.",
          "§V ¶1", "Eq. 3: C2–C4's measures under the blamed condition vs ideal",
          "log(measure under the condition / ideal), the largest of the three", _c5_cause,
          ("slow_sampling", "latency"), causal=True),
    Claim("C6", "The control law of Eq. (4) has quite fast convergent speed, but stable "
          "movement in short distance.", "§V ¶2", "Eq. 4 vs Eqs. 3 and 5, 16 behaviours",
          "log(faster other law's mean settling time / Eq. 4's)", _c6,
          ("ideal", "matched_decay")),
    Claim("C7", "Hence, this control law can only makes the robots stable movement in shorter "
          "distance. Enlarging movement distance results in oscillating, slow convergence, "
          "and then divergence finally.", "§V ¶2", "Eq. 4, 16 behaviours",
          "log(path length / stable distance), the worst behaviour", _c7, _ALL_CONDITIONS),
    Claim("C8", "Besides, the final robot in the team occurs unstable because of calculation "
          "order.", "§V ¶2", "Eq. 4, column forward, each robot's late error",
          "robot 5's error growth from sequential order, beyond the others' (log-ratio)",
          _c8, ("sequential", "sequential+slow_sampling"), causal=True),
    Claim("C9", "By simulation experiment, data shows that the unstable phenomenon results "
          "from maintaining formation, the term K_f. … Hence, K_f is reduced for formation "
          "stability.", "§V ¶3", "every law, line turning right, K_F = 2 vs default",
          "log(shape error with K_F = 2 / default), the least of the three laws", _c9,
          ("ideal", "latency")),
    Claim("C10", "In addition, PAx̂_i is also corrected because being another factor of the "
          "system in unstable.", "§V ¶3", "Eq. 4, column forward and backward, Q (so P) / 4",
          "log(late error as is / with P quartered)", _c10, ("ideal", "latency+high_kf"),
          needs=(Need("q_quarter", (("passivity", "column", "forward"),
                                    ("passivity", "column", "backward")),
                      ("ideal", "latency+high_kf"), _q_quarter),)),
    Claim("C11", "Fig. 9. / Fig. 10. The compared performance of forward / backward behavior in "
          "column formation by adjusting Eq. (4).", "§V, Figs. 9–10",
          "Eq. 4, column forward and backward, K_F = 0.1 and P / 4",
          "log(late error as is / adjusted)", _c11, ("latency", "latency+high_kf"),
          needs=(Need("eq4_adjusted", (("passivity", "column", "forward"),
                                       ("passivity", "column", "backward")),
                      ("latency", "latency+high_kf"), _eq4_adjusted),)),
    Claim("C12", "During tracking the planned trajectories, this control algorithm does not "
          "have large swinging in all formation behaviors.", "§V ¶4",
          "Eq. 5, four formations, forward and turns",
          f"log({LARGE_SWING_RAD} rad / largest swing)", _c12,
          ("ideal", "matched_decay", *_BLAMED)),
    Claim("C13", "The robots only have large orientation movement in the backward behavior of "
          "line formation, but finish the other formation very well.", "§V ¶4",
          "Eq. 5, line backward vs every other formation and behaviour",
          "log(line backward's heading swing / the largest other)", _c13, ("ideal",)),
    Claim("C14", "Figs. 11 and 12 show that the control algorithm finishes the behaviors of "
          "crossing over a door and avoiding the obstacle, respectively, very well.",
          "§V ¶4, Figs. 11–12", "Eq. 5, door and obstacle, diamond (the captions) and "
          "reverse V (§IV)", f"log of the margins to {FINISH_TOL_M} m: final error, clearance",
          _c14, ("ideal",)),
    Claim("C15", "In addition, the state observer results in the deviation of robot state as "
          "inappropriate design. This is the state observer makes that the robot position "
          "cannot be controlled accurately.", "§V ¶5", "Eq. 4 vs Eq. 3, 16 behaviours",
          "log(Eq. 4's mean final error / Eq. 3's)", _c15, _ALL_CONDITIONS),
    Claim("C16", "Eq. (5) is the best way of formation control, but its convergent speed is the "
          "slowest.", "§V ¶5", "Eq. 5 vs Eqs. 3 and 4, 16 behaviours",
          "log(Eq. 5's mean settling time / the slower other's)", _c16,
          ("ideal", "matched_decay", "large_error")),
    Claim("C17", "In all of the formation control laws, K_g and D_g are the most important "
          "factors.", "§VI", "every law, line forward and turning right, gains halved",
          "log(settling change with K_G, D_G halved / with K_F, D_F halved)", _c17,
          ("ideal",),
          needs=(Need("goal_half", tuple((law, "line", b) for law in LAWS
                                         for b in ("forward", "turn_right")),
                      ("ideal",), _goal_half),
                 Need("formation_half", tuple((law, "line", b) for law in LAWS
                                              for b in ("forward", "turn_right")),
                      ("ideal",), _formation_half))),
    Claim("C18", "Four formations can be achieved by adjusting these two parameters.", "§VI",
          "every law, the four formations forward, default gains",
          f"log({FINISH_TOL_M} m / largest final error)", _c18, ("ideal",)),
    Claim("C19", "However, too large formation distance will make the system in unstable.",
          "§VI", "every law, line turning right, 6 m spacing vs 2 m",
          "log(late error at 6 m / at 2 m)", _c19, ("ideal", "latency"),
          needs=(Need("wide", tuple((law, "line", "turn_right") for law in LAWS),
                      ("ideal", "latency"),
                      lambda law, form, condition: {"formation.spacing": 6.0}),)),
    Claim("C20", "In addition, increasing robot number in a team will make swinging serious, "
          "but can be solved by decreasing movement velocity.", "§VI",
          "every law, column turning right: 10 robots vs 5, and at 0.25 vs 0.5 m/s",
          "the smaller of log(swing 10 / 5 robots) and log(swing at 0.5 / 0.25 m/s)", _c20,
          ("ideal", "latency"),
          needs=(Need("n10", tuple((law, "column", "turn_right") for law in LAWS),
                      ("ideal", "latency"),
                      lambda law, form, condition: {"robots.count": 10}),
                 Need("n10_slow", tuple((law, "column", "turn_right") for law in LAWS),
                      ("ideal", "latency"),
                      lambda law, form, condition: {"robots.count": 10,
                                                    "motion.cruise_speed": 0.25}))),
    Claim("N1", "Such result has the performance of stable movement and fast convergent speed "
          "like human behaviors during line formation.", "§V ¶1", "Eq. 3, line",
          untestable="\"like human behaviors\" names no measure (C1 and C4 test the rest)"),
    Claim("N2", "The movement of this formation can finish 24m.", "§V ¶1", "Eq. 3, line",
          untestable="describes the paper's set-up: forward and backward are 24 m here too"),
    Claim("N3", "After adjusting the parameters for these factors, Figs. 7 and 8 have very "
          "well performance.", "§V ¶1, Figs. 7–8", "Eq. 3, column and reverse V turning right",
          untestable="the figures are not in our copy of the paper; C2 shows no bad turn to "
                     "fix, and `formationlab tune` adjusts gains for latency (docs/analysis.md)"),
    Claim("N4", "Hence, it is possible for the formation control of practical two-wheel mobile "
          "robots.", "§V ¶4", "Eq. 5", untestable="practicality on hardware"),
    Claim("N5", "In addition, K_f is adjusted to get the best performance.", "§V ¶4", "Eq. 5",
          untestable="describes the authors' tuning; C9 tests the effect of K_F"),
    Claim("N6", "To summarize, Eq. (3) needs the robots' velocity to control team formation. It "
          "is not practical to implement for formation control. Besides, the huge computation "
          "time makes the finish of formation control difficult.", "§V ¶5", "Eq. 3",
          untestable="practicality and computation time of the authors' implementation; the "
                     "effect of a slow controller is C5's slow_sampling"),
    Claim("N7", "It is practical to replace velocity with state observer as Eq. (4). However, "
          "huge computation time is a very heavy loading to implement the state observer for "
          "formation control. It is difficult to implement for the huge members of a "
          "multi-robot team.", "§V ¶5", "Eq. 4",
          untestable="computation cost on the authors' hardware (docs/benchmarks.md measures "
                     "ours: the observer costs the same order as Eq. 3 per robot)"),
    Claim("N8", "The demonstration shows that for a multi-robot team, formation control needs "
          "not only path planning and motion control like traditional robot control, but "
          "also formation planning to maintain stability for solve special events.", "§VI",
          "door crossing", untestable="a design argument; the door crossing without the "
                                      "switch is a collision (tests/test_planning.py)"),
    Claim("N9", "Regardless of maintaining team formation, these two parameters decide the "
          "trajectory following from start to end position.", "§VI", "every law",
          untestable="restates C17"),
)  # fmt: skip


# --- verdicts ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Effect:
    """A claim's effect in one form and condition, over the seeds."""

    values: tuple[float, ...]
    mean: float
    low: float
    high: float
    result: str  # shows | absent | inconclusive


def summarise(values: list[float]) -> Effect:
    """The mean and confidence interval of an effect over seeds, and what they show."""
    import numpy as np
    import scipy.stats

    x = np.asarray(values, dtype=float)
    if len(x) == 0 or not np.all(np.isfinite(x)):
        return Effect(tuple(x), math.nan, math.nan, math.nan, "inconclusive")
    mean = float(x.mean())
    if len(x) < 2:
        low = high = math.nan
    else:
        half = float(scipy.stats.t.ppf(0.5 + CONFIDENCE / 2, len(x) - 1)) * float(
            x.std(ddof=1) / math.sqrt(len(x))
        )
        low, high = mean - half, mean + half
    if len(x) >= 2 and low > 0 and mean >= MIN_EFFECT:
        result = "shows"
    elif len(x) >= 2 and high < MIN_EFFECT:
        result = "absent"
    else:
        result = "inconclusive"
    return Effect(tuple(float(v) for v in x), mean, low, high, result)


def verdict(claim: Claim, effects: dict[str, Effect]) -> tuple[str, str]:
    """A claim's verdict in one form from its effects per condition (see the module
    docstring), and under which conditions it shows."""
    shows = [c for c, e in effects.items() if e.result == "shows"]
    absent = [c for c, e in effects.items() if e.result == "absent"]
    when = ", ".join(shows)
    if claim.causal:
        if effects and len(shows) == len(effects):
            return "agrees", when
        if shows:
            return "partly", when
        return ("disagrees" if effects and len(absent) == len(effects) else "inconclusive"), ""
    if "ideal" in shows:
        return "agrees", when
    if shows:
        return "partly", when
    return ("disagrees" if effects and len(absent) == len(effects) else "inconclusive"), ""


# --- running ----------------------------------------------------------------------------------


def matched_gains(law: str, form: str, target: float) -> dict[str, Any]:
    """The law's gains scaled by one factor so that its predicted decay rate at rest (line,
    5 robots) is ``target`` [1/s] (the closest on a log grid of factors 1/8…8 when none
    matches exactly; its predicted rate can saturate as gains grow)."""
    import numpy as np
    import scipy.optimize

    from formationlab import paper
    from formationlab.analysis import predict
    from formationlab.analysis.tune import _default_gains
    from formationlab.simulation import to_scenario

    base = to_scenario(paper.behaviour("line", "forward", law=law)).with_overrides(FORMS[form])
    gains = base.law.resolved()
    names = _default_gains(law, gains)

    def setting(c: float) -> dict[str, Any]:
        return {f"law.{n}": gains[n] * c for n in names}

    def rate(log_c: float) -> float:
        return -predict(base.with_overrides(setting(math.exp(log_c)))).rate - target

    grid = np.linspace(math.log(1 / 8), math.log(8), 25)
    values = np.array([rate(g) for g in grid])
    best = float(grid[int(np.argmin(np.abs(values)))])
    crossings = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    if len(crossings):
        k = int(crossings[np.argmin(np.abs(grid[crossings] - best))])
        best = scipy.optimize.brentq(rate, grid[k], grid[k + 1], xtol=1e-4)
    return setting(math.exp(best))


def _matched_all(forms: tuple[str, ...]) -> dict[tuple[str, str], dict[str, Any]]:
    from formationlab import paper
    from formationlab.analysis import predict
    from formationlab.simulation import to_scenario

    out = {}
    for form in forms:
        coupled = to_scenario(paper.behaviour("line", "forward")).with_overrides(FORMS[form])
        target = -predict(coupled).rate
        for law in LAWS:
            out[(form, law)] = {} if law == "coupled" else matched_gains(law, form, target)
    return out


def _cases(conditions: dict[str, dict[str, Any]], forms: tuple[str, ...], seeds: int,
           duration_scale: float) -> Iterator[tuple[tuple, Any]]:  # fmt: skip
    from formationlab import paper
    from formationlab.simulation import to_scenario

    matched = _matched_all(forms) if "matched_decay" in conditions else {}

    bases: dict[tuple[str, str, str], Any] = {}

    def base(law: str, shape: str, behaviour: str) -> Any:
        # compiled once; every form, seed and condition of it reuses its reference
        if (law, shape, behaviour) not in bases:
            if behaviour in ("door_crossing", "obstacle_avoidance"):
                data = getattr(paper, behaviour)(law=law, shape=shape)
            else:
                data = paper.behaviour(shape, behaviour, law=law)
            bases[(law, shape, behaviour)] = to_scenario(data)
        return bases[(law, shape, behaviour)]

    def make(form, seed, law, shape, behaviour, condition, variant="", extra=None):
        sc = base(law, shape, behaviour).with_overrides({"seed": seed})
        over = (
            {**FORMS[form], **conditions[condition], **matched.get((form, law), {})}
            if (condition == "matched_decay")
            else {**FORMS[form], **conditions[condition]}
        )
        over.update(extra or {})
        if duration_scale != 1.0:
            over["integration.duration"] = sc.integration.duration * duration_scale
        return (form, seed, law, shape, behaviour, condition, variant), sc.with_overrides(over)

    for form in forms:
        for seed in range(1, seeds + 1):
            for condition in conditions:
                laws = [x for x in LAWS if condition != "matched_decay" or x != "coupled"]
                for law in laws:
                    for shape in SHAPES:
                        for behaviour in BEHAVIOURS:
                            yield make(form, seed, law, shape, behaviour, condition)
            for law in LAWS:
                for case in ("door_crossing", "obstacle_avoidance"):
                    for shape in ("wedge", "diamond"):
                        yield make(form, seed, law, shape, case, "ideal")
            for claim in CLAIMS:
                for need in claim.needs:
                    for condition in need.conditions:
                        if condition not in conditions:
                            continue
                        for law, shape, behaviour in need.cases:
                            extra = need.overrides(law, form, condition)
                            yield make(
                                form,
                                seed,
                                law,
                                shape,
                                behaviour,
                                condition,
                                need.variant,
                                {**conditions[condition], **extra},
                            )


@dataclass
class Reproduction:
    """All runs, and per claim and form the effects per condition and the verdict."""

    runs: list[Run]
    effects: dict[tuple[str, str], dict[str, Effect]]  # (claim id, form) -> condition -> effect
    verdicts: dict[tuple[str, str], tuple[str, str]]  # (claim id, form) -> (verdict, when)
    forms: tuple[str, ...]
    seeds: int
    conditions: dict[str, dict[str, Any]]

    def results_csv(self) -> str:
        rows = [r.row() for r in self.runs]
        keys = list(dict.fromkeys(k for row in rows for k in row))
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in keys})
        return buf.getvalue()

    def claims_csv(self) -> str:
        """One row per claim, form and condition: the effect, its interval, what it shows,
        and the claim's verdict in that form."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(CLAIM_COLUMNS)
        for claim in CLAIMS:
            for form in self.forms:
                verdict_, when = self.verdicts[(claim.id, form)]
                rows = self.effects.get((claim.id, form)) or {"": None}
                for condition, e in rows.items():
                    numbers = ([len(e.values), _num(e.mean), _num(e.low), _num(e.high), e.result]
                               if e else ["", "", "", "", ""])  # fmt: skip
                    writer.writerow([claim.id, claim.where, claim.sentence, claim.subject,
                                     claim.measure or claim.untestable, form, condition,
                                     *numbers, verdict_, when])  # fmt: skip
        return buf.getvalue()

    def markdown(self) -> str:
        """The claims table of docs/analysis.md (one row per claim, a column per form)."""
        lines = [
            "| claim | the paper | tested on | " + " | ".join(self.forms) + " |",
            "| --- | --- | --- | " + " | ".join("---" for _ in self.forms) + " |",
        ]
        for claim in CLAIMS:
            cells = []
            for form in self.forms:
                v, when = self.verdicts[(claim.id, form)]
                ideal = self.effects.get((claim.id, form), {})
                shown = _effect_text(ideal)
                cells.append(f"**{v}**" + (f" (under {when})" if v == "partly" else "")
                             + (f": {shown}" if shown else ""))  # fmt: skip
            lines.append(f"| {claim.id} ({claim.where}) | {claim.sentence} | {claim.subject} | "
                         + " | ".join(cells) + " |")  # fmt: skip
        return "\n".join(lines) + "\n"

    def report_html(self) -> str:
        esc = html.escape
        colour = {"agrees": "#1b7f3b", "partly": "#b7791f", "disagrees": "#c53030",
                  "inconclusive": "#555", "not testable": "#555"}  # fmt: skip
        body = []
        for claim in CLAIMS:
            cells = []
            for form in self.forms:
                v, when = self.verdicts[(claim.id, form)]
                effects = self.effects.get((claim.id, form), {})
                rows = "".join(
                    f"<li>{esc(c)}: {esc(_effect_text({c: e}, with_condition=False))} "
                    f"<i>{esc(e.result)}</i></li>"
                    for c, e in effects.items()
                )
                cells.append(
                    f"<td><b style='color:{colour.get(v, '#000')}'>{esc(v)}</b>"
                    + (f" — under {esc(when)}" if when else "")
                    + (f"<ul>{rows}</ul>" if rows else "")
                    + "</td>"
                )
            body.append(
                f"<tr><td>{claim.id}</td><td>{esc(claim.where)}</td>"
                f"<td>“{esc(claim.sentence)}”</td><td>{esc(claim.subject)}<br>"
                f"<small>{esc(claim.measure or claim.untestable)}</small></td>"
                + "".join(cells)
                + "</tr>"
            )
        conditions = "".join(
            f"<li><b>{esc(k)}</b>: {esc(str(v) if v else 'default settings')}</li>"
            for k, v in self.conditions.items()
        )
        forms = "".join(f"<th>{esc(f)} form</th>" for f in self.forms)
        return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>formationlab — reproducing the paper</title>
<style>body{{font-family:sans-serif;max-width:1400px;margin:2em auto;line-height:1.4}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;vertical-align:top}}
th{{background:#f2f2f2}}ul{{margin:0;padding-left:1.2em;font-size:90%}}</style></head><body>
<h1>Reproducing Tu &amp; Chang Chien, Sections V and VI</h1>
<p>{len(self.runs)} runs: laws × formations × behaviours under each condition, in the paper's
form of the laws (no feed-forward, damping on the absolute hand velocity) and ours
(feed-forward on), {self.seeds} seeds each (the initial perturbation), plus the door crossing
and the obstacle avoidance (reverse V and diamond) and the variants some claims need.</p>
<h2>The verdict rule</h2>
<p>Each claim is tested by an <i>effect</i>: a log-ratio, positive when the claim holds.
Per condition, over the seeds, with a {CONFIDENCE:.0%} Student-t interval: it
<i>shows</i> when its mean is at least {MIN_EFFECT:.3f} (a ratio of
{math.exp(MIN_EFFECT):.2f}) and the interval excludes zero; it is <i>absent</i> when the whole
interval lies below {MIN_EFFECT:.3f}; otherwise <i>inconclusive</i>. A claim
<b>agrees</b> when it shows under the ideal settings; is <b>partly</b> true when it shows only
under the conditions listed; <b>disagrees</b> when it is absent under every condition tried;
is <b>inconclusive</b> otherwise. A causal claim (“… results from …”) agrees only when it
shows under every condition it names. Effects are shown as mean [interval] (ratio).</p>
<h2>Conditions</h2><ul>{conditions}</ul>
<h2>Claims</h2>
<table><tr><th>id</th><th>where</th><th>the paper</th><th>tested on</th>{forms}</tr>
{chr(10).join(body)}
</table>
<p>Every run's metrics are in <code>results.csv</code>; every effect in <code>claims.csv</code>.
</p>
</body></html>
"""

    def save(self, directory: str | Path) -> Path:
        """Write the files into ``directory`` as one :class:`~formationlab.rundir.RunDir`
        transaction; return the (absolute) directory."""
        from formationlab.rundir import RunDir

        with RunDir(directory) as out:
            self.write_files(out.path)
        return out.target

    def write_files(self, directory: str | Path) -> None:
        """Write ``results.csv``, ``claims.csv``, ``claims.md`` and ``report.html`` into an
        existing folder as they are (no transaction)."""
        directory = Path(directory)
        (directory / "results.csv").write_text(self.results_csv(), encoding="utf-8")
        (directory / "claims.csv").write_text(self.claims_csv(), encoding="utf-8")
        (directory / "claims.md").write_text(self.markdown(), encoding="utf-8")
        (directory / "report.html").write_text(self.report_html(), encoding="utf-8")


#: The columns of claims.csv.
CLAIM_COLUMNS = ("id", "where", "claim", "subject", "measure", "form", "condition", "seeds",
                 "effect", "ci_low", "ci_high", "shows", "verdict", "when")  # fmt: skip


def _num(x: float) -> str:
    return "" if math.isnan(x) else f"{x:.4g}"


def _effect_text(effects: dict[str, Effect], with_condition: bool = True) -> str:
    """``condition: mean [low, high] (×ratio)`` for the ideal condition, or the first."""
    if not effects:
        return ""
    condition = "ideal" if "ideal" in effects else next(iter(effects))
    e = effects[condition]
    if math.isnan(e.mean):
        return f"{condition}: n/a" if with_condition else "n/a"
    interval = "" if math.isnan(e.low) else f" [{e.low:.2f}, {e.high:.2f}]"
    text = f"{e.mean:.2f}{interval} (×{math.exp(e.mean):.3g})"
    return f"{condition}: {text}" if with_condition else text


def reproduce(
    conditions: dict[str, dict[str, Any]] | None = None,
    duration_scale: float = 1.0,
    seeds: int = SEEDS,
    forms: tuple[str, ...] = ("paper", "ours"),
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Run the matrix in both forms over ``seeds`` seeds and check every claim of
    :data:`CLAIMS` (a subset of :data:`CONDITIONS` reads each claim under those given)."""
    from formationlab.simulation import simulate_batch

    conditions = CONDITIONS if conditions is None else conditions
    if "ideal" not in conditions:
        raise ConfigError("conditions", list(conditions), "a set including 'ideal'")
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise ConfigError("conditions", unknown, "names from " + ", ".join(CONDITIONS))
    check_seeds(seeds)
    for form in forms:
        if form not in FORMS:
            raise ConfigError("forms", form, "paper or ours")
    if progress:
        progress("matching the laws' decay rates" if "matched_decay" in conditions
                 else "building the runs")  # fmt: skip
    keys, scenarios = zip(*_cases(conditions, forms, seeds, duration_scale), strict=True)
    runs: dict[tuple, Run] = {}
    # in batches that fit in memory (each run's log is kept until its measures are taken)
    for start in range(0, len(scenarios), _BATCH):
        if progress:
            progress(f"simulations {start}/{len(scenarios)}")
        part = slice(start, start + _BATCH)
        for key, res in zip(keys[part], simulate_batch(list(scenarios[part])), strict=True):
            runs[key] = Run(key, team=res.metrics()["team"], late=late_measures(res))
    effects: dict[tuple[str, str], dict[str, Effect]] = {}
    verdicts: dict[tuple[str, str], tuple[str, str]] = {}
    for claim in CLAIMS:
        for form in forms:
            if claim.effect is None:
                verdicts[(claim.id, form)] = ("not testable", "")
                continue
            per = {}
            for condition in claim.conditions:
                if condition not in conditions:
                    continue
                values = [_safe(claim.effect, Cell(runs, form, seed, condition))
                          for seed in range(1, seeds + 1)]  # fmt: skip
                per[condition] = summarise(values)
            effects[(claim.id, form)] = per
            verdicts[(claim.id, form)] = verdict(claim, per)
    return Reproduction(list(runs.values()), effects, verdicts, forms, seeds, conditions)


def check_seeds(seeds: Any, field: str = "seeds") -> int:
    """``seeds`` if it is a whole number from 2 to 100 (an interval needs two), else the
    usual one-line error."""
    if not isinstance(seeds, int) or isinstance(seeds, bool) or not 2 <= seeds <= 100:
        raise ConfigError(field, seeds, "a whole number from 2 to 100 (an interval needs two)")
    return seeds


def _safe(effect: Callable[[Cell], float], cell: Cell) -> float:
    """An effect, NaN when a run it reads was not made (a subset of the conditions)."""
    try:
        return float(effect(cell))
    except KeyError:
        return math.nan

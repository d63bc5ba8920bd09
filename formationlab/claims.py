"""The paper's claims (Sections V and VI), each quoted with the effect that tests it.

A claim's effect is a function of one :class:`Cell` — the runs of one form of the laws, one
seed and one condition — returning a log-ratio that is positive when the claim holds;
:mod:`formationlab.reproduce` runs the cells and applies the verdict rule. Claims that need
runs beyond the law × formation × behaviour matrix say so (:class:`Need`); sentences that
state no measurable effect are listed with the reason (``untestable``).

Examples
--------
>>> [c.id for c in CLAIMS][:3]
['C1', 'C2', 'C3']
>>> sum(c.effect is not None for c in CLAIMS)
21
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from formationlab.reproduce import Run

from formationlab.paper import BEHAVIOURS, LAWS
from formationlab.paper import FORMATIONS as SHAPES

__all__ = ["CLAIMS", "CONDITIONS", "FINISH_TOL_M", "FORMS", "LARGE_SWING_RAD", "Cell", "Claim",
           "Need"]  # fmt: skip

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

#: The smallest effect that counts is reproduce.MIN_EFFECT; effects are clipped to ± this
#: (a diverged run against a converged one is "very large").
_CLIP = math.log(1e4)
#: "Finishes" a behaviour: ends within this of its slots [m].
FINISH_TOL_M = 0.05
#: "Large swinging": a heading this far from the slot's course [rad] (about 11°).
LARGE_SWING_RAD = 0.2


@dataclass(frozen=True)
class Need:
    """Runs a claim needs beyond the matrix: ``variant`` of (law, shape, behaviour) under
    ``conditions``; ``overrides(law, form, condition)`` gives the variant's settings.

    Examples
    --------
    C10 needs the passivity law with its P quartered (Q / 4), beyond the matrix:

    >>> need = next(c for c in CLAIMS if c.id == "C10").needs[0]
    >>> need.variant, need.cases[0], need.conditions
    ('q_quarter', ('passivity', 'column', 'forward'), ('ideal', 'latency+high_kf'))
    >>> need.overrides("passivity", "ours", "ideal")
    {'law.Q': 25.0}
    """

    variant: str
    cases: tuple[tuple[str, str, str], ...]
    conditions: tuple[str, ...]
    overrides: Callable[..., dict[str, Any]] = field(repr=False)


class Cell:
    """The runs of one form and seed, as a claim's effect reads them (one condition in view).

    Examples
    --------
    >>> from formationlab.reproduce import Run
    >>> run = Run(key=("ours", 1, "coupled", "line", "forward", "ideal", ""),
    ...           team={"settling_time_s": None, "duration_s": 60.0, "final_error_m": 0.002})
    >>> cell = Cell({run.key: run}, form="ours", seed=1, condition="ideal")
    >>> cell.get("coupled", "line", "forward", "final_error_m")
    0.002
    >>> cell.get("coupled", "line", "forward", "settling_time_s")  # never settled: the duration
    60.0
    """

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

    Examples
    --------
    >>> c1 = CLAIMS[0]
    >>> c1.id, c1.where, c1.subject
    ('C1', '§V ¶1', 'Eq. 3, line, all four behaviours')
    >>> c1.measure
    'log(0.05 m / largest final error)'
    >>> untestable = next(c for c in CLAIMS if c.effect is None)
    >>> untestable.id, untestable.untestable
    ('N1', '"like human behaviors" names no measure (C1 and C4 test the rest)')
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


def _improvement(cell: Cell, law: str, cases: list[tuple[str, str]], variant: str) -> float:
    """How much ``variant`` lowers the late error of every case, the least of them
    (log(as is / variant), positive when it helps)."""
    return min(
        _log_ratio(
            cell.get(law, shape, b, "late_max_error_m"),
            cell.get(law, shape, b, "late_max_error_m", variant),
        )
        for shape, b in cases
    )


def _c10(cell: Cell) -> float:
    # "PAx̂ corrected": the observer's weight P (from Q) cut to a quarter, where Eq. 4 fails
    return _improvement(cell, "passivity", [("column", "forward"), ("column", "backward")],
                        "q_quarter")  # fmt: skip


def _c11(cell: Cell) -> float:
    # Figs. 9-10: Eq. 4 adjusted (K_F reduced, PAx̂ corrected) against as it was
    return _improvement(cell, "passivity", [("column", "forward"), ("column", "backward")],
                        "eq4_adjusted")  # fmt: skip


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


def _c21(cell: Cell) -> float:
    return _improvement(cell, "coupled", [("column", "turn_right"), ("wedge", "turn_right")],
                        "retuned")  # fmt: skip


@functools.lru_cache(maxsize=32)
def _retuned_gains(form: str, condition: str) -> tuple[tuple[str, float], ...]:
    """Eq. 3's gains as `formationlab tune` sets them for the column turning right in
    ``form`` under ``condition`` (robust to 1.2 × its period and latency; deterministic)."""
    from formationlab import paper
    from formationlab.analysis.tune import tune
    from formationlab.simulation import to_scenario

    sc = to_scenario(paper.behaviour("column", "turn_right"))
    result = tune(sc.with_overrides({**FORMS[form], **CONDITIONS[condition]}), maxiter=8,
                  margin=1.2, verify=False)  # fmt: skip
    return tuple(sorted(result.gains.items()))


def _retuned(law: str, form: str, condition: str) -> dict[str, Any]:
    return {f"law.{name}": value for name, value in _retuned_gains(form, condition)}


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
    Claim("C21", "After adjusting the parameters for these factors, Figs. 7 and 8 have very "
          "well performance.", "§V ¶1, Figs. 7–8",
          "Eq. 3, column and reverse V turning right, gains from `formationlab tune` for the "
          "condition", "log(late error at default gains / re-tuned), the smaller of the two",
          _c21, ("ideal", "slow_sampling", "latency"),
          needs=(Need("retuned", (("coupled", "column", "turn_right"),
                                  ("coupled", "wedge", "turn_right")),
                      ("ideal", "slow_sampling", "latency"), _retuned),)),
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

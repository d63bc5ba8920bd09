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

from formationlab.claims import CLAIMS, CONDITIONS, FORMS, Cell, Claim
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

#: The smallest effect that counts: a ratio of 1.25 (25 %) between the two sides of a claim,
#: or a 25 % margin to the threshold a claim states.
MIN_EFFECT = math.log(1.25)
#: Confidence of the intervals over seeds (Student's t).
CONFIDENCE = 0.95
#: Seeds per cell by default (the initial perturbation of each run).
SEEDS = 3
#: Runs per shard (simulated together, their logs in memory at once: ~0.5 GB).
_BATCH = 128
#: Measures that ignore the start-up transient (the seeded initial perturbation): from this time.
LATE_FROM_S = 10.0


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


def measures(res) -> tuple[dict[str, Any], dict[str, Any]]:
    """What a run keeps of its result: its team metrics and its :func:`late_measures`."""
    return res.metrics()["team"], late_measures(res)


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
        sc = base(law, shape, behaviour)
        gains = matched.get((form, law), {}) if condition == "matched_decay" else {}
        over = {"seed": seed, **FORMS[form], **conditions[condition], **gains, **(extra or {})}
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
                                extra,
                            )


@dataclass
class Reproduction:
    """All runs, and per claim and form the effects per condition and the verdict.

    Examples
    --------
    >>> run = Run(key=("ours", 1, "coupled", "line", "forward", "ideal", ""),
    ...           team={"final_error_m": 0.002})
    >>> rep = Reproduction(runs=[run], effects={}, verdicts={}, forms=("ours",), seeds=2,
    ...                    conditions={"ideal": {}})
    >>> print(rep.results_csv(), end="")
    form,seed,law,formation,behaviour,condition,variant,final_error_m
    ours,1,coupled,line,forward,ideal,,0.002
    """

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
    :data:`CLAIMS` (a subset of :data:`CONDITIONS` reads each claim under those given).

    The cases run through the sweep's shard runner
    (:func:`~formationlab.sweep.simulate_in_shards`): those that share a kernel call together,
    :data:`_BATCH` at most, each run's measures taken as its shard finishes.

    Examples
    --------
    The whole matrix takes minutes (``formationlab reproduce`` runs it); its arguments are
    checked before anything runs:

    >>> try:
    ...     reproduce(conditions={"ideal": {}, "latncy": {}}, seeds=2)
    ... except ConfigError as err:
    ...     print(err.field, err.value)
    conditions ['latncy']
    >>> sorted(CONDITIONS)[:3]  # the conditions a claim can be read under
    ['high_kf', 'ideal', 'large_error']
    """
    from formationlab.sweep import simulate_in_shards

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
    counted = None if progress is None else _simulations(progress)
    measured = simulate_in_shards(scenarios, measures, size=_BATCH, progress=counted)
    runs: dict[tuple, Run] = {}
    for key, (team, late) in zip(keys, measured, strict=True):
        runs[key] = Run(key, team=team, late=late)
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


def _simulations(progress: Callable[[str], None]) -> Callable[[int, int], None]:
    """``progress(done, total)`` of the shard runner as reproduce's stage text."""
    return lambda done, total: progress(f"simulations {done}/{total}")


def check_seeds(seeds: Any, field: str = "seeds") -> int:
    """``seeds`` if it is a whole number from 2 to 100 (an interval needs two), else the
    usual one-line error.

    Examples
    --------
    >>> check_seeds(3)
    3
    >>> try:
    ...     check_seeds(1, field="--seeds")
    ... except ConfigError as err:
    ...     print(err)
    --seeds: got 1, expected a whole number from 2 to 100 (an interval needs two)
    """
    if not isinstance(seeds, int) or isinstance(seeds, bool) or not 2 <= seeds <= 100:
        raise ConfigError(field, seeds, "a whole number from 2 to 100 (an interval needs two)")
    return seeds


def _safe(effect: Callable[[Cell], float], cell: Cell) -> float:
    """An effect, NaN when a run it reads was not made (a subset of the conditions)."""
    try:
        return float(effect(cell))
    except KeyError:
        return math.nan

"""Reproduce the paper's Results section: each claim next to what we measure, and when it holds.

The matrix law × formation × behaviour (plus the door crossing and the obstacle avoidance) is run
under the ideal default settings and under each condition the paper blames for misbehaviour —
a slow controller sample period, latency between the robots, the sequential calculation order,
a large K_F, a large initial error — so the report shows under which condition each claim
appears and under which it does not. Where our measurement disagrees with the paper, the
verdict says so.

Examples
--------
>>> [c.id for c in CLAIMS][:3]
['C1', 'C2', 'C3']
"""

from __future__ import annotations

import csv
import html
import io
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formationlab.errors import ConfigError
from formationlab.paper import BEHAVIOURS, LAWS
from formationlab.paper import FORMATIONS as SHAPES

__all__ = ["CLAIMS", "CONDITIONS", "Claim", "Finding", "Reproduction", "reproduce"]

#: Conditions the paper's Results section blames, as scenario overrides. The values sit inside
#: the default coupled gains' closed-form bounds (T* ≈ 0.5 s, τ* ≈ 0.36 s for N = 5) but close
#: enough to them to show their effect.
CONDITIONS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "slow_sampling": {"integration.control_period": 0.25},
    "latency": {"comms.latency_own": 0.2, "comms.latency_neighbour": 0.2},
    "sequential": {"comms.order": "sequential"},
    "sequential+slow_sampling": {"comms.order": "sequential", "integration.control_period": 0.25},
    "high_kf": {"law.kf": 2.0},
    "latency+high_kf": {"comms.latency_own": 0.2, "comms.latency_neighbour": 0.2, "law.kf": 2.0},
    "large_error": {"initial.offset": [-4.0, 3.0]},
}


@dataclass
class Run:
    """One simulated case and its team metrics (and per-robot metrics)."""

    law: str
    shape: str
    behaviour: str
    condition: str
    team: dict[str, Any]
    robots: list[dict[str, Any]]
    late: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        return {
            "law": self.law,
            "formation": self.shape,
            "behaviour": self.behaviour,
            "condition": self.condition,
            **self.team,
            **{k: v for k, v in self.late.items() if not isinstance(v, list)},
        }


@dataclass
class Finding:
    """What we measured for one claim: a verdict and the numbers behind it."""

    verdict: str  # "agrees", "partly", "disagrees"
    measured: str
    when: str = ""


@dataclass(frozen=True)
class Claim:
    """A sentence of the paper and the measurement that tests it."""

    id: str
    text: str
    where: str
    check: Callable[[Runs], Finding] = field(repr=False)


class Runs:
    """Index of the runs by (law, shape, behaviour, condition)."""

    def __init__(self, runs: list[Run]):
        self.runs = runs
        self._by = {(r.law, r.shape, r.behaviour, r.condition): r for r in runs}

    def get(self, law: str, shape: str, behaviour: str, condition: str = "ideal") -> Run:
        return self._by[(law, shape, behaviour, condition)]

    def team(self, law, shape, behaviour, condition="ideal", key="max_error_m") -> float:
        run = self.get(law, shape, behaviour, condition)
        value = run.late[key] if key in run.late else run.team[key]
        return math.nan if value is None else float(value)

    def conditions(self) -> list[str]:
        return list(dict.fromkeys(r.condition for r in self.runs))


#: Measures that ignore the start-up transient (the seeded initial perturbation): from this time.
LATE_FROM_S = 10.0


def late_measures(res) -> dict[str, Any]:
    """Errors and swing after the start-up transient, where the behaviour itself shows.

    ``swing_rad`` is the largest angle between a robot's heading and the direction its slot
    moves (while the slot moves faster than 5 cm/s): a robot that weaves around its path.
    """
    import numpy as np

    from formationlab.metrics import formation_error, shape_error, wrap_angle

    late = res.t >= LATE_FROM_S
    if not late.any():
        return {"late_max_error_m": None, "late_max_shape_error_m": None, "swing_rad": None,
                "robot_late_error_m": []}  # fmt: skip
    log = res.log[late]
    from formationlab.layout import LOG_COLUMNS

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


def _fmt(x: float, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "∞" if x == math.inf else "n/a"
    return f"{x:.3g}{unit}"


def _diverged(run: Run) -> bool:
    return bool(run.team["diverged"])


def _cut_short(run: Run) -> bool:
    """The error left the 1 m band before the reference finished its path."""
    sd, length = run.team["stable_distance_m"], run.team["path_length_m"]
    return sd is not None and bool(length) and sd < 0.9 * length


def _failed(run: Run, tol: float = 0.05) -> bool:
    final = run.team["final_error_m"]
    return _diverged(run) or final is None or final > tol


def _by_condition(seen_under: list[str], measured: str) -> Finding:
    """The verdict of a claim whose effect shows under the conditions ``seen_under``:
    agrees if it shows ideally, partly if only under some blamed condition."""
    if "ideal" in seen_under:
        return Finding("agrees", measured)
    if seen_under:
        return Finding("partly", measured, "only under " + ", ".join(seen_under))
    return Finding("disagrees", measured)


# --- the claims --------------------------------------------------------------------------------


def _c1(r: Runs) -> Finding:
    per_cond = {
        c: [b for b in BEHAVIOURS if _failed(r.get("coupled", "line", b, c))]
        for c in r.conditions()
    }
    ok = [c for c, bad in per_cond.items() if not bad]
    bad = {c: v for c, v in per_cond.items() if v}
    measured = "all four line behaviours end within 5 cm under: " + ", ".join(ok)
    if bad:
        measured += "; not under " + ", ".join(f"{c} ({', '.join(v)})" for c, v in bad.items())
    return Finding("agrees" if not per_cond["ideal"] else "disagrees", measured)


def _c2(r: Runs) -> Finding:
    parts = []
    short = []
    for c in r.conditions():
        run = r.get("coupled", "line", "turn_right", c)
        sd, length = run.team["stable_distance_m"], run.team["path_length_m"]
        parts.append(f"{c}: {_fmt(sd, ' m')} of {_fmt(length, ' m')}")
        if _cut_short(run):
            short.append(c)
    return _by_condition(short, "stable distance of the line turning right — " + "; ".join(parts))


def _c3(r: Runs) -> Finding:
    rows = []
    worse = []
    for c in r.conditions():
        d = r.team("coupled", "diamond", "turn_right", c, "swing_rad")
        line = r.team("coupled", "line", "turn_right", c, "swing_rad")
        rows.append(f"{c}: diamond {_fmt(d, ' rad')} vs line {_fmt(line, ' rad')}")
        if d > 1.2 * line:
            worse.append(c)
    return _by_condition(worse, "swing (heading vs slot course) turning right — " + "; ".join(rows))


def _c4(r: Runs) -> Finding:
    rows = []
    slower = []
    for c in r.conditions():
        b = r.team("coupled", "line", "backward", c, "settling_time_s")
        f = r.team("coupled", "line", "forward", c, "settling_time_s")
        rows.append(f"{c}: backward {_fmt(b, ' s')} vs forward {_fmt(f, ' s')}")
        if (math.isnan(b) and not math.isnan(f)) or b > 1.2 * f:
            slower.append(c)
    return _by_condition(slower, "settling time of the line — " + "; ".join(rows))


def _mean_over(r: Runs, law: str, key: str, condition: str = "ideal") -> float:
    values = [r.team(law, s, b, condition, key) for s in SHAPES for b in BEHAVIOURS]
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _c5(r: Runs) -> Finding:
    means = {law: _mean_over(r, law, "settling_time_s") for law in LAWS}
    text = ", ".join(f"{law} {_fmt(v, ' s')}" for law, v in means.items())
    fastest = min(means, key=lambda k: means[k] if math.isfinite(means[k]) else math.inf)
    verdict = "agrees" if fastest == "passivity" else "disagrees"
    return Finding(verdict, f"mean settling time over the 16 behaviours: {text}")


def _c6(r: Runs) -> Finding:
    rows = []
    short = []
    for c in r.conditions():
        runs = [r.get("passivity", s, b, c) for s in SHAPES for b in BEHAVIOURS]
        bad = [x for x in runs if _cut_short(x)]
        div = sum(_diverged(x) for x in runs)
        rows.append(f"{c}: {len(bad)}/16 cut short, {div}/16 diverged")
        if bad:
            short.append(c)
    return _by_condition(short, "passivity law — " + "; ".join(rows))


def _c7(r: Runs) -> Finding:
    rows = []
    increase = {}
    for c in ("slow_sampling", "sequential+slow_sampling", "ideal", "sequential"):
        errs = r.get("passivity", "column", "forward", c).late["robot_late_error_m"]
        rows.append(f"{c}: " + ", ".join(_fmt(e, " m") for e in errs))
    for base, seq in (("ideal", "sequential"), ("slow_sampling", "sequential+slow_sampling")):
        a = r.get("passivity", "column", "forward", base).late["robot_late_error_m"]
        b = r.get("passivity", "column", "forward", seq).late["robot_late_error_m"]
        increase[seq] = [y - x for x, y in zip(a, b, strict=True)]
    last_worst = {k: max(range(len(v)), key=v.__getitem__) == len(v) - 1 and v[-1] > 0
                  for k, v in increase.items()}  # fmt: skip
    verdict = ("agrees" if last_worst["sequential"] else
               "partly" if last_worst["sequential+slow_sampling"] else "disagrees")  # fmt: skip
    when = "with a 0.25 s control period" if verdict == "partly" else ""
    return Finding(
        verdict,
        "passivity, column forward, each robot's max error after 10 s — " + "; ".join(rows),
        when,
    )


def _c8(r: Runs) -> Finding:
    rows = []
    for law in LAWS:
        base = r.team(law, "line", "turn_right", "latency", "late_max_shape_error_m")
        high = r.team(law, "line", "turn_right", "latency+high_kf", "late_max_shape_error_m")
        d_base = _diverged(r.get(law, "line", "turn_right", "latency"))
        d_high = _diverged(r.get(law, "line", "turn_right", "latency+high_kf"))
        rows.append(f"{law}: kf default {_fmt(base, ' m')}{' (diverged)' * d_base}, "
                    f"kf = 2 {_fmt(high, ' m')}{' (diverged)' * d_high}")  # fmt: skip
    key = "late_max_shape_error_m"
    worse = [
        law
        for law in LAWS
        if _diverged(r.get(law, "line", "turn_right", "latency+high_kf"))
        or r.team(law, "line", "turn_right", "latency+high_kf", key)
        > 1.2 * r.team(law, "line", "turn_right", "latency", key)
    ]
    verdict = "agrees" if len(worse) == len(LAWS) else ("partly" if worse else "disagrees")
    return Finding(verdict, "with 0.2 s latency, line turning right, max shape error after 10 s — "
                   + "; ".join(rows), "with latency" if worse else "")  # fmt: skip


def _c9(r: Runs) -> Finding:
    means = {
        law: max(r.team(law, s, b, "ideal", "swing_rad")
                 for s in SHAPES for b in BEHAVIOURS if b != "backward")
        for law in LAWS
    }  # fmt: skip
    text = ", ".join(f"{law} {_fmt(v, ' rad')}" for law, v in means.items())
    best = min(means, key=means.get)
    verdict = "agrees" if best == "saturated" else "partly"
    return Finding(verdict, f"largest swing (heading vs slot course) outside backward: {text}")


def _c10(r: Runs) -> Finding:
    rows = []
    agree = 0
    for law in LAWS:
        back = r.team(law, "line", "backward", "ideal", "heading_swing_rad")
        others = max(r.team(law, "line", b, "ideal", "heading_swing_rad")
                     for b in BEHAVIOURS if b != "backward")  # fmt: skip
        rows.append(f"{law}: backward {_fmt(back, ' rad')} vs others ≤ {_fmt(others, ' rad')}")
        agree += back > 2 * others
    verdict = "agrees" if agree == len(LAWS) else ("partly" if agree else "disagrees")
    return Finding(
        verdict,
        "line formation heading swing — " + "; ".join(rows),
        "the hand point leads the axle, so moving backwards the robots turn around",
    )


def _c11(r: Runs) -> Finding:
    rows = []
    slowest = {}
    for c in ("ideal", "large_error"):
        means = {law: _mean_over(r, law, "settling_time_s", c) for law in LAWS}
        rows.append(f"{c}: " + ", ".join(f"{law} {_fmt(v, ' s')}" for law, v in means.items()))
        slowest[c] = max(means, key=lambda k: means[k] if math.isfinite(means[k]) else math.inf)
    verdict = ("agrees" if slowest["ideal"] == "saturated" else
               "partly" if slowest["large_error"] == "saturated" else "disagrees")  # fmt: skip
    when = "with a large initial error (tanh saturates)" if verdict == "partly" else ""
    return Finding(verdict, "mean settling time — " + "; ".join(rows), when)


def _c12(r: Runs) -> Finding:
    rows = []
    ok = 0
    for case in ("door_crossing", "obstacle_avoidance"):
        run = r.get("saturated", case, case, "ideal")
        t = run.team
        good = (not t["diverged"] and t["collisions"] == 0 and t.get("world_collisions", 0) == 0
                and (t["final_error_m"] or 1.0) < 0.1)  # fmt: skip
        ok += good
        rows.append(f"{case}: final error {_fmt(t['final_error_m'], ' m')}, min clearance "
                    f"{_fmt(t['min_clearance_m'], ' m')}, collisions {t['collisions']}"
                    f"+{t.get('world_collisions', 0)}")  # fmt: skip
    return Finding("agrees" if ok == 2 else "disagrees", "saturated law — " + "; ".join(rows))


CLAIMS: tuple[Claim, ...] = (
    Claim("C1", "The control law of Eq. (3) can finish all the behaviors of line formation.",
          "§V ¶1", _c1),
    Claim("C2", "During turn right behavior [Eq. 3, line], the performance becomes bad, only "
          "stable movement 10m.", "§V ¶1", _c2),
    Claim("C3", "The control law for diamond formation also has bad performance, and gets "
          "large swinging.", "§V ¶1", _c3),
    Claim("C4", "The backward behavior of line formation has slow convergence.", "§V ¶1", _c4),
    Claim("C5", "The control law of Eq. (4) has quite fast convergent speed.", "§V ¶2", _c5),
    Claim("C6", "Eq. (4) makes the robots stable only over a short distance; enlarging the "
          "movement distance results in oscillation, slow convergence and divergence.",
          "§V ¶2", _c6),
    Claim("C7", "[Eq. 4] The final robot in the team becomes unstable because of calculation "
          "order.", "§V ¶2", _c7),
    Claim("C8", "The unstable phenomenon results from maintaining formation, the term K_f; "
          "K_f is reduced for formation stability.", "§V ¶3", _c8),
    Claim("C9", "Eq. (5) does not have large swinging in all formation behaviors.", "§V ¶4",
          _c9),
    Claim("C10", "The robots only have large orientation movement in the backward behavior of "
          "line formation.", "§V ¶4", _c10),
    Claim("C11", "Eq. (5) is the best way of formation control, but its convergent speed is "
          "the slowest.", "§V ¶5", _c11),
    Claim("C12", "The control algorithm [Eq. 5] finishes the behaviors of crossing over a door "
          "and avoiding the obstacle very well.", "§V ¶4, Figs. 11–12", _c12),
)  # fmt: skip


@dataclass
class Reproduction:
    """All runs and the findings per claim."""

    runs: Runs
    findings: list[tuple[Claim, Finding]]

    def results_csv(self) -> str:
        rows = [r.row() for r in self.runs.runs]
        keys = list(dict.fromkeys(k for row in rows for k in row))
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in keys})
        return buf.getvalue()

    def claims_csv(self) -> str:
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["id", "where", "claim", "verdict", "measured", "when"])
        for claim, f in self.findings:
            writer.writerow([claim.id, claim.where, claim.text, f.verdict, f.measured, f.when])
        return buf.getvalue()

    def report_html(self) -> str:
        esc = html.escape
        colour = {"agrees": "#1b7f3b", "partly": "#b7791f", "disagrees": "#c53030"}
        rows = "\n".join(
            f"<tr><td>{c.id}</td><td>{esc(c.where)}</td><td>{esc(c.text)}</td>"
            f"<td style='color:{colour.get(f.verdict, '#000')};font-weight:bold'>"
            f"{esc(f.verdict)}</td><td>{esc(f.measured)}</td><td>{esc(f.when)}</td></tr>"
            for c, f in self.findings
        )
        conditions = "".join(
            f"<li><b>{esc(k)}</b>: {esc(str(v) if v else 'default settings')}</li>"
            for k, v in CONDITIONS.items()
        )
        return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>formationlab — reproducing the paper</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto;line-height:1.4}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;vertical-align:top}}
th{{background:#f2f2f2}}</style></head><body>
<h1>Reproducing Tu &amp; Chang Chien, Section V</h1>
<p>{len(self.runs.runs)} runs: laws × formations × behaviours under each condition, plus the
door crossing and the obstacle avoidance. Each claim of the paper is set next to what we
measured. <i>agrees</i>: the effect appears with the default, ideal settings;
<i>partly</i>: it appears only under the conditions listed; <i>disagrees</i>: we do not see it.
</p>
<h2>Conditions</h2><ul>{conditions}</ul>
<h2>Claims</h2>
<table><tr><th>id</th><th>where</th><th>paper</th><th>verdict</th><th>measured</th>
<th>when</th></tr>
{rows}
</table>
<p>Every run's metrics are in <code>results.csv</code>.</p>
</body></html>
"""

    def save(self, directory: str | Path) -> Path:
        """Write ``results.csv``, ``claims.csv`` and ``report.html`` into ``directory`` as one
        :class:`~formationlab.rundir.RunDir` transaction; return the (absolute) directory."""
        from formationlab.rundir import RunDir

        with RunDir(directory) as out:
            self.write_files(out.path)
        return out.target

    def write_files(self, directory: str | Path) -> None:
        """Write the files into an existing folder as they are (no transaction)."""
        directory = Path(directory)
        (directory / "results.csv").write_text(self.results_csv(), encoding="utf-8")
        (directory / "claims.csv").write_text(self.claims_csv(), encoding="utf-8")
        (directory / "report.html").write_text(self.report_html(), encoding="utf-8")


def _cases(conditions: dict[str, dict[str, Any]], duration_scale: float):
    from formationlab import paper
    from formationlab.simulation import to_scenario

    for condition, overrides in conditions.items():
        for law in LAWS:
            for shape in SHAPES:
                for behaviour in BEHAVIOURS:
                    sc = to_scenario(paper.behaviour(shape, behaviour, law=law))
                    over = dict(overrides)
                    if duration_scale != 1.0:
                        over["integration.duration"] = sc.integration.duration * duration_scale
                    yield (law, shape, behaviour, condition), sc.with_overrides(over)
    for law in LAWS:
        for name in ("door_crossing", "obstacle_avoidance"):
            sc = to_scenario(getattr(paper, name)(law=law))
            yield (law, name, name, "ideal"), sc


def reproduce(
    conditions: dict[str, dict[str, Any]] | None = None,
    duration_scale: float = 1.0,
    progress: Callable[[str], None] | None = None,
) -> Reproduction:
    """Run the matrix and check every claim in :data:`CLAIMS`."""
    from formationlab.simulation import simulate_batch

    conditions = CONDITIONS if conditions is None else conditions
    if "ideal" not in conditions:
        raise ConfigError("conditions", list(conditions), "a set including 'ideal'")
    keys, scenarios = zip(*_cases(conditions, duration_scale), strict=True)
    if progress:
        progress(f"running {len(scenarios)} simulations")
    batch = simulate_batch(list(scenarios))
    runs = []
    for key, res in zip(keys, batch, strict=True):
        m = res.metrics()
        runs.append(Run(*key, team=m["team"], robots=m["robots"], late=late_measures(res)))
    index = Runs(runs)
    findings = [(claim, claim.check(index)) for claim in CLAIMS]
    return Reproduction(index, findings)

"""Self-contained HTML reports of a run and of a comparison, and the figure files they embed.

``report.html`` has no external resource: figures are base64 data URIs, the style sheet is
inline, there is no script. It holds no date either, so the same result gives the same bytes
(with the same matplotlib and Pillow).

Examples
--------
>>> format_value(7.959329195804984e-10), format_value(None), format_value(True), format_value(3)
('7.959e-10', '—', 'yes', '3')
"""

from __future__ import annotations

import base64
import html
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from matplotlib.figure import Figure

from formationlab.result import SimulationResult
from formationlab.rundir import atomic_path
from formationlab.viz._common import (
    check_results,
    law_name,
    result_metrics,
    scenario_name,
    settle_band,
)
from formationlab.viz.plots import (
    plot_compare,
    plot_compare_trajectories,
    plot_errors,
    plot_heading_speed,
    plot_inputs,
    plot_trajectories,
)

__all__ = [
    "COMPARE_FIGURE_FILES",
    "FIGURE_FILES",
    "REPORT_FILE",
    "format_value",
    "save_compare_figures",
    "save_figures",
    "write_compare_report",
    "write_report",
]

REPORT_FILE = "report.html"

#: Figure name → file written by :func:`save_figures` (part of the public file interface).
FIGURE_FILES: dict[str, str] = {
    "trajectories": "trajectories.png",
    "errors": "errors.png",
    "heading_speed": "heading_speed.png",
    "inputs": "inputs.png",
}
#: Figure name → file written by :func:`save_compare_figures`.
COMPARE_FIGURE_FILES: dict[str, str] = {
    "compare_errors": "compare_errors.png",
    "compare_trajectories": "compare_trajectories.png",
}

_DPI = 100
_MAX_ROBOT_ROWS = 100
_MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".svg": "image/svg+xml", ".mp4": "video/mp4", ".webm": "video/webm"}  # fmt: skip

_CAPTIONS = {
    "trajectories": "Plan view. Solid lines: robot centres; dashed: hand points. Hollow discs "
    "with a heading tick: start; filled: end. White diamonds joined by the topology's edges: "
    "the desired formation (hand-point slots) at the start, when each switch fired, and at "
    "the end.",
    "errors": "Top: formation error e(t) = sqrt(mean‖h̃ᵢ‖²) and shape error over the "
    "topology's edges, with the settling band and time. Bottom: each robot's ‖h̃ᵢ‖. "
    "Dash-dot lines: formation switches S1, S2, ….",
    "heading_speed": "Heading relative to the formation frame, wrap(θᵢ − ψ), and forward "
    "speed vᵢ with the frame's speed along ψ.",
    "inputs": "Force Fᵢ and torque τᵢ, each held from its control tick to the next.",
    "compare_errors": "Formation error of each run (dots: settling times).",
    "compare_trajectories": "Robot paths of each run, one colour per run; grey: desired "
    "hand-point paths of the first run.",
    "animation": "Animation: robots to scale with heading ticks, trails, desired slots joined "
    "by the topology's edges.",
}

# Units and meanings of the metrics of formationlab.metrics (keys not listed show bare).
_METRIC_INFO: dict[str, tuple[str, str]] = {
    "final_error_m": ("m", "e(t) at the last sample"),
    "max_error_m": ("m", "largest e(t)"),
    "rms_error_m": ("m", "RMS of e(t) over the samples"),
    "settling_time_s": ("s", "last time e(t) entered the settling band"),
    "stable_distance_m": ("m", "path travelled before e(t) first exceeded the threshold"),
    "path_length_m": ("m", "distance travelled by the formation reference"),
    "diverged": ("", "NaN/inf in the log or stopped by the engine"),
    "diverged_at_s": ("s", "when the run diverged"),
    "final_shape_error_m": ("m", "shape error at the last sample"),
    "max_shape_error_m": ("m", "largest shape error"),
    "heading_swing_rad": ("rad", "max |wrap(θᵢ − ψ)| after settling"),
    "turn_accel_integral_rad_per_s": ("rad/s", "∫|ω̇| dt, mean over robots"),
    "control_effort": ("N²·s", "∫(F² + τ²) dt, summed over robots"),
    "peak_force_N": ("N", "largest |Fᵢ|"),
    "peak_torque_Nm": ("N·m", "largest |τᵢ|"),
    "min_separation_m": ("m", "closest approach of two robot discs (gap)"),
    "collisions": ("", "robot–robot contact events"),
    "min_clearance_m": ("m", "closest approach of a robot disc to the world"),
    "world_collisions": ("", "robot–world contact events"),
    "n_robots": ("", "team size"),
    "duration_s": ("s", "logged time span"),
}

_ROBOT_COLUMNS = {
    "robot": "robot",
    "final_error_m": "final error [m]",
    "max_error_m": "max error [m]",
    "rms_error_m": "RMS error [m]",
    "settling_time_s": "settling time [s]",
    "heading_swing_rad": "heading swing [rad]",
    "peak_force_N": "peak |F| [N]",
    "peak_torque_Nm": "peak |τ| [N·m]",
    "control_effort": "effort ∫(F²+τ²)dt",
}

_CSS = """
:root { --fg: #1d1d1f; --muted: #5f6368; --line: #dadce0; --bg-alt: #f6f8fa;
        --ok: #1a7f37; --bad: #b3261e; }
* { box-sizing: border-box; }
body { font: 15px/1.45 -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
       color: var(--fg); margin: 0 auto; max-width: 1100px; padding: 24px 28px 48px; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 19px; margin: 32px 0 10px; padding-bottom: 4px;
     border-bottom: 1px solid var(--line); }
p { margin: 6px 0; }
.desc { color: var(--muted); font-size: 16px; }
.facts { display: flex; flex-wrap: wrap; gap: 6px 18px; margin: 12px 0; padding: 0;
         list-style: none; font-size: 14px; }
.facts li b { font-weight: 600; }
.status { display: inline-block; padding: 4px 10px; border-radius: 4px; font-weight: 600;
          font-size: 14px; }
.status.ok { background: #e6f4ea; color: var(--ok); }
.status.bad { background: #fce8e6; color: var(--bad); }
figure { margin: 18px 0; }
figure img, figure video { max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13px; margin-top: 4px; }
table { border-collapse: collapse; font-size: 13.5px; margin: 8px 0; }
th, td { padding: 4px 10px; border-bottom: 1px solid var(--line); text-align: left;
         vertical-align: top; }
th { background: var(--bg-alt); font-weight: 600; }
th.num { text-align: right; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.key { font-family: ui-monospace, "SF Mono", Menlo, Consolas, monospace; font-size: 12.5px; }
td.muted { color: var(--muted); }
tr.bad td { color: var(--bad); }
.scroll { overflow-x: auto; }
pre { background: var(--bg-alt); border: 1px solid var(--line); padding: 10px 12px;
      font-size: 12.5px; line-height: 1.35; overflow-x: auto; }
details summary { cursor: pointer; color: var(--muted); margin: 4px 0; }
footer { margin-top: 40px; color: var(--muted); font-size: 12px; }
"""


# --------------------------------------------------------------------------- formatting


def format_value(value: Any) -> str:
    """Text of a metric value in the reports: 4 significant digits, ``—`` for undefined.

    ``None`` → ``—``, booleans → ``yes``/``no``, integers as they are, floats ``.4g``
    (``NaN`` and ``∞`` spelled out).

    Examples
    --------
    >>> [format_value(v) for v in (None, True, 3, 0.123456, float("nan"), float("inf"))]
    ['—', 'yes', '3', '0.1235', 'NaN', '∞']
    """
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{value:.4g}"
    return str(value)


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _th_class(numeric: bool) -> str:
    return ' class="num"' if numeric else ""


def _num(value: Any) -> str:
    cls = ' class="num"' if _is_number(value) else ""
    return f"<td{cls}>{_e(format_value(value))}</td>"


def _gains(law: Mapping[str, Any]) -> str:
    parts = []
    for key, value in law.items():
        if key in ("name", "feedforward"):
            continue
        parts.append(f"{key} = {_compact(value)}")
    return ", ".join(parts)


def _compact(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_compact(v) for v in value) + "]"
    return str(value)


def _data_uri(path: Path) -> str:
    mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figure_html(name: str, path: Path) -> str:
    """A ``<figure>`` embedding ``path``: ``<img>`` for images, ``<video>`` for .mp4/.webm."""
    caption = _CAPTIONS.get(name, "")
    cap = f"<figcaption>{_e(caption)}</figcaption>" if caption else ""
    uri = _data_uri(path)
    if _MIME.get(path.suffix.lower(), "").startswith("video/"):
        media = f'<video controls loop muted playsinline src="{uri}" title="{_e(name)}"></video>'
    else:
        media = f'<img src="{uri}" alt="{_e(name)}">'
    return f'<figure id="fig-{_e(name)}">{media}{cap}</figure>'


def _page(title: str, body: str) -> str:
    from formationlab import __version__

    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n{body}\n"
        f"<footer>Generated by formationlab {_e(__version__)}. Self-contained: figures are "
        "embedded, no external resources.</footer>\n</body>\n</html>\n"
    )


# --------------------------------------------------------------------------- figures


def _save(fig: Figure, path: Path) -> Path:
    # written beside and renamed: a killed run leaves no half-written PNG
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=_DPI, metadata={"Software": None})
    return path


def _write_text(path: Path, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def save_figures(result: SimulationResult, directory: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``trajectories.png``, ``errors.png``, ``heading_speed.png``, ``inputs.png``.

    Parameters
    ----------
    result : SimulationResult
    directory : path-like
        Created if needed.

    Returns
    -------
    dict
        Figure name (the keys of :data:`FIGURE_FILES`) → path written, in that order.

    Examples
    --------
    >>> import tempfile
    >>> import formationlab as fl
    >>> tmp = tempfile.TemporaryDirectory()
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> files = save_figures(res, tmp.name)
    >>> list(files) == list(FIGURE_FILES), files["errors"].name, files["errors"].is_file()
    (True, 'errors.png', True)
    >>> tmp.cleanup()
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    makers = {
        "trajectories": plot_trajectories,
        "errors": plot_errors,
        "heading_speed": plot_heading_speed,
        "inputs": plot_inputs,
    }
    return {name: _save(make(result), out / FIGURE_FILES[name]) for name, make in makers.items()}


def save_compare_figures(
    results: Sequence[SimulationResult],
    labels: Sequence[str] | None,
    directory: str | os.PathLike[str],
) -> dict[str, Path]:
    """Write ``compare_errors.png`` and ``compare_trajectories.png``; return name → path.

    Examples
    --------
    >>> import tempfile
    >>> import formationlab as fl
    >>> tmp = tempfile.TemporaryDirectory()
    >>> runs = [fl.simulate("line-forward", integration__duration=1.0, law__kf=kf)
    ...         for kf in (0.5, 2.0)]
    >>> sorted(save_compare_figures(runs, ["kf = 0.5", "kf = 2"], tmp.name))
    ['compare_errors', 'compare_trajectories']
    >>> tmp.cleanup()
    """
    labels = check_results(results, labels)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "compare_errors": _save(plot_compare(results, labels), out / "compare_errors.png"),
        "compare_trajectories": _save(
            plot_compare_trajectories(results, labels), out / "compare_trajectories.png"
        ),
    }


# --------------------------------------------------------------------------- run report


def _status(team: Mapping[str, Any]) -> tuple[bool, str]:
    problems = []
    if team.get("diverged"):
        at = team.get("diverged_at_s")
        problems.append("diverged" + (f" at {format_value(at)} s" if at is not None else ""))
    if team.get("collisions"):
        problems.append(f"{team['collisions']} robot–robot collision(s)")
    if team.get("world_collisions"):
        problems.append(f"{team['world_collisions']} robot–world collision(s)")
    if problems:
        return False, "; ".join(problems)
    ts = team.get("settling_time_s")
    settled = (
        f"settled in {format_value(ts)} s" if ts is not None else "did not settle within the band"
    )
    return True, f"{settled}; no collisions"


def _duration(result: SimulationResult, integ: Mapping[str, Any]) -> str:
    planned = integ.get("duration")
    if planned is not None and abs(float(planned) - result.duration) > 1e-9:
        return f"{result.duration:g} s logged of {float(planned):g} s planned"
    return f"{result.duration:g} s"


def _header(result: SimulationResult, team: Mapping[str, Any]) -> str:
    sc = result.scenario
    law = sc.get("law") if isinstance(sc.get("law"), dict) else {}
    formation = sc.get("formation") if isinstance(sc.get("formation"), dict) else {}
    integ = sc.get("integration") or {}
    comms = sc.get("comms") or {}
    topology = sc.get("topology")
    facts = [
        ("law", f"{law_name(result)} ({_gains(law)})" if law else ""),
        ("feed-forward", ("on" if law.get("feedforward", True) else "off") if law else ""),
        ("robots", str(result.n_robots)),
        ("formation", " ".join(
            str(p) for p in (formation.get("shape"),
                             f"spacing {formation['spacing']:g} m" if "spacing" in formation
                             else None) if p)),
        ("topology", topology if isinstance(topology, str) else "explicit" if topology else ""),
        ("duration", _duration(result, integ)),
    ]  # fmt: skip
    if integ:
        facts.append(
            ("sampling", f"dt {integ.get('dt', 0) * 1e3:g} ms, control period "
                         f"{integ.get('control_period', 0) * 1e3:g} ms")
        )  # fmt: skip
    if comms:
        own = comms.get("latency_own", 0) or 0
        facts.append(("comms", f"{comms.get('order', 'synchronous')}, neighbour latency "
                               f"{comms.get('latency_neighbour', 0):g} s"
                               + (f", own latency {own:g} s" if own else "")
                               + f", loss {comms.get('loss', 0):g}"))  # fmt: skip
    limits = sc.get("limits") if isinstance(sc.get("limits"), dict) else {}
    bounds = [
        f"|F| ≤ {limits['force']:g} N" if limits.get("force") is not None else "",
        f"|τ| ≤ {limits['torque']:g} N·m" if limits.get("torque") is not None else "",
    ]
    facts.append(("actuator limits", ", ".join(b for b in bounds if b)))
    noise = sc.get("noise") if isinstance(sc.get("noise"), dict) else {}
    facts.append(("sensor noise", ", ".join(f"{k} {v:g}" for k, v in noise.items()
                                            if isinstance(v, int | float) and v)))  # fmt: skip
    if "seed" in sc:
        facts.append(("seed", str(sc["seed"])))
    ok, status = _status(team)
    items = "".join(f"<li><b>{_e(k)}</b>: {_e(v)}</li>" for k, v in facts if v)
    desc = sc.get("description") or ""
    return (
        f"<header>\n<h1>{_e(scenario_name(result))}</h1>\n"
        + (f'<p class="desc">{_e(desc)}</p>\n' if desc else "")
        + f'<ul class="facts">{items}</ul>\n'
        f'<p><span class="status {"ok" if ok else "bad"}" id="status">{_e(status)}</span></p>\n'
        "</header>"
    )


def _team_table(team: Mapping[str, Any]) -> str:
    rows = []
    for key, value in team.items():
        unit, meaning = _METRIC_INFO.get(key, ("", ""))
        bad = (key in ("collisions", "world_collisions") and value) or (key == "diverged" and value)
        cls = ' class="bad"' if bad else ""
        rows.append(
            f'<tr{cls}><td class="key">{_e(key)}</td>{_num(value)}'
            f'<td>{_e(unit)}</td><td class="muted">{_e(meaning)}</td></tr>'
        )
    return (
        '<table class="metrics" id="team-metrics">\n<thead><tr><th>metric</th>'
        '<th class="num">value</th><th>unit</th><th>meaning</th></tr></thead>\n<tbody>\n'
        + "\n".join(rows)
        + "\n</tbody>\n</table>"
    )  # fmt: skip


def _robot_table(robots: Sequence[Mapping[str, Any]]) -> str:
    keys = [k for k in _ROBOT_COLUMNS if robots and k in robots[0]]
    keys += [k for k in (robots[0] if robots else {}) if k not in keys]
    numeric = {k for k in keys if robots and _is_number(robots[0].get(k))} | {"robot"}
    head = "".join(
        f"<th{_th_class(k in numeric)}>{_e(_ROBOT_COLUMNS.get(k, k))}</th>" for k in keys
    )
    body = []
    for row in robots[:_MAX_ROBOT_ROWS]:
        body.append("<tr>" + "".join(_num(row.get(k)) for k in keys) + "</tr>")
    note = ""
    if len(robots) > _MAX_ROBOT_ROWS:
        note = (f"<p class=\"desc\">First {_MAX_ROBOT_ROWS} of {len(robots)} robots "
                "(all of them are in metrics.json).</p>")  # fmt: skip
    return (
        f'<div class="scroll"><table class="metrics" id="robot-metrics">\n<thead><tr>{head}'
        "</tr></thead>\n<tbody>\n" + "\n".join(body) + f"\n</tbody>\n</table></div>{note}"
    )


def _trigger_text(trigger: Mapping[str, Any]) -> str:
    kind = trigger.get("kind", "time")
    if kind == "time":
        return f"at t = {format_value(trigger.get('at'))} s"
    robots = trigger.get("robots") or [1]
    who = ("robot " if len(robots) == 1 else "robots ") + ", ".join(str(r) for r in robots)
    feature = trigger.get("feature")
    dist = format_value(float(trigger.get("distance", 0.0)))
    if kind == "near":
        return f"{who} within {dist} m of {feature}"
    if kind == "past":
        return f"{who} {dist} m past {feature}"
    return f"{kind}: {who}, {feature}, {dist} m"


def _plan(result: SimulationResult) -> list[dict[str, Any]]:
    if result.world and isinstance(result.world.get("plan"), list):
        return list(result.world["plan"])
    plan = result.scenario.get("plan") or []
    fired = result.switch_times + [None] * (len(plan) - len(result.switch_times))
    return [{**sw, "fired_at_s": fired[k]} for k, sw in enumerate(plan)]


def _plan_table(result: SimulationResult) -> str:
    plan = _plan(result)
    if not plan:
        return '<p class="desc" id="plan">No formation plan: the formation is held throughout.</p>'
    rows = []
    for k, sw in enumerate(plan):
        target = sw.get("formation") or {}
        shape = ", ".join(f"{key}: {_compact(v)}" for key, v in target.items()) or "(unchanged)"
        fired = sw.get("fired_at_s")
        cls = "" if fired is not None else ' class="bad"'
        when = f"{format_value(fired)} s" if fired is not None else "never"
        trigger = _trigger_text(sw.get("trigger") or {})
        rows.append(
            f'<tr{cls}><td class="num">S{k + 1}</td><td>{_e(trigger)}</td><td>{_e(shape)}</td>'
            f'{_num(sw.get("transition"))}<td class="num">{_e(when)}</td></tr>'
        )
    return (
        '<table class="metrics" id="plan">\n<thead><tr><th>switch</th><th>trigger</th>'
        "<th>target formation</th><th>transition [s]</th><th>fired at</th></tr></thead>\n"
        "<tbody>\n" + "\n".join(rows) + "\n</tbody>\n</table>"
    )


def _yaml_block(data: Any, element_id: str) -> str:
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    open_attr = " open" if text.count("\n") <= 400 else ""
    return (
        f"<details{open_attr}><summary>{text.count(chr(10))} lines of YAML</summary>"
        f'<pre id="{element_id}">{_e(text)}</pre></details>'
    )


def _ordered_images(images: Mapping[str, Path]) -> list[tuple[str, Path]]:
    order = list(FIGURE_FILES) + list(COMPARE_FIGURE_FILES)
    known = [(k, Path(images[k])) for k in order if k in images]
    return known + [(k, Path(v)) for k, v in images.items() if k not in order]


def write_report(
    result: SimulationResult,
    directory: str | os.PathLike[str],
    images: Mapping[str, Path] | None = None,
) -> Path:
    """Write a self-contained ``report.html`` of one run into ``directory``.

    Parameters
    ----------
    result : SimulationResult
    directory : path-like
        Created if needed.
    images : dict of str to path, optional
        Figures to embed, name → file (PNG, or GIF for an animation); default: the figures of
        :func:`save_figures`, written into ``directory`` first. Known names are ordered as in
        :data:`FIGURE_FILES`, others follow in the given order.

    Returns
    -------
    pathlib.Path
        The report's path.

    Examples
    --------
    >>> import tempfile
    >>> import formationlab as fl
    >>> tmp = tempfile.TemporaryDirectory()
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> report = write_report(res, tmp.name, images={})  # no figures: the tables only
    >>> report.name, "final_error_m" in report.read_text(encoding="utf-8")
    ('report.html', True)
    >>> tmp.cleanup()
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    if images is None:
        images = save_figures(result, out)
    metrics = result_metrics(result)
    team, robots = metrics["team"], metrics["robots"]
    figures = "\n".join(_figure_html(name, path) for name, path in _ordered_images(images))
    band = settle_band(result)
    body = "\n".join([
        _header(result, team),
        '<section id="figures">', figures, "</section>",
        '<section><h2>Team metrics</h2>',
        f'<p class="desc">Settling band {band:g} m; errors are of the hand points '
        "(formationlab.metrics).</p>",
        _team_table(team), "</section>",
        "<section><h2>Per-robot metrics</h2>", _robot_table(robots), "</section>",
        "<section><h2>Formation plan</h2>", _plan_table(result), "</section>",
        "<section><h2>Resolved scenario</h2>",
        '<p class="desc">Every default filled in: running it again gives the same result.</p>',
        _yaml_block(result.scenario, "scenario-yaml"), "</section>",
    ])  # fmt: skip
    return _write_text(out / REPORT_FILE,
                       _page(f"{scenario_name(result)} — formationlab report", body))  # fmt: skip


# --------------------------------------------------------------------------- compare report


def _flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out: dict[str, Any] = {}
        for key, value in data.items():
            out.update(_flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: data}


def _differences(results: Sequence[SimulationResult]) -> dict[str, list[Any]]:
    """Dotted scenario keys whose values differ between the runs, with each run's value."""
    flat = [_flatten(r.scenario) for r in results]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    missing = object()
    diff = {}
    for key in keys:
        values = [f.get(key, missing) for f in flat]
        if any(v != values[0] for v in values[1:]):
            diff[key] = [None if v is missing else v for v in values]
    return diff


def _table(columns: Sequence[str], rows: Sequence[Sequence[Any]], element_id: str) -> str:
    numeric = [any(_is_number(r[k]) for r in rows) for k in range(len(columns))]
    head = "".join(
        f"<th{_th_class(num)}>{_e(c)}</th>" for c, num in zip(columns, numeric, strict=True)
    )
    body = "\n".join("<tr>" + "".join(_num(v) for v in row) + "</tr>" for row in rows)
    return (
        f'<div class="scroll"><table class="metrics" id="{element_id}">\n<thead><tr>{head}'
        f"</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table></div>"
    )


def write_compare_report(
    results: Sequence[SimulationResult],
    labels: Sequence[str] | None,
    rows: Sequence[Mapping[str, Any]],
    directory: str | os.PathLike[str],
) -> Path:
    """Write ``compare_errors.png``, ``compare_trajectories.png`` and ``report.html``.

    Parameters
    ----------
    results : sequence of SimulationResult
    labels : sequence of str, optional
        One per result (default ``run 1``, …).
    rows : sequence of dict
        The metrics table, one dict per result (e.g. ``{"label": ..., "final_error_m": ...}``);
        columns are the union of the keys in first-seen order, and a ``run`` column with the
        labels is put first when the rows have no ``label`` key.
    directory : path-like
        Created if needed.

    Returns
    -------
    pathlib.Path
        The report's path (``directory/report.html``).

    Examples
    --------
    >>> import tempfile
    >>> import formationlab as fl
    >>> tmp = tempfile.TemporaryDirectory()
    >>> runs = [fl.simulate("line-forward", integration__duration=1.0, law__kf=kf)
    ...         for kf in (0.5, 2.0)]
    >>> rows = [{"law.kf": 0.5, **runs[0].metrics()["team"]},
    ...         {"law.kf": 2.0, **runs[1].metrics()["team"]}]
    >>> report = write_compare_report(runs, ["kf = 0.5", "kf = 2"], rows, tmp.name)
    >>> sorted(p.name for p in Path(tmp.name).iterdir())
    ['compare_errors.png', 'compare_trajectories.png', 'report.html']
    >>> tmp.cleanup()
    """
    labels = check_results(results, labels)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    images = save_compare_figures(results, labels, out)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    table_rows = [[row.get(c) for c in columns] for row in rows]
    if "label" not in columns and len(rows) == len(labels):
        columns = ["run", *columns]
        table_rows = [[label, *r] for label, r in zip(labels, table_rows, strict=True)]
    diff = _differences(results)
    diff_html = (
        _table(["setting", *labels], [[k, *(_compact(v) for v in vs)] for k, vs in diff.items()],
               "compare-differences")
        if diff else '<p class="desc">The runs share every scenario setting.</p>'
    )  # fmt: skip
    names = sorted({scenario_name(r) for r in results})
    figures = "\n".join(_figure_html(name, path) for name, path in images.items())
    body = "\n".join([
        f"<header>\n<h1>Comparison: {_e(', '.join(names))}</h1>",
        f'<p class="desc">{len(results)} runs: {_e(", ".join(labels))}.</p>\n</header>',
        '<section id="figures">', figures, "</section>",
        "<section><h2>Metrics</h2>", _table(columns, table_rows, "compare-metrics"),
        "</section>",
        "<section><h2>What differs</h2>", diff_html, "</section>",
    ])  # fmt: skip
    return _write_text(out / REPORT_FILE,
                       _page(f"Comparison: {', '.join(names)} — formationlab", body))  # fmt: skip

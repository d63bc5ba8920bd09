"""``summary.html`` of a sweep: what the simulation found next to what the predictor said.

- One numeric grid axis: each metric against it, the median over seeds with the seeds'
  range as a band, the settings the predictor calls unstable shaded.
- Two numeric grid axes: heatmaps of the share of runs that grew (diverged, or ended with a
  larger formation error than they started with) and of the median final error, with the
  *predicted* stability boundary (where the predictor's verdict turns to "diverges") drawn
  over the *simulated* one (where half the seeds grow) — where theory and simulation
  disagree is where the two lines part.
- No axis (a Monte Carlo over seeds): the distribution of each metric over the runs.
- Always: the table of settings with their medians.

The figures are embedded; the page stands alone.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["grid_summary", "write_summary"]

#: Metrics drawn against a single axis.
CURVES = ("final_error_m", "max_error_m", "settling_time_s", "control_effort")


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def grid_summary(rows: list[dict[str, Any]], x: str, y: str) -> dict[str, np.ndarray]:
    """Per cell of the (x, y) grid: the share of seeds that grew, the median final error, and
    whether the predictor says it diverges (NaN where it said nothing).

    Examples
    --------
    Four settings of a latency × gain grid, one seed each:

    >>> rows = [{"law.kf": kf, "comms.latency_own": lat, "grew": lat > 0.3, "final_error_m": 0.01,
    ...          "predicted_verdict": "diverges" if lat > 0.3 else "converges"}
    ...         for kf in (0.5, 1.0) for lat in (0.0, 0.4)]
    >>> cells = grid_summary(rows, x="law.kf", y="comms.latency_own")
    >>> cells["x"].tolist(), cells["y"].tolist()
    ([0.5, 1.0], [0.0, 0.4])
    >>> cells["grew"].tolist(), cells["predicted_diverges"].tolist()  # rows: y, columns: x
    ([[0.0, 0.0], [1.0, 1.0]], [[0.0, 0.0], [1.0, 1.0]])
    """
    xs = sorted({r[x] for r in rows})
    ys = sorted({r[y] for r in rows})
    grew = np.full((len(ys), len(xs)), np.nan)
    final = np.full_like(grew, np.nan)
    predicted = np.full_like(grew, np.nan)
    cells: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((ys.index(r[y]), xs.index(r[x])), []).append(r)
    for (i, j), members in cells.items():
        grew[i, j] = np.mean([bool(m["grew"]) for m in members])
        errors = [m["final_error_m"] for m in members if m["final_error_m"] is not None]
        final[i, j] = np.median(errors) if errors else np.nan
        verdict = members[0].get("predicted_verdict")
        if verdict is not None:
            predicted[i, j] = 1.0 if verdict == "diverges" else 0.0
    return {"x": np.array(xs, float), "y": np.array(ys, float), "grew": grew,
            "final_error_m": final, "predicted_diverges": predicted}  # fmt: skip


def _heatmaps(rows, x: str, y: str, path: Path) -> Path:
    from matplotlib.figure import Figure

    from formationlab.viz.report import _save

    g = grid_summary(rows, x, y)
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    axes = fig.subplots(1, 2)
    panels = [
        (g["grew"], "share of seeds that grew", "magma_r", (0.0, 1.0)),
        (np.log10(np.maximum(g["final_error_m"], 1e-12)), "log₁₀ median final error [m]",
         "viridis", (None, None)),
    ]  # fmt: skip
    X, Y = np.meshgrid(g["x"], g["y"])
    for ax, (values, title, cmap, (lo, hi)) in zip(axes, panels, strict=True):
        mesh = ax.pcolormesh(X, Y, values, shading="nearest", cmap=cmap, vmin=lo, vmax=hi)
        fig.colorbar(mesh, ax=ax)
        if len(g["x"]) > 1 and len(g["y"]) > 1:
            if np.nanmin(g["grew"]) < 0.5 < np.nanmax(g["grew"]):
                ax.contour(X, Y, g["grew"], levels=[0.5], colors="white", linewidths=4)
            pred = g["predicted_diverges"]
            if np.all(np.isfinite(pred)) and pred.min() < 0.5 < pred.max():
                ax.contour(X, Y, pred, levels=[0.5], colors="cyan", linewidths=1.5,
                           linestyles="dashed")  # fmt: skip
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title)
    fig.suptitle("simulated boundary (white, half the seeds grow) · predicted (cyan, dashed)")
    return _save(fig, path)


def _curves(rows, x: str, path: Path) -> Path:
    from matplotlib.figure import Figure

    from formationlab.viz.report import _save

    xs = sorted({r[x] for r in rows})
    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    unstable = [v for v in xs if any(r[x] == v and r.get("predicted_verdict") == "diverges"
                                     for r in rows)]  # fmt: skip
    for ax, metric in zip(axes, CURVES, strict=True):
        med, lo, hi = [], [], []
        for v in xs:
            vals = [r[metric] for r in rows if r[x] == v and r[metric] is not None]
            vals = [float(t) for t in vals if np.isfinite(t)]
            med.append(np.median(vals) if vals else np.nan)
            lo.append(min(vals) if vals else np.nan)
            hi.append(max(vals) if vals else np.nan)
        ax.fill_between(xs, lo, hi, alpha=0.25, label="seeds' range")
        ax.plot(xs, med, marker="o", label="median")
        for v in unstable:
            ax.axvline(v, color="tab:red", alpha=0.3, linewidth=6)
        if metric.endswith("_m") and np.nanmin(lo) > 0:
            ax.set_yscale("log")
        ax.set_xlabel(x)
        ax.set_title(metric)
    axes[0].legend()
    fig.suptitle("median over seeds, the seeds' range shaded; red: predicted to diverge")
    return _save(fig, path)


def write_summary(directory: str | os.PathLike[str]) -> Path:
    """Write ``DIR/summary.html`` (and its figures) for the sweep in ``directory``.

    Examples
    --------
    >>> import tempfile
    >>> import formationlab as fl
    >>> from formationlab.sweep import parse_axis, sweep
    >>> tmp = tempfile.TemporaryDirectory()
    >>> base = fl.parse_scenario({"robots": {"count": 2}, "integration": {"duration": 0.2}})
    >>> _ = sweep(base, [parse_axis("law.kf=0.5,1", "--grid")], tmp.name, predict="none",
    ...           keep="none")
    >>> write_summary(tmp.name).name
    'summary.html'
    >>> sorted(p.name for p in Path(tmp.name).iterdir())
    ['runs', 'summary.html', 'summary_curves.png', 'sweep.yaml']
    >>> tmp.cleanup()
    """
    import yaml

    from formationlab.sweep import read_table
    from formationlab.viz.report import _e, _figure_html, _page, _table, _write_text

    directory = Path(directory)
    spec = yaml.safe_load((directory / "sweep.yaml").read_text(encoding="utf-8"))
    rows = read_table(directory).to_pylist()
    grid = [a["key"] for a in spec["axes"] if "values" in a and _numeric(a["values"])
            and len(a["values"]) > 1]  # fmt: skip
    parts = [f"<h1>sweep of {_e(spec['base'].get('name', 'scenario'))}</h1>",
             f"<p>{len(rows)} runs; axes: "
             f"{_e(', '.join(a['key'] for a in spec['axes']) or 'none (seeds only)')}; "
             f"{spec['seeds']} seed(s) per setting.</p>"]  # fmt: skip
    if len(grid) == 2:
        image = _heatmaps(rows, grid[0], grid[1], directory / "summary_map.png")
        parts.append(_figure_html("summary_map", image))
    elif len(grid) == 1:
        image = _curves(rows, grid[0], directory / "summary_curves.png")
        parts.append(_figure_html("summary_curves", image))
    elif not spec["axes"]:
        image = _distributions(rows, directory / "summary_runs.png")
        parts.append(_figure_html("summary_runs", image))
    keys = [a["key"] for a in spec["axes"]]
    settings: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        settings.setdefault(tuple(r[k] for k in keys), []).append(r)
    table = []
    for values, members in settings.items():
        errors = [m["final_error_m"] for m in members if m["final_error_m"] is not None]
        table.append([*values, len(members), float(np.mean([bool(m["grew"]) for m in members])),
                      float(np.median(errors)) if errors else None,
                      members[0].get("predicted_verdict")])  # fmt: skip
    columns = [*keys, "runs", "share grew", "median final_error_m", "predicted"]
    parts.append(_table(columns, table, "sweep-settings"))
    return _write_text(directory / "summary.html", _page("sweep summary", "\n".join(parts)))


#: Metrics whose distribution over the runs a Monte Carlo (no axis) draws.
DISTRIBUTIONS = ("final_error_m", "max_error_m", "settling_time_s", "min_clearance_m")


def _distributions(rows, path: Path) -> Path:
    """Histograms of the runs' metrics (a sweep over seeds only), with the median, the 5 %
    and 95 % quantiles and how many runs have no value (never settled, no world)."""
    from matplotlib.figure import Figure

    from formationlab.viz.report import _save

    fig = Figure(figsize=(11, 6), layout="constrained")
    for ax, metric in zip(fig.subplots(2, 2).ravel(), DISTRIBUTIONS, strict=True):
        values = np.array([float(r[metric]) for r in rows if r.get(metric) is not None])
        values = values[np.isfinite(values)]
        missing = len(rows) - len(values)
        ax.set_title(metric + (f" ({missing} runs without)" if missing else ""))
        if values.size == 0:
            ax.text(0.5, 0.5, "no value", ha="center", va="center", transform=ax.transAxes)
            continue
        span = float(values.max() - values.min())
        # values that agree to rounding (a clearance every seed meets at the same place) are
        # one bar, not bins narrower than the numbers' resolution
        one = span <= 1e-9 * max(1.0, float(np.abs(values).max()))
        if one:
            pad = max(abs(float(values[0])) * 1e-3, 1e-12)
            ax.hist(values, bins=1, range=(values.min() - pad, values.max() + pad),
                    color="tab:blue", alpha=0.8)  # fmt: skip
        else:
            ax.hist(values, bins=min(50, max(5, values.size // 20)), color="tab:blue", alpha=0.8)
        q05, q50, q95 = np.quantile(values, [0.05, 0.5, 0.95])
        for q, style in ((q05, ":"), (q50, "-"), (q95, ":")):
            ax.axvline(q, color="tab:red", linestyle=style)
        ax.set_xlabel(f"median {q50:.4g}, 5–95 % {q05:.4g} … {q95:.4g}")
        ax.set_ylabel("runs")
    grew = sum(bool(r["grew"]) for r in rows)
    fig.suptitle(f"{len(rows)} runs over seeds: {grew} grew or diverged "
                 "(median red, 5 % and 95 % dotted)")  # fmt: skip
    return _save(fig, path)

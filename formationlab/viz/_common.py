"""Shared drawing helpers of :mod:`formationlab.viz`: colours, world, formations, view limits.

Nothing here touches pyplot: every function draws into a given ``Axes``. Robots are 0-based in
the arrays and 1-based in every label.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.colors import to_rgba
from matplotlib.patches import Polygon

from formationlab.errors import ConfigError
from formationlab.metrics import LOG_COLUMNS, separation, wrap_angle
from formationlab.result import SimulationResult

#: Colours of robots (and of compared runs): matplotlib's tab10, cycling.
PALETTE: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip

#: Above this many robots, per-robot lines become one collection and labels are dropped.
MANY_ROBOTS = 50
#: Robot numbers are written next to the discs up to this many robots.
LABEL_ROBOTS = 20
#: A legend lists the robots one by one up to this many.
LEGEND_ROBOTS = 10

WALL_COLOR = "#3a3a3a"
DOOR_COLOR = "#2e8b57"
OBSTACLE_FACE = "#b0b0b0"
OBSTACLE_EDGE = "#505050"
FORMATION_COLOR = "#222222"
SWITCH_COLOR = "#7b3294"
SETTLE_COLOR = "#1a9850"
DIVERGED_COLOR = "#d7191c"

_X, _Y, _TH = (LOG_COLUMNS.index(c) for c in ("x", "y", "theta"))
_HX, _HY = LOG_COLUMNS.index("hx"), LOG_COLUMNS.index("hy")
_HXD, _HYD = LOG_COLUMNS.index("hx_d"), LOG_COLUMNS.index("hy_d")


def robot_color(i: int) -> str:
    """Colour of 0-based robot ``i`` (tab10, cycling)."""
    return PALETTE[i % len(PALETTE)]


# --------------------------------------------------------------------------- scenario facts


def scenario_name(result: SimulationResult) -> str:
    return str(result.scenario.get("name") or "scenario")


def law_name(result: SimulationResult) -> str:
    """The law's name, ``""`` when the scenario does not say."""
    law = result.scenario.get("law") or {}
    return str(law.get("name", "")) if isinstance(law, dict) else str(law)


def run_title(result: SimulationResult) -> str:
    """``"name — law law"`` (just the name when the law is unknown)."""
    law = law_name(result)
    return f"{scenario_name(result)} — {law} law" if law else scenario_name(result)


def settle_band(result: SimulationResult) -> float:
    return result.thresholds.settle_band


def result_metrics(result: SimulationResult) -> dict[str, Any]:
    """``result.metrics()`` (with the run's own thresholds)."""
    return result.metrics()


def check_results(results: Sequence[SimulationResult], labels: Sequence[str] | None) -> list[str]:
    """Validate a comparison's inputs; return the labels (``run k`` when not given)."""
    results = list(results)
    if not results or not all(isinstance(r, SimulationResult) for r in results):
        raise ConfigError("results", type(results).__name__, "a non-empty list of results")
    if labels is None:
        return [f"run {k + 1}" for k in range(len(results))]
    labels = [str(label) for label in labels]
    if len(labels) != len(results):
        raise ConfigError("labels", labels, f"{len(results)} labels, one per result")
    return labels


# --------------------------------------------------------------------------- formation rows


def formation_moments(result: SimulationResult) -> list[tuple[int, str]]:
    """Rows at which the desired formation is drawn: t = 0, each fired switch, the end.

    Returns ``(row, label)`` pairs in time order; a switch that never fired is skipped.
    """
    t = result.t
    moments = [(0, f"start, t = {t[0]:.3g} s")]
    for k, fired in enumerate(result.switch_times):
        if fired is None:
            continue
        row = int(np.clip(np.searchsorted(t, fired - 1e-9), 0, len(t) - 1))
        moments.append((row, f"switch {k + 1}, t = {fired:.4g} s"))
    end = "diverged" if result.diverged else "end"
    moments.append((len(t) - 1, f"{end}, t = {t[-1]:.4g} s"))
    return moments


def draw_formation(
    ax: Axes,
    result: SimulationResult,
    row: int,
    text: str | None = None,
    label: str | None = None,
    below: bool = False,
) -> None:
    """The desired hand points of ``row`` (slot markers) joined by the topology's edges.

    ``text`` is written above the formation and its robots (below with ``below=True``);
    ``label`` is the legend entry of the slot markers.
    """
    hx = result.log[row, :, _HXD]
    hy = result.log[row, :, _HYD]
    if result.edges.size:
        segs = np.stack(
            [np.column_stack([hx[result.edges[:, 0]], hy[result.edges[:, 0]]]),
             np.column_stack([hx[result.edges[:, 1]], hy[result.edges[:, 1]]])],
            axis=1,
        )  # fmt: skip
        edges = LineCollection(
            segs, colors=FORMATION_COLOR, linewidths=0.9,
            alpha=0.55 if result.n_robots <= LABEL_ROBOTS else 0.25, zorder=3,
            gid="formation-edges",
        )  # fmt: skip
        ax.add_collection(edges, autolim=False)
    n = result.n_robots
    colors = [robot_color(i) for i in range(n)]
    ax.scatter(
        hx, hy, s=22 if n <= MANY_ROBOTS else 6, marker="D", facecolors="white",
        edgecolors=colors, linewidths=1.2, zorder=5.5, gid="formation-slots",
        label=label if label is not None else "_nolegend_",
    )  # fmt: skip
    if text and np.all(np.isfinite(hx)) and np.all(np.isfinite(hy)):
        ys = result.log[row, :, _Y] + (-1 if below else 1) * result.radius
        ys = np.append(ys[np.isfinite(ys)], hy)
        anchor = float(np.min(ys) if below else np.max(ys))
        ax.annotate(
            text, (float(np.mean(hx)), anchor), xytext=(0, -6 if below else 10),
            textcoords="offset points", ha="center", va="top" if below else "bottom",
            fontsize=7.5,
            color=FORMATION_COLOR, zorder=6,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.75},
        )  # fmt: skip


# --------------------------------------------------------------------------- world


def world_features(world: dict[str, Any] | None) -> dict[str, list[tuple[str, np.ndarray]]]:
    """``{"wall": [...], "door": [...], "obstacle": [...]}`` of ``(name, (M, 2) vertices)``.

    Walls come as their separate segments (the door gaps already cut out).
    """
    out: dict[str, list[tuple[str, np.ndarray]]] = {"wall": [], "door": [], "obstacle": []}
    if not world:
        return out
    for feat in world.get("features", []):
        props = feat.get("properties") or {}
        kind = props.get("kind")
        name = str(props.get("name") or kind)
        geom = feat.get("geometry") or {}
        coords = geom.get("coordinates") or []
        if geom.get("type") == "MultiLineString":
            parts = coords
        elif geom.get("type") == "Polygon":
            parts = coords[:1]
        else:
            parts = [coords]
        for part in parts:
            pts = np.asarray(part, dtype=float).reshape(-1, 2)
            if kind in out and len(pts) >= 2:
                out[kind].append((name, pts))
    return out


def draw_world(ax: Axes, world: dict[str, Any] | None, legend: bool = True) -> None:
    """Walls as thick lines, door gaps as thin dotted lines with their names, obstacles filled."""
    feats = world_features(world)
    for k, (_, pts) in enumerate(feats["wall"]):
        ax.plot(
            pts[:, 0], pts[:, 1], color=WALL_COLOR, lw=4.5, solid_capstyle="butt", zorder=2,
            gid="wall", label="wall" if (legend and k == 0) else "_nolegend_",
        )  # fmt: skip
    for k, (name, pts) in enumerate(feats["door"]):
        ax.plot(
            pts[:, 0], pts[:, 1], color=DOOR_COLOR, lw=1.2, ls=(0, (2, 2)), zorder=2, gid="door",
            label="door gap" if (legend and k == 0) else "_nolegend_",
        )  # fmt: skip
        mid = pts.mean(axis=0)
        ax.annotate(
            name, mid, xytext=(5, 0), textcoords="offset points", fontsize=7.5, color=DOOR_COLOR,
            ha="left", va="center", zorder=6,
        )  # fmt: skip
    for k, (name, pts) in enumerate(feats["obstacle"]):
        ax.add_patch(
            Polygon(
                pts, closed=True, facecolor=OBSTACLE_FACE, edgecolor=OBSTACLE_EDGE, lw=1.2,
                hatch="///", zorder=1.5, gid="obstacle",
                label="obstacle" if (legend and k == 0) else "_nolegend_",
            )
        )  # fmt: skip
        centre = pts[:-1].mean(axis=0) if np.allclose(pts[0], pts[-1]) else pts.mean(axis=0)
        ax.annotate(
            name, centre, ha="center", va="center", fontsize=8, color="#202020", zorder=6,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


# --------------------------------------------------------------------------- limits


def _bbox(points: np.ndarray) -> np.ndarray | None:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return None
    return np.array([pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max()])


def _union(boxes: list[np.ndarray | None]) -> np.ndarray | None:
    boxes = [b for b in boxes if b is not None]
    if not boxes:
        return None
    b = np.array(boxes)
    return np.array([b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max()])


def view_limits(
    results: Sequence[SimulationResult],
    margin: float = 1.5,
    min_ratio: float = 0.4,
    max_ratio: float = 1.25,
) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` framing the robots, the slots, doors and obstacles.

    Walls count only where they are near the rest (a 30 m wall does not zoom the view out);
    robots of a diverged run that fly far off are clipped to twice the size of the rest. The
    shorter side is widened about its centre so that height / width lies in
    ``[min_ratio, max_ratio]`` (a long straight run shows more of its surroundings instead of
    leaving the figure empty).
    """
    base_boxes: list[np.ndarray | None] = []
    robot_boxes: list[np.ndarray | None] = []
    for r in results:
        base_boxes.append(_bbox(r.log[:, :, [_HXD, _HYD]]))
        base_boxes.append(_bbox(r.log[0, :, [_X, _Y]].T))
        feats = world_features(r.world)
        for kind in ("door", "obstacle"):
            base_boxes += [_bbox(pts) for _, pts in feats[kind]]
        robot_boxes.append(_bbox(r.log[:, :, [_X, _Y]]))
        robot_boxes.append(_bbox(r.log[:, :, [_HX, _HY]]))
    base = _union(base_boxes)
    if base is None:
        base = np.array([-1.0, 1.0, -1.0, 1.0])
    size = max(base[1] - base[0], base[3] - base[2], 1.0)
    allowed = base + np.array([-1, 1, -1, 1]) * max(2.0 * size, 20.0)
    robots = _union(robot_boxes)
    box = base.copy()
    if robots is not None:
        box = _union([base, robots])
        box = np.array(
            [max(box[0], allowed[0]), min(box[1], allowed[1]),
             max(box[2], allowed[2]), min(box[3], allowed[3])]
        )  # fmt: skip
    pad = margin + 0.04 * max(box[1] - box[0], box[3] - box[2])
    x0, x1, y0, y1 = box[0] - pad, box[1] + pad, box[2] - pad, box[3] + pad
    w, h = x1 - x0, y1 - y0
    if h < min_ratio * w:
        grow = (min_ratio * w - h) / 2
        y0, y1 = y0 - grow, y1 + grow
    elif h > max_ratio * w:
        grow = (h / max_ratio - w) / 2
        x0, x1 = x0 - grow, x1 + grow
    return (float(x0), float(x1), float(y0), float(y1))


def figure_size(
    limits: tuple[float, float, float, float],
    long_side: float,
    extra_w: float = 0.0,
    extra_h: float = 0.0,
    min_ratio: float = 0.4,
    max_ratio: float = 1.25,
) -> tuple[float, float]:
    """Width and height (inches) whose plotting area has about the aspect of ``limits``.

    Examples
    --------
    >>> figure_size((0.0, 40.0, -5.0, 5.0), 8.0, extra_w=2.4)   # clipped to ratio 0.4
    (10.4, 3.2)
    """
    w = limits[1] - limits[0]
    h = limits[3] - limits[2]
    ratio = float(np.clip(h / w if w > 0 else 1.0, min_ratio, max_ratio))
    if ratio <= 1.0:
        size = (long_side + extra_w, long_side * ratio + extra_h)
    else:
        size = (long_side / ratio + extra_w, long_side + extra_h)
    # Whole hundredths of an inch: whole pixels at the reports' 100 dpi.
    return (round(size[0] * 100) / 100, round(size[1] * 100) / 100)


# --------------------------------------------------------------------------- robots


def robot_discs(
    ax: Axes,
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    radius: np.ndarray,
    filled: bool,
    gid: str,
    zorder: float = 5,
) -> None:
    """Robots as discs of their radius (data units) with a heading tick to 1.7 radii."""
    n = len(x)
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(theta)
    if not np.any(ok):
        return
    colors = np.array([to_rgba(robot_color(i)) for i in range(n)])[ok]
    face = colors.copy()
    face[:, 3] = 0.85 if filled else 0.15
    discs = EllipseCollection(
        2 * radius[ok], 2 * radius[ok], np.zeros(int(ok.sum())), units="xy",
        offsets=np.column_stack([x[ok], y[ok]]), offset_transform=ax.transData,
        facecolors=face, edgecolors=colors, linewidths=1.0, zorder=zorder, gid=gid,
    )  # fmt: skip
    ax.add_collection(discs, autolim=False)
    tick = 1.7 * radius[ok]
    tips = np.column_stack([x[ok] + tick * np.cos(theta[ok]), y[ok] + tick * np.sin(theta[ok])])
    segs = np.stack([np.column_stack([x[ok], y[ok]]), tips], axis=1)
    ax.add_collection(
        LineCollection(segs, colors="black", linewidths=1.1, zorder=zorder + 0.1,
                       gid=f"{gid}-heading"),
        autolim=False,
    )  # fmt: skip


def robot_numbers(
    ax: Axes,
    x: np.ndarray,
    y: np.ndarray,
    radius: np.ndarray,
    size: float = 7.0,
    skip: np.ndarray | None = None,
) -> None:
    """1-based robot numbers just up-right of each disc (only for small teams).

    ``skip`` is an optional boolean mask of robots not to number (e.g. already numbered).
    """
    if len(x) > LABEL_ROBOTS:
        return
    for i in range(len(x)):
        if not (math.isfinite(x[i]) and math.isfinite(y[i])) or (skip is not None and skip[i]):
            continue
        ax.annotate(
            str(i + 1), (x[i] + 0.7 * radius[i], y[i] + 0.7 * radius[i]), xytext=(1.5, 1.5),
            textcoords="offset points", fontsize=size, color=robot_color(i),
            fontweight="bold", zorder=7, gid="robot-number",
        )  # fmt: skip


# --------------------------------------------------------------------------- time series


#: Points drawn per line at most: a figure is about 1 000 pixels wide, more only costs time.
MAX_LINE_POINTS = 2500


def row_stride(rows: int, n_series: int, budget: int = 4_000_000) -> int:
    """Stride keeping each line under :data:`MAX_LINE_POINTS` points and
    ``rows/stride × n_series`` under ``budget``."""
    return max(1, math.ceil(rows / MAX_LINE_POINTS), math.ceil(rows * max(n_series, 1) / budget))


def per_robot_lines(
    ax: Axes, t: np.ndarray, values: np.ndarray, gid: str, step: bool = False, **kw: Any
) -> None:
    """One line per robot (``values`` is ``(rows, N)``), labelled ``robot i``.

    Above :data:`MANY_ROBOTS` robots a single :class:`LineCollection` (no labels) is drawn.
    ``step=True`` holds each value until the next row (``drawstyle="steps-post"``).
    """
    rows, n = values.shape
    stride = row_stride(rows, n)
    tt = t[::stride]
    vv = values[::stride]
    if n <= MANY_ROBOTS:
        for i in range(n):
            ax.plot(
                tt, vv[:, i], color=robot_color(i), label=f"robot {i + 1}", gid=gid,
                drawstyle="steps-post" if step else "default", **kw,
            )  # fmt: skip
        return
    if step:
        tt = np.repeat(tt, 2)[1:]
        vv = np.repeat(vv, 2, axis=0)[:-1]
    segs = [np.column_stack([tt, vv[:, i]]) for i in range(n)]
    lc = LineCollection(
        segs, colors=[robot_color(i) for i in range(n)], linewidths=0.6, alpha=0.6, gid=gid
    )
    ax.add_collection(lc)
    ax.autoscale_view()


def break_wraps(angle: np.ndarray) -> np.ndarray:
    """Wrapped angles ``(rows, N)`` with NaN inserted where they jump by more than π.

    Returns an array with the same rows (the sample just after a jump becomes NaN), so a line
    plot does not draw a vertical stroke across the plot at each wrap.
    """
    out = np.array(wrap_angle(angle), dtype=float)
    with np.errstate(invalid="ignore"):
        jump = np.abs(np.diff(out, axis=0)) > np.pi
    out[1:][jump] = np.nan
    return out


def relative_heading(result: SimulationResult, wrap: bool = False) -> np.ndarray:
    """``θ_i − ψ`` per row and robot ``(rows, N)``, for display.

    ``wrap=False``: the continuous angle (θ and ψ are never wrapped in the integrator) shifted
    by whole turns so that each robot starts in (−π, π]. ``wrap=True``: wrapped to (−π, π]
    with NaN at the wraps (see :func:`break_wraps`).
    """
    theta = result.log[:, :, _TH]
    psi = result.frame[:, 6]
    with np.errstate(invalid="ignore", over="ignore"):
        rel = theta - psi[:, None]
        if wrap:
            return break_wraps(rel)
        start = rel[0]
        turns = np.where(np.isfinite(start), start - wrap_angle(start), 0.0)
        return rel - turns


def use_log_scale(*series: np.ndarray, decades: float = 2.0) -> bool:
    """Whether the positive finite values of the series span more than ``decades``."""
    vals = np.concatenate([np.asarray(s, dtype=float).ravel() for s in series])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size < 2:
        return False
    return bool(np.log10(vals.max() / vals.min()) > decades)


def mark_events(ax: Axes, result: SimulationResult, label: bool = True, text: bool = True) -> None:
    """Vertical lines at the switch firing times (and at divergence) on a time axis."""
    first = True
    for k, fired in enumerate(result.switch_times):
        if fired is None:
            continue
        ax.axvline(
            fired, color=SWITCH_COLOR, lw=1.0, ls="-.", zorder=1, gid="switch-line",
            label="formation switch" if (label and first) else "_nolegend_",
        )  # fmt: skip
        first = False
        if text:
            ax.annotate(
                f"S{k + 1}", (fired, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                textcoords="offset points", ha="left", va="top", fontsize=7.5,
                color=SWITCH_COLOR,
            )  # fmt: skip
    if result.diverged and result.diverged_at is not None:
        ax.axvline(
            result.diverged_at, color=DIVERGED_COLOR, lw=1.2, ls="--", zorder=1,
            label=f"diverged at {result.diverged_at:.4g} s" if label else "_nolegend_",
        )  # fmt: skip


# --------------------------------------------------------------------------- contacts


def _spread(idx: np.ndarray, limit: int) -> np.ndarray:
    return idx if len(idx) <= limit else idx[np.linspace(0, len(idx) - 1, limit).astype(int)]


def contact_points(result: SimulationResult, limit: int = 400) -> dict[str, np.ndarray]:
    """Where discs touched: ``{"robot": (K, 2) pair midpoints, "world": (K, 2) centres}``.

    A robot–robot contact is a pair whose gap ``‖p_i − p_j‖ − r_i − r_j`` is negative; a
    robot–world contact a robot whose ``result.clearance`` is negative (only when the result
    carries clearances, i.e. not after ``load``). At most ``limit`` points of each kind,
    spread evenly over the contact rows.
    """
    out = {"robot": np.zeros((0, 2)), "world": np.zeros((0, 2))}
    xy = result.log[:, :, [_X, _Y]]
    if result.clearance is not None:
        with np.errstate(invalid="ignore"):
            rows, robots = np.nonzero(result.clearance < 0)
        keep = _spread(np.arange(len(rows)), limit)
        out["world"] = xy[rows[keep], robots[keep]]
    n = result.n_robots
    if 2 <= n <= MANY_ROBOTS:
        with np.errstate(invalid="ignore"):
            touching = np.flatnonzero(separation(result.log, result.radius) < 0)
        points = []
        iu, ju = np.triu_indices(n, 1)
        reach = result.radius[iu] + result.radius[ju]
        for row in _spread(touching, limit):
            p = xy[row]
            gap = np.hypot(*(p[iu] - p[ju]).T) - reach
            hit = gap < 0
            points.append(0.5 * (p[iu[hit]] + p[ju[hit]]))
        if points:
            out["robot"] = _spread_rows(np.concatenate(points), limit)
    return out


def _spread_rows(points: np.ndarray, limit: int) -> np.ndarray:
    return points[_spread(np.arange(len(points)), limit)]


def draw_contacts(ax: Axes, result: SimulationResult) -> None:
    """Red markers where robots touched each other (x) or the world (+)."""
    pts = contact_points(result)
    if len(pts["robot"]):
        ax.plot(pts["robot"][:, 0], pts["robot"][:, 1], ls="", marker="x", ms=5, mew=1.2,
                color=DIVERGED_COLOR, zorder=8, gid="robot-contact",
                label="robot–robot contact")  # fmt: skip
    if len(pts["world"]):
        ax.plot(pts["world"][:, 0], pts["world"][:, 1], ls="", marker="+", ms=6, mew=1.2,
                color=DIVERGED_COLOR, zorder=8, gid="world-contact",
                label="robot–world contact")  # fmt: skip


def draw_robot_events(ax: Axes, result: SimulationResult) -> None:
    """Where robots failed (a black cross on the spot, labelled ``robot i fails at t``) and
    joined (a black plus), from the scenario's ``events`` (:mod:`formationlab.failures`)."""
    events = [e for e in result.scenario.get("events") or [] if e.get("set") is None]
    t = result.t
    for e in events:
        i = int(e["robot"]) - 1
        k = min(int(np.searchsorted(t, float(e["at"]) - 1e-9)), len(t) - 1)
        if e.get("fails"):
            row = result.log[max(k - 1, 0), i]
            marker, text = "X", f"{e['robot']} {e['fails']}s, t = {float(e['at']):g} s"
        else:
            row = result.log[k, i]
            marker, text = "P", f"{e['robot']} joins, t = {float(e['at']):g} s"
        if not np.isfinite(row[:2]).all():
            continue
        ax.plot([row[0]], [row[1]], ls="", marker=marker, ms=9, mfc="white", mec="black",
                mew=1.4, zorder=9, gid="robot-event")  # fmt: skip
        ax.annotate(text, (row[0], row[1]), xytext=(6, -12), textcoords="offset points",
                    fontsize=8, zorder=9)  # fmt: skip

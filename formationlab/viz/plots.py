"""Static plots of simulation results: pure functions returning :class:`matplotlib.figure.Figure`.

No pyplot global state is used: each function builds its own ``Figure`` (or draws into the
``Axes`` it is given), so it is safe in scripts, servers and notebooks alike. Save a figure
with ``fig.savefig("name.png", dpi=100)``.

Robots are numbered 1…N in every label and have the same colour (tab10, cycling) in every
plot. Switch firing times (``result.switch_times``) are marked on every time axis.

Examples
--------
>>> import numpy as np
>>> from formationlab.result import SimulationResult
>>> log = np.zeros((3, 2, 19)); log[:, 1, 0] = 2.0; log[:, 1, 13] = 2.0
>>> r = SimulationResult(t=np.linspace(0.0, 1.0, 3), log=log, frame=np.zeros((3, 9)),
...     radius=np.full(2, 0.25), edges=np.array([[0, 1]]), diverged=False,
...     diverged_at=None, switch_times=[], scenario={"name": "demo"})
>>> fig = plot_trajectories(r)
>>> [line.get_label() for line in fig.axes[0].lines if line.get_gid() == "robot-path"]
['robot 1', 'robot 2']
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, MultipleLocator

from formationlab.errors import ConfigError, UnknownNameError
from formationlab.metrics import (
    FRAME_COLUMNS,
    LOG_COLUMNS,
    formation_error,
    robot_errors,
    settling_time,
    shape_error,
)
from formationlab.result import SimulationResult
from formationlab.viz._common import (
    DIVERGED_COLOR,
    LEGEND_ROBOTS,
    MANY_ROBOTS,
    PALETTE,
    SETTLE_COLOR,
    check_results,
    draw_contacts,
    draw_formation,
    draw_robot_events,
    draw_world,
    figure_size,
    formation_moments,
    mark_events,
    per_robot_lines,
    relative_heading,
    robot_color,
    robot_discs,
    robot_numbers,
    row_stride,
    run_title,
    scenario_name,
    settle_band,
    use_log_scale,
    view_limits,
)

__all__ = [
    "plot",
    "plot_compare",
    "plot_compare_trajectories",
    "plot_errors",
    "plot_heading_speed",
    "plot_inputs",
    "plot_trajectories",
]

_X, _Y, _TH = (LOG_COLUMNS.index(c) for c in ("x", "y", "theta"))
_PSI = FRAME_COLUMNS.index("psi")


def _title(result: SimulationResult) -> str:
    return run_title(result)


def _info(result: SimulationResult) -> str:
    shape = (result.scenario.get("formation") or {}).get("shape")
    parts = [f"{result.n_robots} robots"]
    if shape:
        parts.append(str(shape))
    parts.append(f"{result.duration:.4g} s")
    if result.diverged:
        parts.append("DIVERGED")
    return " · ".join(parts)


# Legends of the time plots sit right of their axes: they never hide a curve.
_SIDE: dict[str, Any] = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}


def _new_axes(rows: int, figsize: tuple[float, float]) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _robot_legend(ax: Axes, n: int, outside: bool = False, **kw: Any) -> None:
    """Legend with one entry per robot (or a single 'robots 1…N' entry for big teams).

    ``outside=True`` puts it right of the axes as a figure legend (constrained layout makes
    room for it).
    """
    handles, labels = ax.get_legend_handles_labels()
    if n > LEGEND_ROBOTS:
        keep = [(h, lab) for h, lab in zip(handles, labels, strict=True)
                if not lab.startswith("robot ")]  # fmt: skip
        proxy = Line2D([], [], color=PALETTE[0], lw=1.2)
        handles = [proxy] + [h for h, _ in keep]
        labels = [f"robots 1…{n} (tab10 colours)"] + [lab for _, lab in keep]
    if not handles:
        return
    if outside:
        ax.figure.legend(handles, labels, fontsize=8, loc="outside right upper", **kw)
    else:
        ax.legend(handles, labels, fontsize=8, **kw)


# --------------------------------------------------------------------------- trajectories


def _plan_axes(ax: Axes, limits: Sequence[float]) -> None:
    """A plan view: equal-aspect metres within ``limits`` (x0, x1, y0, y1), light grid."""
    ax.set_xlim(limits[0], limits[1])
    ax.set_ylim(limits[2], limits[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, lw=0.4, alpha=0.4)


def plot_trajectories(
    result: SimulationResult, ax: Axes | None = None, *, formations: bool = True
) -> Figure:
    """Plan view of a run: world, robot and hand-point paths, robots, desired formations.

    Walls are thick dark lines (door gaps are left open, marked by a thin dotted green line
    and the door's name), obstacles hatched polygons. Each robot's centre path is a solid line
    in its colour (``gid="robot-path"``, label ``robot i``) and its hand-point path a thin
    dashed line (``gid="hand-path"``). Robots are drawn to scale as discs with a heading tick,
    hollow at the start and filled at the end, with their numbers. The desired formation
    (slots joined by the topology edges, ``gid="formation-slots"``) is drawn at t = 0, at each
    switch's firing time and at the end.

    Parameters
    ----------
    result : SimulationResult
    ax : matplotlib.axes.Axes, optional
        Draw into this axes (its figure is returned); a new figure otherwise.
    formations : bool, default True
        Draw the desired formations.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> fig = plot_trajectories(res)
    >>> paths = [line for line in fig.axes[0].lines if line.get_gid() == "robot-path"]
    >>> len(paths), paths[0].get_label()
    (5, 'robot 1')
    >>> import io
    >>> fig.savefig(io.BytesIO(), format="png")  # or a file name
    """
    limits = view_limits([result])
    own = ax is None
    if ax is None:
        size = figure_size(limits, 8.0, extra_w=2.4, extra_h=0.9)
        fig = Figure(figsize=size, layout="compressed")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    draw_world(ax, result.world)
    n = result.n_robots
    stride = row_stride(result.n_rows, 2 * n, budget=2_000_000)
    rows = slice(None, None, stride)
    x, y = result.column("x")[rows], result.column("y")[rows]
    hx, hy = result.column("hx")[rows], result.column("hy")[rows]
    if n <= MANY_ROBOTS:
        for i in range(n):
            c = robot_color(i)
            ax.plot(x[:, i], y[:, i], color=c, lw=1.6, label=f"robot {i + 1}", gid="robot-path",
                    zorder=3.5)  # fmt: skip
            ax.plot(hx[:, i], hy[:, i], color=c, lw=0.8, ls=(0, (4, 3)), alpha=0.8,
                    gid="hand-path", zorder=3.4)  # fmt: skip
    else:
        colors = [robot_color(i) for i in range(n)]
        paths = LineCollection(
            [np.column_stack([x[:, i], y[:, i]]) for i in range(n)],
            colors=colors,
            linewidths=0.7,
            gid="robot-paths",
            zorder=3.5,
        )
        ax.add_collection(paths, autolim=False)  # fmt: skip
    radius = result.radius
    first, last = result.log[0][:, [_X, _Y]], result.log[-1][:, [_X, _Y]]
    with np.errstate(invalid="ignore"):
        # A robot that ends where it started is numbered once (at the end).
        stayed = np.hypot(*(last - first).T) < 3.0 * radius
    for row, filled, gid in ((0, False, "start"), (-1, True, "end")):
        xs, ys, th = (result.log[row, :, k] for k in (_X, _Y, _TH))
        robot_discs(ax, xs, ys, th, radius, filled=filled, gid=f"robots-{gid}")
        robot_numbers(ax, xs, ys, radius, skip=stayed if row == 0 else None)
    draw_contacts(ax, result)
    draw_robot_events(ax, result)
    if formations:
        for k, (row, text) in enumerate(formation_moments(result)):
            draw_formation(ax, result, row, text=text, below=k % 2 == 1)
        ax.add_line(Line2D([], [], ls="-", lw=0.9, color="#777777", marker="D", ms=5,
                           mfc="white", mec="#333333", label="desired formation"))  # fmt: skip
    _plan_axes(ax, limits)
    if result.diverged:
        at = "" if result.diverged_at is None else f" at t = {result.diverged_at:.4g} s"
        ax.text(0.01, 0.01, f"diverged{at}: paths may leave the view", transform=ax.transAxes,
                ha="left", va="bottom", fontsize=8.5, color=DIVERGED_COLOR)  # fmt: skip
    ax.set_title(_title(result), loc="left", fontsize=11)
    ax.set_title(_info(result), loc="right", fontsize=8.5, color="#444444")
    ax.add_line(Line2D([], [], color="#555555", lw=0.8, ls=(0, (4, 3)), label="hand point"))
    start = Line2D([], [], ls="", marker="o", ms=8, mfc=(0.3, 0.3, 0.3, 0.15), mec="#444444",
                   label="start (heading tick)")  # fmt: skip
    end = Line2D([], [], ls="", marker="o", ms=8, mfc="#444444", mec="#444444", label="end")
    ax.add_line(start)
    ax.add_line(end)
    _robot_legend(ax, n, outside=own)
    return fig


# --------------------------------------------------------------------------- errors


def _positive(values: np.ndarray) -> np.ndarray:
    """Values with non-positive entries masked (NaN), for a log axis."""
    out = np.array(values, dtype=float)
    with np.errstate(invalid="ignore"):
        out[~(out > 0)] = np.nan
    return out


def _error_axis(ax: Axes, log: bool, label: str) -> None:
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(label)
    ax.grid(True, which="major", lw=0.4, alpha=0.5)
    if log:
        ax.grid(True, which="minor", lw=0.3, alpha=0.2)


def plot_errors(result: SimulationResult, band: float | None = None) -> Figure:
    """Formation error e(t) and shape error vs time, with the per-robot errors below.

    The settling band is shaded and the settling time (the last time e(t) leaves the band)
    marked; switch firing times are vertical dash-dot lines labelled S1, S2, …. The y axis is
    logarithmic when the curves span more than two decades.

    Parameters
    ----------
    result : SimulationResult
    band : float, optional
        Settling band in metres (default: the scenario's ``metrics.settle_band``, else 0.05).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: team errors (``gid="formation-error"``, ``"shape-error"``) and per-robot
        ``‖h̃_i‖`` (one line per robot, ``gid="robot-error"``).

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> fig = plot_errors(res)
    >>> len(fig.axes), sorted({line.get_gid() for line in fig.axes[0].lines} - {None})
    (2, ['formation-error', 'shape-error'])
    """
    band = settle_band(result) if band is None else float(band)
    t = result.t
    e = formation_error(result.log)
    s = shape_error(result.log, result.edges)
    per = robot_errors(result.log)
    fig, (ax, ax2) = _new_axes(2, (10.5, 6.6))
    log = use_log_scale(e, s, per, [band])
    stride = row_stride(len(t), 3)
    ax.plot(t[::stride], (_positive(e) if log else e)[::stride], color="black", lw=1.7,
            label="formation error $e(t)$", gid="formation-error")  # fmt: skip
    if np.any(np.isfinite(s) & (s > 0) if log else np.isfinite(s)):
        ax.plot(t[::stride], (_positive(s) if log else s)[::stride], color="#2b8cbe", lw=1.2,
                ls="--", label="shape error (over edges)", gid="shape-error")  # fmt: skip
    for a in (ax, ax2):
        a.axhline(band, color=SETTLE_COLOR, lw=0.9, ls=":", zorder=1)
        a.axhspan(0 if not log else 1e-300, band, color=SETTLE_COLOR, alpha=0.07, zorder=0,
                  label=f"settling band {band:g} m" if a is ax else "_nolegend_")  # fmt: skip
    ts = settling_time(t, e, band)
    if ts is not None:
        for a in (ax, ax2):
            a.axvline(ts, color=SETTLE_COLOR, lw=1.2, ls="--", zorder=1, gid="settling-time",
                      label=f"settled at {ts:.3g} s" if a is ax else "_nolegend_")  # fmt: skip
    else:
        ax.text(0.99, 0.03, f"not settled within {band:g} m", transform=ax.transAxes,
                ha="right", va="bottom", fontsize=8.5, color="#b2182b")  # fmt: skip
    mark_events(ax, result)
    mark_events(ax2, result, label=False, text=False)
    _error_axis(ax, log, "error [m]")
    ax.set_title(f"Formation error — {_title(result)}", loc="left", fontsize=11)
    ax.set_title(_info(result), loc="right", fontsize=8.5, color="#444444")
    ax.legend(fontsize=8, **_SIDE)
    per_robot_lines(ax2, t, _positive(per) if log else per, gid="robot-error", lw=1.0)
    _error_axis(ax2, log, r"robot error $\|\tilde h_i\|$ [m]")
    ax2.set_xlabel("t [s]")
    ax2.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    _robot_legend(ax2, result.n_robots, **_SIDE)
    if log:
        _clip_log_floor(ax, ax2)
    return fig


def _clip_log_floor(*axes: Axes, decades: float = 12.0) -> None:
    """Keep at most ``decades`` below the top of a log axis (round-off floors are not news)."""
    for a in axes:
        lo, hi = a.get_ylim()
        if hi > 0 and lo < hi * 10**-decades:
            a.set_ylim(hi * 10**-decades, hi)


# --------------------------------------------------------------------------- heading, speed


def plot_heading_speed(result: SimulationResult, wrap: bool = False) -> Figure:
    """Heading relative to the formation, θ_i − ψ, and forward speed v_i vs time.

    By default each robot's θ_i − ψ is drawn as the continuous angle it is in the integrator,
    shifted by a whole number of turns so that it starts in (−π, π]: a robot that turns
    around (the backward behaviour) settles at +π or −π, depending on its sense of turning,
    instead of flickering between the two as a wrapped angle would. ``wrap=True`` draws
    wrap(θ_i − ψ) in (−π, π] instead (the line is broken at each wrap).

    The speed panel also shows the formation frame's speed along its heading ψ (dashed
    black); a negative value is the frame moving backwards (the robots then turn around,
    since their heading is the uncontrolled internal dynamics).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes, one line per robot each (``gid="heading"``, ``gid="speed"``).

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> fig = plot_heading_speed(res)
    >>> [len([ln for ln in ax.lines if ln.get_gid() == gid]) for ax, gid in zip(fig.axes,
    ...                                                                ("heading", "speed"))]
    [5, 5]
    """
    t = result.t
    psi = result.frame[:, _PSI]
    rel = relative_heading(result, wrap=wrap)
    fig, (ax, ax2) = _new_axes(2, (10.5, 6.2))
    per_robot_lines(ax, t, rel, gid="heading", lw=1.0)
    finite = rel[np.isfinite(rel)]
    if finite.size and np.ptp(finite) > 2.0:
        lo, hi = float(finite.min()), float(finite.max())
        step = np.pi / 2 if hi - lo <= 4.5 * np.pi else np.pi * max(1, round((hi - lo) / 8 / np.pi))
        ax.yaxis.set_major_locator(MultipleLocator(step))
        ax.yaxis.set_major_formatter(FuncFormatter(_pi_label))
        pad = 0.06 * (hi - lo)
        ax.set_ylim(min(lo, -np.pi) - pad if wrap else lo - pad, max(hi, np.pi) + pad if wrap
                    else hi + pad)  # fmt: skip
    ax.axhline(0.0, color="#888888", lw=0.6, zorder=0)
    ax.set_ylabel(r"$\theta_i - \psi$" + (" (wrapped)" if wrap else "") + " [rad]")
    ax.grid(True, lw=0.4, alpha=0.5)
    mark_events(ax, result)
    ax.set_title(f"Heading and speed — {_title(result)}", loc="left", fontsize=11)
    ax.set_title(_info(result), loc="right", fontsize=8.5, color="#444444")
    _robot_legend(ax, result.n_robots, **_SIDE)
    per_robot_lines(ax2, t, result.column("v"), gid="speed", lw=1.0)
    ref = result.frame[:, 2] * np.cos(psi) + result.frame[:, 3] * np.sin(psi)
    ax2.plot(t, ref, color="black", lw=1.2, ls="--", label="formation frame speed along ψ",
             gid="reference-speed")  # fmt: skip
    ax2.set_ylabel(r"forward speed $v_i$ [m/s]")
    ax2.set_xlabel("t [s]")
    ax2.grid(True, lw=0.4, alpha=0.5)
    mark_events(ax2, result, label=False, text=False)
    handles, labels = ax2.get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if not lab.startswith("robot")]
    ax2.legend(*zip(*keep, strict=True), fontsize=8, **_SIDE)
    ax2.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    return fig


def _pi_label(value: float, _pos: int) -> str:
    """Tick label of an angle in multiples of π/2: ``0``, ``π/2``, ``−π``, ``3π/2``, …"""
    k = round(value / (np.pi / 2))
    if abs(value - k * np.pi / 2) > 1e-6:
        return f"{value:.3g}"
    if k == 0:
        return "0"
    sign = "−" if k < 0 else ""
    k = abs(k)
    if k % 2 == 0:
        whole = k // 2
        return f"{sign}{'' if whole == 1 else whole}π"
    return f"{sign}{'' if k == 1 else k}π/2"


# --------------------------------------------------------------------------- inputs


def plot_inputs(result: SimulationResult) -> Figure:
    """Force F_i and torque τ_i vs time as step plots (each held from its row to the next).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes, one step line per robot each (``gid="force"``, ``gid="torque"``).

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> fig = plot_inputs(res)
    >>> len([line for line in fig.axes[0].lines if line.get_gid() == "force"])
    5
    """
    t = result.t
    fig, (ax, ax2) = _new_axes(2, (10.5, 6.2))
    per_robot_lines(ax, t, result.column("F"), gid="force", step=True, lw=0.9)
    per_robot_lines(ax2, t, result.column("tau"), gid="torque", step=True, lw=0.9)
    ax.set_ylabel("force $F_i$ [N]")
    ax2.set_ylabel(r"torque $\tau_i$ [N·m]")
    ax2.set_xlabel("t [s]")
    limits = result.scenario.get("limits") or {}
    for a, key in ((ax, "force"), (ax2, "torque")):
        a.grid(True, lw=0.4, alpha=0.5)
        a.axhline(0.0, color="#888888", lw=0.6, zorder=0)
        lim = limits.get(key)
        if lim is not None:
            for sign in (-1, 1):
                a.axhline(sign * lim, color="#b2182b", lw=0.9, ls=":",
                          label=f"limit ±{lim:g}" if sign > 0 else "_nolegend_")  # fmt: skip
        mark_events(a, result, label=a is ax, text=a is ax)
    ax.set_title(f"Inputs (held between control ticks) — {_title(result)}", loc="left",
                 fontsize=11)  # fmt: skip
    ax.set_title(_info(result), loc="right", fontsize=8.5, color="#444444")
    _robot_legend(ax, result.n_robots, **_SIDE)
    ax2.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    return fig


# --------------------------------------------------------------------------- comparisons

CompareMetric = Literal["error", "shape"]


def plot_compare(
    results: Sequence[SimulationResult],
    labels: Sequence[str] | None = None,
    metric: CompareMetric = "error",
    band: float | None = None,
) -> Figure:
    """Overlaid error curves of several runs (gain comparisons, the paper's Figs. 7–12).

    Parameters
    ----------
    results : sequence of SimulationResult
    labels : sequence of str, optional
        One per result (default ``run 1``, ``run 2``, …).
    metric : {"error", "shape"}, default "error"
        Formation error e(t) or shape error.
    band : float, optional
        Settling band drawn (default: the first scenario's).

    Returns
    -------
    matplotlib.figure.Figure
        One axes with one curve per result (``gid="compare-curve"``, labelled), a marker at
        each run's settling time and a cross where a run diverged.

    Examples
    --------
    >>> import formationlab as fl
    >>> runs = [fl.simulate("line-forward", integration__duration=1.0, law__kf=kf)
    ...         for kf in (0.5, 2.0)]
    >>> fig = plot_compare(runs, labels=["kf = 0.5", "kf = 2"])
    >>> [line.get_label() for line in fig.axes[0].lines if line.get_gid() == "compare-curve"]
    ['kf = 0.5', 'kf = 2']
    """
    labels = check_results(results, labels)
    if metric not in ("error", "shape"):
        raise ConfigError("metric", metric, "'error' or 'shape'")
    band = settle_band(results[0]) if band is None else float(band)
    curves = [
        formation_error(r.log) if metric == "error" else shape_error(r.log, r.edges)
        for r in results
    ]
    log = use_log_scale(*curves, [band])
    fig = Figure(figsize=(10.5, 5.0), layout="constrained")
    ax = fig.add_subplot()
    for k, (r, e, label) in enumerate(zip(results, curves, labels, strict=True)):
        c = PALETTE[k % len(PALETTE)]
        stride = row_stride(len(r.t), len(results))
        ax.plot(r.t[::stride], (_positive(e) if log else e)[::stride], color=c, lw=1.5,
                label=label, gid="compare-curve")  # fmt: skip
        ts = settling_time(r.t, e, band) if metric == "error" else None
        if ts is not None:
            k_ts = int(np.searchsorted(r.t, ts))
            ax.plot([ts], [max(e[k_ts], band * 1e-3) if log else e[k_ts]], ls="", marker="o",
                    ms=5, color=c, mec="white", gid="settling-marker")  # fmt: skip
        if r.diverged:
            finite = np.flatnonzero(np.isfinite(e))
            if finite.size:
                j = int(finite[-1])
                ax.plot([r.t[j]], [e[j]], ls="", marker="X", ms=9, color=c, mec="black",
                        gid="diverged-marker")  # fmt: skip
    ax.axhline(band, color="#555555", lw=0.9, ls=":", zorder=1,
               label=f"settling band {band:g} m")  # fmt: skip
    _error_axis(ax, log, "formation error $e(t)$ [m]" if metric == "error" else
                "shape error [m]")  # fmt: skip
    ax.set_xlabel("t [s]")
    if log:
        _clip_log_floor(ax)
    names = sorted({scenario_name(r) for r in results})
    what = "Formation error" if metric == "error" else "Shape error"
    ax.set_title(f"{what} — {', '.join(names)}", loc="left", fontsize=11)
    if metric == "error":
        ax.set_title("● settling time   ✕ diverged", loc="right", fontsize=8.5, color="#444444")
    ax.legend(fontsize=8.5, **_SIDE)
    return fig


def plot_compare_trajectories(
    results: Sequence[SimulationResult], labels: Sequence[str] | None = None
) -> Figure:
    """Robot paths of several runs overlaid, one colour per run, over the first run's world.

    The first run's desired hand-point paths are drawn as thin grey lines; each run's robots
    are drawn at the end as filled discs in the run's colour.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; every robot path is a line with ``gid="compare-path"``, the first robot's of
        each run labelled with the run's label.

    Examples
    --------
    >>> import formationlab as fl
    >>> runs = [fl.simulate("line-forward", integration__duration=1.0, law__kf=kf)
    ...         for kf in (0.5, 2.0)]
    >>> fig = plot_compare_trajectories(runs, labels=["kf = 0.5", "kf = 2"])
    >>> len([line for line in fig.axes[0].lines if line.get_gid() == "compare-path"])  # 2 × 5
    10
    """
    labels = check_results(results, labels)
    limits = view_limits(results)
    fig = Figure(figsize=figure_size(limits, 8.0, extra_w=2.4, extra_h=0.9), layout="compressed")
    ax = fig.add_subplot()
    world = next((r.world for r in results if r.world), None)
    draw_world(ax, world)
    first = results[0]
    hxd, hyd = first.column("hx_d"), first.column("hy_d")
    stride = row_stride(first.n_rows, first.n_robots, budget=1_000_000)
    for i in range(min(first.n_robots, MANY_ROBOTS)):
        ax.plot(hxd[::stride, i], hyd[::stride, i], color="#999999", lw=0.8, zorder=2.5,
                label="desired hand points" + ("" if len(results) == 1 else f" ({labels[0]})")
                if i == 0 else "_nolegend_")  # fmt: skip
    count = len(results)
    for k, (r, label) in enumerate(zip(results, labels, strict=True)):
        c = PALETTE[k % len(PALETTE)]
        x, y, th = r.column("x"), r.column("y"), r.column("theta")
        stride = row_stride(r.n_rows, r.n_robots * count, budget=2_000_000)
        # Earlier runs are drawn wider and below, so identical paths show as nested bands.
        lw = 1.1 + (2.4 * (count - 1 - k) / (count - 1) if count > 1 else 0.0)
        for i in range(min(r.n_robots, MANY_ROBOTS)):
            ax.plot(x[::stride, i], y[::stride, i], color=c, lw=lw, alpha=0.9, zorder=3 + k,
                    solid_capstyle="butt", label=label if i == 0 else "_nolegend_",
                    gid="compare-path")  # fmt: skip
        rows = np.flatnonzero(np.all(np.isfinite(x) & np.isfinite(y), axis=1))
        if rows.size:
            j = int(rows[-1])
            ax.scatter(x[j], y[j], s=18, color=c, edgecolors="black", linewidths=0.5,
                       zorder=10 + k, gid="compare-end")  # fmt: skip
            tick = 1.7 * r.radius
            segs = np.stack(
                [
                    np.column_stack([x[j], y[j]]),
                    np.column_stack([x[j] + tick * np.cos(th[j]), y[j] + tick * np.sin(th[j])]),
                ],
                axis=1,
            )
            ax.add_collection(LineCollection(segs, colors="black", linewidths=0.8,
                                             zorder=10 + k), autolim=False)  # fmt: skip
    _plan_axes(ax, limits)
    names = sorted({scenario_name(r) for r in results})
    ax.set_title(f"Robot paths — {', '.join(names)}", loc="left", fontsize=11)
    ax.set_title(f"{len(results)} runs · ● end positions", loc="right", fontsize=8.5,
                 color="#444444")  # fmt: skip
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8.5, loc="outside right upper")
    return fig


# --------------------------------------------------------------------------- dispatcher

_KINDS = {
    "trajectories": plot_trajectories,
    "errors": plot_errors,
    "heading_speed": plot_heading_speed,
    "inputs": plot_inputs,
}


def plot(result: SimulationResult, kind: str = "trajectories", **kwargs: Any) -> Figure:
    """One of the plots by name: ``trajectories``, ``errors``, ``heading_speed``, ``inputs``.

    Meant as the body of a ``SimulationResult.plot`` method.

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> fig = plot(res, "errors")  # the same as plot_errors(res)
    >>> [ax.get_ylabel() for ax in fig.axes] == [ax.get_ylabel() for ax in plot_errors(res).axes]
    True
    """
    try:
        func = _KINDS[kind]
    except KeyError:
        raise UnknownNameError("kind", kind, _KINDS) from None
    return func(result, **kwargs)

"""Metrics of a logged formation run, defined once and used everywhere.

Every function here is pure and works on the arrays the engine logs for one team of N robots:

- ``t`` : ``(rows,)`` seconds of the logged control ticks;
- ``log`` : ``(rows, N, 19)`` with the columns :data:`LOG_COLUMNS`;
- ``frame`` : ``(rows, 9)`` the formation frame with the columns :data:`FRAME_COLUMNS`;
- ``radius`` : ``(N,)`` robot disc radii; ``edges`` : ``(E, 2)`` 0-based robot pairs.

A diverged run holds NaN or inf: every metric uses NaN-aware reductions, so it reports what the
finite part of the data says (e.g. the peak force before the blow-up) and NaN where nothing is
meaningful. Turning non-finite floats into JSON ``null`` is the writer's job
(:mod:`formationlab.result`), not this module's.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numba as nb
import numpy as np

from formationlab.errors import ConfigError, UnknownNameError
from formationlab.layout import FRAME_COLUMNS, LOG_COLUMNS

__all__ = [
    "DENSE_MAX_ROBOTS",
    "FRAME_COLUMNS",
    "LOG_COLUMNS",
    "collision_events",
    "contact_events",
    "control_effort",
    "formation_error",
    "hand_error",
    "has_nonfinite",
    "heading_error",
    "in_formation",
    "min_separation",
    "reference_distance",
    "robot_errors",
    "robot_metrics",
    "separation",
    "settling_time",
    "shape_error",
    "stable_distance",
    "team_metrics",
    "turn_accel_integral",
    "wrap_angle",
]

#: Largest team for which separations are computed densely over all pairs; above it a KD-tree.
DENSE_MAX_ROBOTS = 64

_X, _Y, _THETA, _OMEGA, _F, _TAU = (
    LOG_COLUMNS.index(c) for c in ("x", "y", "theta", "omega", "F", "tau")
)
_H = slice(LOG_COLUMNS.index("hx"), LOG_COLUMNS.index("hy") + 1)
_HD = slice(LOG_COLUMNS.index("hx_d"), LOG_COLUMNS.index("hy_d") + 1)
_VX, _VY, _PSI = (FRAME_COLUMNS.index(c) for c in ("vx", "vy", "psi"))
_HX, _HY, _HXD, _HYD = _H.start, _H.start + 1, _HD.start, _HD.start + 1

_METHODS = ("auto", "dense", "kdtree")

Method = Literal["auto", "dense", "kdtree"]


# --------------------------------------------------------------------------- validation


def _check_log(log: Any) -> np.ndarray:
    log = np.asarray(log, dtype=np.float64)
    if log.ndim != 3 or log.shape[2] != len(LOG_COLUMNS) or log.shape[0] < 1 or log.shape[1] < 1:
        raise ConfigError(
            "log",
            getattr(log, "shape", log),
            f"an array of shape (rows>=1, N>=1, {len(LOG_COLUMNS)})",
        )
    return log


def _check_series(name: str, values: Any, rows: int | None = None) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or values.size < 1 or (rows is not None and values.size != rows):
        want = f"({rows},)" if rows is not None else "(rows>=1,)"
        raise ConfigError(name, values.shape, f"a 1-D array of shape {want}")
    return values


def _check_frame(frame: Any, rows: int) -> np.ndarray:
    frame = np.asarray(frame, dtype=np.float64)
    if frame.shape != (rows, len(FRAME_COLUMNS)):
        raise ConfigError("frame", frame.shape, f"an array of shape ({rows}, {len(FRAME_COLUMNS)})")
    return frame


def _check_radius(radius: Any, n: int) -> np.ndarray:
    radius = np.asarray(radius, dtype=np.float64)
    if radius.shape != (n,) or not np.all(np.isfinite(radius)) or np.any(radius < 0):
        raise ConfigError("radius", radius.tolist(), f"{n} finite radii >= 0 m")
    return radius


def _check_edges(edges: Any, n: int) -> np.ndarray:
    edges = np.asarray(edges)
    if edges.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if (
        edges.ndim != 2
        or edges.shape[1] != 2
        or not np.issubdtype(edges.dtype, np.integer)
        or edges.min() < 0
        or edges.max() >= n
    ):
        raise ConfigError("edges", edges.tolist(), f"an integer array (E, 2) of robots 0..{n - 1}")
    return edges.astype(np.int64, copy=False)


def _check_level(name: str, value: float) -> float:
    try:
        level = float(value)
    except (TypeError, ValueError):
        level = math.nan
    if isinstance(value, bool) or not math.isfinite(level) or level < 0:
        raise ConfigError(name, value, "a finite number >= 0 m")
    return level


# --------------------------------------------------------------------------- reductions


def _nanmax(values: np.ndarray, axis: int | None = None) -> Any:
    # fmax skips NaN (keeps inf) and, unlike np.nanmax, does not warn on an all-NaN slice.
    if axis is None:
        values = values.reshape(-1)
        axis = 0
    return np.fmax.reduce(values, axis=axis)


def _nanmin(values: np.ndarray, axis: int | None = None) -> Any:
    if axis is None:
        values = values.reshape(-1)
        axis = 0
    return np.fmin.reduce(values, axis=axis)


def _nanmean(values: np.ndarray, axis: int = 0) -> Any:
    count = np.count_nonzero(~np.isnan(values), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(values, axis=axis)
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def has_nonfinite(values: np.ndarray) -> bool:
    """Whether an array holds any NaN or infinity (the mark of a diverged run).

    Parameters
    ----------
    values : numpy.ndarray
        Any float array, e.g. the log.

    Returns
    -------
    bool

    Examples
    --------
    >>> has_nonfinite(np.array([1.0, np.inf]))
    True
    """
    return not bool(np.all(np.isfinite(values)))


# --------------------------------------------------------------------------- errors


def hand_error(log: np.ndarray) -> np.ndarray:
    """Hand-point errors ``h̃ = h − h_d`` of every robot at every row.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.

    Returns
    -------
    numpy.ndarray
        ``(rows, N, 2)``.

    Examples
    --------
    >>> log = np.zeros((1, 1, 19)); log[0, 0, 9:11] = (1.0, 2.0)
    >>> hand_error(log).tolist()
    [[[1.0, 2.0]]]
    """
    log = _check_log(log)
    with np.errstate(invalid="ignore", over="ignore"):  # inf − inf in a diverged run
        return log[:, :, _H] - log[:, :, _HD]


def robot_errors(log: np.ndarray) -> np.ndarray:
    """Per-robot formation error ``‖h̃_i(t)‖``.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.

    Returns
    -------
    numpy.ndarray
        ``(rows, N)`` metres.

    Examples
    --------
    >>> log = np.zeros((1, 2, 19)); log[0, 0, 9:11] = (3.0, 4.0)
    >>> robot_errors(log).tolist()
    [[5.0, 0.0]]
    """
    err = hand_error(log)
    with np.errstate(invalid="ignore", over="ignore"):
        return np.hypot(err[..., 0], err[..., 1])


def in_formation(log: np.ndarray) -> np.ndarray:
    """``(rows, N)``: whether each robot holds a slot at each row. A robot that failed or has
    not joined yet (:mod:`formationlab.failures`) is logged without a desired point and with
    zero inputs; a robot of a diverged run keeps its desired point.

    Examples
    --------
    >>> log = np.zeros((1, 2, 19)); log[0, 1, 13:19] = np.nan   # robot 2: no slot, F = 0
    >>> in_formation(log).tolist()
    [[True, False]]
    """
    log = _check_log(log)
    return ~(np.isnan(log[:, :, _HXD]) & (log[:, :, _F] == 0.0))


def formation_error(log: np.ndarray) -> np.ndarray:
    """Team formation error ``e(t) = sqrt(mean_i ‖h_i − h_i^d‖²)``.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.

    Returns
    -------
    numpy.ndarray
        ``(rows,)`` metres; NaN at a row where any robot's hand point is NaN.

    Examples
    --------
    >>> log = np.zeros((1, 2, 19)); log[0, 0, 9:11] = (3.0, 4.0)   # errors 5 m and 0 m
    >>> formation_error(log).round(6).tolist()
    [3.535534]
    """
    err = hand_error(log)
    member = in_formation(log)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        sq = np.sum(err * err, axis=2)
        if member.all():
            return np.sqrt(np.mean(sq, axis=1))
        # robots without a desired point are out of the formation (formationlab.failures)
        return np.sqrt(np.sum(np.where(member, sq, 0.0), axis=1) / member.sum(axis=1))


def shape_error(log: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Shape error over the topology's edges ``sqrt(mean_edges ‖h̃_i − h̃_j‖²)``.

    A translation of the whole team leaves it at zero: it measures the shape, not the place.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.
    edges : numpy.ndarray
        ``(E, 2)`` 0-based robot pairs; every listed edge counts once, so an edge listed twice
        (the two ring edges of N = 2) weighs twice.

    Returns
    -------
    numpy.ndarray
        ``(rows,)`` metres; all NaN when there are no edges (undefined).

    Examples
    --------
    >>> log = np.zeros((1, 3, 19)); log[0, 0, 9] = 1.0      # robot 1 is 1 m off in x
    >>> shape_error(log, np.array([[0, 1], [1, 2]])).round(6).tolist()
    [0.707107]
    """
    err = hand_error(log)
    edges = _check_edges(edges, err.shape[1])
    if edges.shape[0] == 0:
        return np.full(err.shape[0], np.nan)
    member = in_formation(log)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        diff = err[:, edges[:, 0]] - err[:, edges[:, 1]]
        sq = np.sum(diff * diff, axis=2)
        if member.all():
            return np.sqrt(np.mean(sq, axis=1))
        used = member[:, edges[:, 0]] & member[:, edges[:, 1]]  # edges between members
        total = np.sum(np.where(used, sq, 0.0), axis=1)
        return np.where(used.any(axis=1), np.sqrt(total / used.sum(axis=1)), np.nan)


# --------------------------------------------------------------------------- time metrics


def _settle_index(within: np.ndarray) -> np.ndarray:
    """First row of the final run of ``True`` per column of ``(rows, K)``; -1 if the last is out."""
    rows = within.shape[0]
    outside = ~within
    last_out = rows - 1 - np.argmax(outside[::-1], axis=0)
    first_in = np.where(outside.any(axis=0), last_out + 1, 0)
    return np.where(within[-1], first_in, -1)


def settling_time(t: np.ndarray, e: np.ndarray, band: float = 0.05) -> float | None:
    """Time after which the error stays within a band.

    It is the time of the first sample of the final run of samples with ``e <= band``:
    ``t[0]`` (0.0 for a log starting at t = 0) if the error never leaves the band, ``None`` if the
    last sample is outside it (or NaN). Resolution is one logged sample.

    Parameters
    ----------
    t : numpy.ndarray
        ``(rows,)`` seconds.
    e : numpy.ndarray
        ``(rows,)`` error, e.g. :func:`formation_error`.
    band : float, default 0.05
        Band in metres.

    Returns
    -------
    float or None

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> round(settling_time(t, 2.0 * np.exp(-t)), 2)       # ln(2 / 0.05) = 3.689
    3.69
    >>> settling_time(t, 2.0 * np.exp(-t), band=1e-9) is None
    True
    """
    t = _check_series("t", t)
    e = _check_series("e", e, t.size)
    band = _check_level("band", band)
    k = int(_settle_index((e <= band)[:, None])[0])
    return None if k < 0 else float(t[k])


def reference_distance(t: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Cumulative distance travelled by the formation reference point.

    The trapezoid rule on the rows integrates the frame speed ``‖(vx, vy)‖``.

    Parameters
    ----------
    t : numpy.ndarray
        ``(rows,)`` seconds.
    frame : numpy.ndarray
        ``(rows, 9)`` formation frame.

    Returns
    -------
    numpy.ndarray
        ``(rows,)`` metres, starting at 0.

    Examples
    --------
    >>> t = np.array([0.0, 1.0, 2.0]); frame = np.zeros((3, 9)); frame[:, 2] = 1.0
    >>> reference_distance(t, frame).tolist()
    [0.0, 1.0, 2.0]
    """
    t = _check_series("t", t)
    frame = _check_frame(frame, t.size)
    with np.errstate(invalid="ignore", over="ignore"):
        speed = np.hypot(frame[:, _VX], frame[:, _VY])
        steps = 0.5 * (speed[1:] + speed[:-1]) * np.diff(t)
        return np.concatenate(([0.0], np.cumsum(steps)))


def stable_distance(
    t: np.ndarray, e: np.ndarray, frame: np.ndarray, threshold: float = 1.0
) -> float:
    """Distance the reference point travelled before the error first crossed a threshold upward.

    A sample is *above* when ``e > threshold`` or e is NaN (a diverged row). If the error starts
    above, the first upward crossing after it first got below counts (0.0 if it never gets
    below). The crossing is located by linear interpolation of e within its sample interval
    (at the interval's start if the sample after it is not finite). If the error never crosses,
    the whole path length is returned.

    Parameters
    ----------
    t : numpy.ndarray
        ``(rows,)`` seconds.
    e : numpy.ndarray
        ``(rows,)`` error, e.g. :func:`formation_error`.
    frame : numpy.ndarray
        ``(rows, 9)`` formation frame.
    threshold : float, default 1.0
        Divergence threshold in metres.

    Returns
    -------
    float
        Metres.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 101); frame = np.zeros((101, 9)); frame[:, 2] = 1.0
    >>> round(stable_distance(t, 0.25 * t, frame), 6)      # e = 1 m at t = 4 s, at 1 m/s
    4.0
    >>> round(stable_distance(t, 0.0 * t, frame), 6)       # never: the whole path
    10.0
    """
    t = _check_series("t", t)
    e = _check_series("e", e, t.size)
    threshold = _check_level("threshold", threshold)
    return _stable_distance(reference_distance(t, frame), e, threshold)


def _stable_distance(s: np.ndarray, e: np.ndarray, threshold: float) -> float:
    """:func:`stable_distance` given the path length ``s`` of :func:`reference_distance`."""
    threshold = _check_level("threshold", threshold)
    above = ~(e <= threshold)
    below = np.flatnonzero(~above)
    if below.size == 0:
        return 0.0
    later = np.flatnonzero(above[below[0] :])
    if later.size == 0:
        return float(s[-1])
    k = int(below[0] + later[0])
    # e[k-1] is finite and <= threshold < e[k], so the denominator is > 0.
    frac = (threshold - e[k - 1]) / (e[k] - e[k - 1]) if math.isfinite(e[k]) else 0.0
    if frac == 0.0:
        return float(s[k - 1])
    with np.errstate(invalid="ignore"):
        return float(s[k - 1] + frac * (s[k] - s[k - 1]))


# --------------------------------------------------------------------------- heading, effort


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to ``(−π, π]`` (for display and metrics only, never in the integrator).

    Parameters
    ----------
    angle : array_like
        Radians.

    Returns
    -------
    numpy.ndarray

    Examples
    --------
    >>> wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi / 2])).round(6).tolist()
    [3.141593, 3.141593, -1.570796]
    """
    angle = np.asarray(angle, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def heading_error(log: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Wrapped heading of each robot relative to the formation, ``|wrap(θ_i − ψ)|``.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.
    frame : numpy.ndarray
        ``(rows, 9)`` formation frame.

    Returns
    -------
    numpy.ndarray
        ``(rows, N)`` radians in ``[0, π]``.

    Examples
    --------
    >>> log = np.zeros((1, 1, 19)); log[0, 0, 2] = np.pi - 0.01
    >>> frame = np.zeros((1, 9)); frame[0, 6] = -np.pi + 0.01
    >>> heading_error(log, frame).round(6).tolist()
    [[0.02]]
    """
    log = _check_log(log)
    frame = _check_frame(frame, log.shape[0])
    with np.errstate(invalid="ignore"):
        return np.abs(wrap_angle(log[:, :, _THETA] - frame[:, _PSI, None]))


def _swing_after(heading: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Max of ``heading (rows, K)`` per column over rows >= start (all rows where start < 0)."""
    rows = np.arange(heading.shape[0])[:, None]
    masked = np.where(rows >= np.maximum(start, 0)[None, :], heading, np.nan)
    return _nanmax(masked, axis=0)


def turn_accel_integral(log: np.ndarray) -> np.ndarray:
    """Per-robot ``∫|ω̇| dt`` with ω̇ from differences of the logged ω between rows.

    With ω̇ ≈ Δω/Δt the integral is the total variation ``Σ|Δω|`` of the logged turn rate, so it
    is a log-resolution measure: oscillation faster than the logging period is not seen.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` rad/s (non-finite rows are skipped).

    Examples
    --------
    >>> log = np.zeros((3, 1, 19)); log[:, 0, 4] = (0.0, 1.0, 0.5)
    >>> turn_accel_integral(log).tolist()
    [1.5]
    """
    log = _check_log(log)
    with np.errstate(invalid="ignore"):
        return np.nansum(np.abs(np.diff(log[:, :, _OMEGA], axis=0)), axis=0)


def control_effort(t: np.ndarray, log: np.ndarray) -> np.ndarray:
    """Per-robot control effort ``∫(F² + τ²) dt``.

    F and τ are held from each row to the next (zero-order hold), so this is the left Riemann
    sum ``Σ_k (F_k² + τ_k²)(t_{k+1} − t_k)``; the input at the last row is held beyond the log
    and does not count. N²·s and (N·m)²·s are added as plain numbers. Non-finite rows are
    skipped.

    Parameters
    ----------
    t : numpy.ndarray
        ``(rows,)`` seconds.
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.

    Returns
    -------
    numpy.ndarray
        ``(N,)``.

    Examples
    --------
    >>> t = np.linspace(0.0, 2.0, 5); log = np.zeros((5, 1, 19)); log[:, 0, 5:7] = (3.0, 4.0)
    >>> control_effort(t, log).tolist()                   # (9 + 16) * 2 s
    [50.0]
    """
    log = _check_log(log)
    t = _check_series("t", t, log.shape[0])
    f, tau = log[:-1, :, _F], log[:-1, :, _TAU]
    with np.errstate(invalid="ignore", over="ignore"):
        return np.nansum((f * f + tau * tau) * np.diff(t)[:, None], axis=0)


# --------------------------------------------------------------------------- contacts


def contact_events(touching: np.ndarray) -> int:
    """Number of contact events in a ``(rows, K)`` boolean history of K pairs (or robots).

    An event is a pair going from not touching to touching between consecutive rows; a pair
    already touching at row 0 counts as one event.

    Parameters
    ----------
    touching : numpy.ndarray
        ``(rows, K)`` booleans.

    Returns
    -------
    int

    Examples
    --------
    >>> contact_events(np.array([[True], [False], [True], [True]]))
    2
    """
    touching = np.asarray(touching, dtype=bool)
    if touching.ndim != 2:
        raise ConfigError("touching", touching.shape, "a boolean array (rows, K)")
    if touching.shape[0] == 0:
        return 0
    starts = np.count_nonzero(touching[0]) + np.count_nonzero(touching[1:] & ~touching[:-1])
    return int(starts)


# --------------------------------------------------------------------------- compiled scans
#
# team_metrics reads the log once, in one compiled pass over its rows, instead of a few dozen
# numpy passes over strided columns. The kernels repeat the numpy formulas of the public
# functions operation for operation (same libm hypot, NumPy's float remainder, fmin/fmax NaN
# rules, NumPy's pairwise summation for the means over robots and edges), so the results agree
# bit for bit (to an ulp for the shape error of a large team, whose edge mean NumPy may sum in
# another order); tests/test_metrics.py checks them against the numpy formulas within 1e-12.


@nb.njit(cache=True, inline="always", error_model="numpy")
def _fmax(a, b):
    # np.fmax: NaN only when both are NaN.
    if b != b:
        return a
    if a != a:
        return b
    return a if a >= b else b


@nb.njit(cache=True, inline="always", error_model="numpy")
def _fmin(a, b):
    if b != b:
        return a
    if a != a:
        return b
    return a if a <= b else b


@nb.njit(cache=True, inline="always", error_model="numpy")
def _remainder(a, b):
    # NumPy's float remainder (npy_divmod): the sign of b, like Python's %.
    if 0.0 < a < b:  # the common case, where fmod(a, b) is a (b > 0 here)
        return a
    mod = np.fmod(a, b)
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@nb.njit(cache=True, inline="always", error_model="numpy")
def _block_sum(a, lo, n):
    # A leaf of NumPy's pairwise summation (loops_utils.h): n <= 128 values from a[lo].
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@nb.njit(cache=True, error_model="numpy")
def _pairwise_sum(a, n):
    """NumPy's pairwise summation of ``a[:n]``, as np.sum does it along a contiguous row.

    The halving recursion of NumPy runs on an explicit stack (numba cannot cache recursion).
    """
    if n <= 128:
        return _block_sum(a, 0, n)
    depth = 64
    starts = np.empty(depth, dtype=np.int64)
    sizes = np.empty(depth, dtype=np.int64)
    phase = np.empty(depth, dtype=np.int64)
    values = np.empty(depth)
    top = 0
    starts[0], sizes[0], phase[0] = 0, n, 0
    done = 0
    while top >= 0:
        lo, m = starts[top], sizes[top]
        if m <= 128:
            values[done] = _block_sum(a, lo, m)
            done += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if phase[top] < 2:
            phase[top] += 1
            first = phase[top] == 1
            top += 1
            starts[top] = lo if first else lo + half
            sizes[top] = half if first else m - half
            phase[top] = 0
        else:
            done -= 1
            values[done - 1] = values[done - 1] + values[done]
            top -= 1
    return values[0]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _row_pairs(p, k, cx, cy, radius, touching, closest):
    """Min disc gap over pairs i < j at row k and the pairs starting to touch there.

    The gap is ``hypot(dx, dy) − (r_i + r_j)`` of :func:`_pair_gap`, but libm's hypot is slow:
    it is called for ``closest`` (the pair (i, j) that was closest at the previous row, updated
    here) and then only for the pairs whose squared distance cannot rule them out, with a
    1e-13 relative margin (hypot is within 1 ulp, the squares within 3 ulp, for 1e-200 < d² <
    1e200). A pair ruled out has ``hypot − reach`` at least the exact gap already found and no
    contact, so the minimum and the events are those of hypot for every pair.
    """
    n = p.shape[1]
    ci, cj = closest[0], closest[1]
    first = math.hypot(p[k, ci, cx] - p[k, cj, cx], p[k, ci, cy] - p[k, cj, cy]) - (
        radius[ci] + radius[cj]
    )
    best = first
    starts = 0
    q = 0
    for i in range(n):
        xi, yi, ri = p[k, i, cx], p[k, i, cy], radius[i]
        for j in range(i + 1, n):
            dx, dy, reach = xi - p[k, j, cx], yi - p[k, j, cy], ri + radius[j]
            if i == ci and j == cj:
                gap = first
            else:
                d2 = dx * dx + dy * dy
                far = best + reach  # > 0 and finite when it can rule pairs out
                if (
                    1e-200 < d2 < 1e200
                    and far > 0.0
                    and d2 > (far * far) * (1.0 + 1e-13)
                    and d2 > (reach * reach) * (1.0 + 1e-13)
                ):
                    touching[q] = False
                    q += 1
                    continue
                gap = math.hypot(dx, dy) - reach
                if gap < best:
                    best = gap
                    closest[0], closest[1] = i, j
                elif best != best:
                    best = gap
            touch = gap < 0.0
            if touch and not touching[q]:
                starts += 1
            touching[q] = touch
            q += 1
    return best, starts


@nb.njit(cache=True, error_model="numpy")
def _dense_kernel(p, radius):
    rows, n = p.shape[0], p.shape[1]
    per_row = np.full(rows, np.nan)
    touching = np.zeros(n * (n - 1) // 2, dtype=np.bool_)
    closest = np.array([0, 1])
    events = 0
    for k in range(rows):
        per_row[k], starts = _row_pairs(p, k, 0, 1, radius, touching, closest)
        events += starts
    return per_row, events


@nb.njit(cache=True, error_model="numpy")
def _team_rows(
    log, rows, k0, t, psi, radius, edges, pairs, e, shape, heading, gaps, turn, effort, last,
    peaks, counts, touching, closest,
):  # fmt: skip
    """Rows ``k0 … k0 + rows − 1`` of a run (``log[:rows]``), in one pass, for
    :class:`TeamAccumulator`.

    ``t`` and ``psi`` are the run's (indexed by row), and so are the per-row outputs ``e``,
    ``shape``, ``heading`` and ``gaps`` (written at ``k0 + j``). The rest is carried from one
    chunk of rows to the next: the per-robot turn integral and control effort; ``last``, the
    row before ``k0`` on entry and this chunk's last row on return (its turn rate is the next
    row's previous one; its effort needs the next row's time, so it is added when that row
    comes and never for the run's last row); ``peaks`` = peak |F|, |τ|; ``counts`` = first
    non-finite row (-1: none), collision events; the pair scan's ``touching`` and ``closest``.
    Each sum runs in the order a single pass over all the rows takes, so the chunks change no
    bit of the result.
    """
    n, cols = log.shape[1], log.shape[2]
    flat = log.reshape(log.shape[0], n * cols)
    n_edges = edges.shape[0]
    ex = np.empty(n)
    ey = np.empty(n)
    sq = np.empty(n)
    sq_edges = np.empty(n_edges)
    peak_f, peak_tau = peaks[0], peaks[1]
    first_bad, events = counts[0], counts[1]
    two_pi = 2.0 * np.pi
    member = np.ones(n, dtype=np.bool_)
    if k0 > 0 and rows > 0:  # the previous chunk's last row: its time step is known now
        dt = t[k0] - t[k0 - 1]
        for i in range(n):
            f, tau = last[i, _F], last[i, _TAU]
            work = (f * f + tau * tau) * dt
            if not math.isnan(work):
                effort[i] += work
    for j in range(rows):
        k = k0 + j
        swing = np.nan
        dt = t[k + 1] - t[k] if j + 1 < rows else 0.0
        n_in = 0
        for i in range(n):
            # a robot without a desired point and with zero inputs is out of the formation (it
            # failed, or has not joined yet: formationlab.failures); e is over the others
            member[i] = not (math.isnan(log[j, i, _HXD]) and log[j, i, _F] == 0.0)
            dx = log[j, i, _HX] - log[j, i, _HXD]
            dy = log[j, i, _HY] - log[j, i, _HYD]
            ex[i] = dx
            ey[i] = dy
            if member[i]:
                sq[n_in] = dx * dx + dy * dy
                n_in += 1
                wrapped = np.pi - _remainder(np.pi - (log[j, i, _THETA] - psi[k]), two_pi)
                swing = _fmax(swing, abs(wrapped))
            f, tau = log[j, i, _F], log[j, i, _TAU]
            peak_f = _fmax(peak_f, abs(f))
            peak_tau = _fmax(peak_tau, abs(tau))
            if j + 1 < rows:
                work = (f * f + tau * tau) * dt
                if not math.isnan(work):
                    effort[i] += work
            if k > 0:
                before = log[j - 1, i, _OMEGA] if j > 0 else last[i, _OMEGA]
                dw = abs(log[j, i, _OMEGA] - before)
                if not math.isnan(dw):
                    turn[i] += dw
        if first_bad < 0:
            bad = 0  # no early exit, so that the loop vectorises
            if n_in == n:
                for c in range(n * cols):
                    bad |= not math.isfinite(flat[j, c])
            else:
                for i in range(n):
                    if member[i]:
                        for c in range(cols):
                            bad |= not math.isfinite(log[j, i, c])
            if bad:
                first_bad = k
        e[k] = math.sqrt(_pairwise_sum(sq, n_in) / n_in) if n_in > 0 else np.nan
        heading[k] = swing
        if n_edges > 0:
            used = 0
            for m in range(n_edges):
                a, b = edges[m, 0], edges[m, 1]
                if member[a] and member[b]:
                    dx = ex[a] - ex[b]
                    dy = ey[a] - ey[b]
                    sq_edges[used] = dx * dx + dy * dy
                    used += 1
            if used > 0:
                shape[k] = math.sqrt(_pairwise_sum(sq_edges, used) / used)
        if pairs:
            gaps[k], starts = _row_pairs(log, j, _X, _Y, radius, touching, closest)
            events += starts
    if rows > 0:
        last[:, :] = log[rows - 1]
    peaks[0], peaks[1] = peak_f, peak_tau
    counts[0], counts[1] = first_bad, events


@nb.njit(cache=True, error_model="numpy")
def _series_summary(e, shape, heading, gaps, turn, effort, path, rows, band, threshold, out):
    """The reductions of :meth:`TeamAccumulator.result` over a run's first ``rows`` (≥ 1)
    per-row errors, into ``out``: final and max formation error, RMS error, settling row (-1:
    none), stable distance (``path`` the reference's :func:`reference_distance`), final and
    max shape error, heading swing after settling, least gap, mean turn integral and summed
    effort over the robots. Each as the numpy formulas of :func:`team_metrics` give it (NaN
    skipped by fmax/fmin, NumPy's pairwise sums), bit for bit; one compiled call instead of a
    dozen NumPy calls a run."""
    nan = np.nan
    top = most_shape = least = nan
    count = 0
    sq = np.empty(rows)
    # stable distance: where the error first crosses the threshold upward after being below
    below = up = -1
    for k in range(rows):  # one pass for every reduction over all the rows
        x = e[k]
        top = _fmax(top, x)
        y = x * x
        sq[k] = 0.0 if y != y else y  # np.nansum: NaN counts as 0
        count += y == y
        most_shape = _fmax(most_shape, shape[k])
        least = _fmin(least, gaps[k])
        if below < 0:
            if x <= threshold:
                below = k
        elif up < 0 and not x <= threshold:
            up = k
    rms = math.sqrt(_pairwise_sum(sq, rows) / count) if count > 0 else nan
    # the heading swing from the settling row on (the largest of values ≥ 0: any order)
    settle = -1
    swing = nan
    if e[rows - 1] <= band:  # the first row of the final run within the band
        settle = 0
        for k in range(rows - 1, -1, -1):
            if not e[k] <= band:
                settle = k + 1
                break
            swing = _fmax(swing, heading[k])
    else:
        for k in range(rows):
            swing = _fmax(swing, heading[k])
    stable = 0.0
    if below >= 0:
        if up < 0:
            stable = path[rows - 1]
        else:
            # e[up-1] is finite and <= threshold < e[up]: the denominator is > 0
            frac = (threshold - e[up - 1]) / (e[up] - e[up - 1]) if math.isfinite(e[up]) else 0.0
            stable = path[up - 1]
            if frac != 0.0:
                stable = path[up - 1] + frac * (path[up] - path[up - 1])
    n = turn.shape[0]
    out[0], out[1], out[2], out[3], out[4] = e[rows - 1], top, rms, settle, stable
    out[5], out[6], out[7], out[8] = shape[rows - 1], most_shape, swing, least
    out[9], out[10] = _pairwise_sum(turn, n) / n, _pairwise_sum(effort, n)


@nb.njit(cache=True, error_model="numpy")
def _clearance_kernel(clearance, touching):
    """Smallest clearance (NaN if none is finite) and world contact events (clearance < 0) of
    some rows; ``touching`` (per robot, in contact at the row before) is carried from rows to
    the rows after them."""
    rows, n = clearance.shape
    best = np.nan
    events = 0
    for k in range(rows):
        for i in range(n):
            c = clearance[k, i]
            best = _fmin(best, c)
            touch = c < 0.0
            if touch and not touching[i]:
                events += 1
            touching[i] = touch
    return best, events


def _pair_gap(p: np.ndarray, r: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    # One formula for both paths so dense and KD-tree results agree bit for bit.
    with np.errstate(invalid="ignore", over="ignore"):
        return np.hypot(p[..., i, 0] - p[..., j, 0], p[..., i, 1] - p[..., j, 1]) - (r[i] + r[j])


def _scan_dense(p: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, int]:
    # The formula of _pair_gap, compiled: no (rows, pairs) temporaries.
    per_row, events = _dense_kernel(p, np.ascontiguousarray(radius))
    return per_row, int(events)


def _kdtree_row(q: np.ndarray, radius: np.ndarray, r_max: float) -> tuple[float, np.ndarray]:
    """Exact min gap of one row and the sorted keys ``i·N + j`` (i < j) of touching pairs."""
    n = q.shape[0]
    ok = np.flatnonzero(np.isfinite(q).all(axis=1))
    if ok.size < 2:
        return math.nan, np.zeros(0, dtype=np.int64)
    pts, r = q[ok], radius[ok]
    from scipy.spatial import cKDTree  # lazy: scipy.spatial adds 0.2 s to start-up

    tree = cKDTree(pts)
    _, nn = tree.query(pts, k=2)
    own = np.arange(ok.size)
    # With coincident points the query may list the point itself second.
    other = np.where(nn[:, 1] == own, nn[:, 0], nn[:, 1])
    best = float(_nanmin(_pair_gap(pts, r, own, other)))
    # A pair beating `best` has d < best + r_i + r_j <= best + 2 r_max; a touching pair has
    # d < 2 r_max. The slack covers the tree's distances differing from ours by an ulp.
    reach = (max(best, 0.0) + 2.0 * r_max) * (1.0 + 1e-9) + 1e-12
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if pairs.shape[0] == 0:
        return best, np.zeros(0, dtype=np.int64)
    gap = _pair_gap(pts, r, pairs[:, 0], pairs[:, 1])
    best = min(best, float(gap.min()))
    hit = pairs[gap < 0.0]
    keys = ok[hit.min(axis=1)].astype(np.int64) * n + ok[hit.max(axis=1)]
    return best, np.unique(keys)


def _scan_kdtree(p: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, int]:
    rows = p.shape[0]
    r_max = float(radius.max())
    per_row = np.full(rows, np.nan)
    events = 0
    previous = np.zeros(0, dtype=np.int64)
    for k in range(rows):
        per_row[k], keys = _kdtree_row(p[k], radius, r_max)
        events += int(np.count_nonzero(~np.isin(keys, previous, assume_unique=True)))
        previous = keys
    return per_row, events


def _scan_pairs(log: np.ndarray, radius: np.ndarray, method: str) -> tuple[np.ndarray, int]:
    log = _check_log(log)
    n = log.shape[1]
    radius = _check_radius(radius, n)
    if method not in _METHODS:
        raise UnknownNameError("method", method, _METHODS)
    if n < 2:
        return np.full(log.shape[0], np.nan), 0
    p = log[:, :, _X : _Y + 1]
    if method == "dense" or (method == "auto" and n <= DENSE_MAX_ROBOTS):
        return _scan_dense(p, radius)
    return _scan_kdtree(p, radius)


def separation(log: np.ndarray, radius: np.ndarray, method: Method = "auto") -> np.ndarray:
    """Smallest gap between robot discs at each row, ``min_{i<j} ‖p_i − p_j‖ − r_i − r_j``.

    Exact on both paths: dense over all pairs for N <= :data:`DENSE_MAX_ROBOTS` (a compiled loop
    over the rows, no pair-sized temporaries), otherwise a KD-tree per row (nearest neighbours
    give an upper bound ``b``, then every pair closer than ``b + 2·r_max`` is checked exactly,
    which covers heterogeneous radii). Robots with non-finite positions are left out.

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``; the robot centres are columns ``x, y``.
    radius : numpy.ndarray
        ``(N,)`` disc radii in metres.
    method : {"auto", "dense", "kdtree"}, default "auto"
        Force a path (for tests and benchmarks).

    Returns
    -------
    numpy.ndarray
        ``(rows,)`` metres (negative when discs overlap); NaN where fewer than two robots.

    Examples
    --------
    >>> log = np.zeros((1, 3, 19)); log[0, :, 0] = (0.0, 1.0, 3.0)
    >>> separation(log, np.array([0.25, 0.25, 0.5])).tolist()
    [0.5]
    """
    return _scan_pairs(log, radius, method)[0]


def min_separation(log: np.ndarray, radius: np.ndarray, method: Method = "auto") -> float | None:
    """Smallest gap between any two robot discs over the whole log (see :func:`separation`).

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.
    radius : numpy.ndarray
        ``(N,)`` disc radii.
    method : {"auto", "dense", "kdtree"}, default "auto"

    Returns
    -------
    float or None
        Metres; None with fewer than two robots.

    Examples
    --------
    >>> log = np.zeros((2, 2, 19)); log[:, 1, 0] = (2.0, 0.5)
    >>> min_separation(log, np.array([0.25, 0.25]))
    0.0
    """
    value = float(_nanmin(separation(log, radius, method)))
    return None if math.isnan(value) else value


def collision_events(log: np.ndarray, radius: np.ndarray, method: Method = "auto") -> int:
    """Number of robot–robot collision events (see :func:`contact_events`; gap < 0 touches).

    Parameters
    ----------
    log : numpy.ndarray
        Engine log ``(rows, N, 19)``.
    radius : numpy.ndarray
        ``(N,)`` disc radii.
    method : {"auto", "dense", "kdtree"}, default "auto"

    Returns
    -------
    int

    Examples
    --------
    >>> log = np.zeros((4, 2, 19)); log[:, 1, 0] = (0.1, 2.0, 0.1, 0.1)  # touch, apart, touch
    >>> collision_events(log, np.array([0.25, 0.25]))
    2
    """
    return _scan_pairs(log, radius, method)[1]


# --------------------------------------------------------------------------- summaries


def _none_if_nan(value: float) -> float | None:
    return None if math.isnan(value) else value


def team_metrics(
    t: np.ndarray,
    log: np.ndarray,
    frame: np.ndarray,
    radius: np.ndarray,
    edges: np.ndarray,
    *,
    diverged: bool = False,
    diverged_at: float | None = None,
    clearance: np.ndarray | None = None,
    band: float = 0.05,
    threshold: float = 1.0,
    method: Method = "auto",
) -> dict[str, Any]:
    """Team metrics of one run, as a flat dict with units in the key names.

    Parameters
    ----------
    t, log, frame, radius, edges : numpy.ndarray
        The logged arrays (see the module docstring).
    diverged : bool, default False
        The engine's divergence flag; the reported ``diverged`` is this flag or any
        non-finite value in the log.
    diverged_at : float or None
        When the engine stopped the team; if None and the log holds non-finite values, the time
        of the first such row is reported.
    clearance : numpy.ndarray or None
        ``(rows, N)`` robot-disc-to-world clearances (distance minus radius), if there is a world.
    band : float, default 0.05
        Settling band in metres.
    threshold : float, default 1.0
        Divergence threshold of ``stable_distance_m`` in metres.
    method : {"auto", "dense", "kdtree"}, default "auto"
        Separation path (see :func:`separation`).

    Returns
    -------
    dict
        Keys, in this order: ``final_error_m, max_error_m, rms_error_m`` (RMS of e over the
        logged samples), ``settling_time_s, stable_distance_m, path_length_m, diverged,
        diverged_at_s, final_shape_error_m, max_shape_error_m, heading_swing_rad`` (max
        ``|wrap(θ_i − ψ)|`` over robots and rows from the settling time on, all rows if never
        settled), ``turn_accel_integral_rad_per_s`` (mean over robots, see
        :func:`turn_accel_integral`), ``control_effort`` (sum over robots, see
        :func:`control_effort`), ``peak_force_N, peak_torque_Nm, min_separation_m, collisions,
        min_clearance_m, world_collisions, n_robots, duration_s``. Floats keep full precision;
        undefined values are None; values spoilt by non-finite data may be NaN or inf.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 3); frame = np.zeros((3, 9)); log = np.zeros((3, 2, 19))
    >>> log[:, 1, 0] = 2.0
    >>> m = team_metrics(t, log, frame, np.full(2, 0.5), np.array([[0, 1]]))
    >>> m["final_error_m"], m["settling_time_s"], m["min_separation_m"], m["collisions"]
    (0.0, 0.0, 1.0, 0)
    """
    log = _check_log(log)
    rows, n = log.shape[:2]
    t = _check_series("t", t, rows)
    frame = _check_frame(frame, rows)
    radius = _check_radius(radius, n)
    edges = _check_edges(edges, n)
    band = _check_level("band", band)

    if method not in _METHODS:
        raise UnknownNameError("method", method, _METHODS)
    dense = n >= 2 and (method == "dense" or (method == "auto" and n <= DENSE_MAX_ROBOTS))

    # One compiled pass over the rows for everything read from the log (see _team_rows).
    acc = TeamAccumulator(rows, n, edges, pairs=dense)
    if clearance is not None:
        clearance = np.asarray(clearance, dtype=np.float64)
        if clearance.shape != (rows, n):
            raise ConfigError("clearance", clearance.shape, f"an array of shape ({rows}, {n})")
    acc.add(log, t, frame[:, _PSI], radius, clearance)
    separations = None
    if n >= 2 and not dense:
        separations = _scan_kdtree(log[:, :, _X : _Y + 1], radius)
    return acc.result(
        t, frame, diverged=diverged, diverged_at=diverged_at, band=band, threshold=threshold,
        separations=separations,
    )  # fmt: skip


class TeamAccumulator:
    """The team metrics of runs (:func:`team_metrics`), read from their logs a chunk of rows at
    a time, so that the logs need not be kept: what a sweep does while the kernel runs
    (:func:`formationlab.summaries.summarize_batch`, which fills these arrays for a batch of
    teams at once). The chunks change no bit of the result.

    Parameters
    ----------
    rows : int
        A run's rows, at most (a run that stops early gives fewer).
    n : int
        Robots per team.
    edges : numpy.ndarray
        ``(E, 2)`` the formation's edges (the teams share them).
    pairs : bool
        Scan the pairs of robots for separations and collisions (densely); without it
        ``min_separation_m`` is None and ``collisions`` 0 unless :meth:`result` is given them.
    teams : int, default 1
        Runs accumulated side by side (each array's first axis).

    Examples
    --------
    Two chunks give what the whole log gives:

    >>> t = np.linspace(0.0, 1.0, 4); frame = np.zeros((4, 9)); log = np.zeros((4, 2, 19))
    >>> log[:, 1, 0] = 2.0; log[:, 0, 5] = (1.0, 3.0, 2.0, 0.0)  # F of robot 1
    >>> radius, edges, psi = np.full(2, 0.5), np.array([[0, 1]]), frame[:, 6]
    >>> acc = TeamAccumulator(4, 2, edges, pairs=True)
    >>> acc.add(log[:3], t, psi, radius); acc.add(log[3:], t, psi, radius)
    >>> acc.result(t, frame) == team_metrics(t, log, frame, radius, edges)
    True
    """

    def __init__(self, rows: int, n: int, edges: np.ndarray, *, pairs: bool, teams: int = 1):
        b = int(teams)
        self.pairs = bool(pairs) and n >= 2
        self.edges = np.ascontiguousarray(edges, dtype=np.int64).reshape(-1, 2)
        self.rows = np.zeros(b, dtype=np.int64)  # rows read so far
        self.e = np.empty((b, rows))
        self.shape = np.full((b, rows), np.nan)
        self.heading = np.empty((b, rows))
        # the least gap of each row; summed in lanes (formationlab.lane_metrics), the run's new
        # least at the rows where it fell and NaN elsewhere: the same NaN-minimum
        self.gaps = np.full((b, rows), np.nan)
        self.turn = np.zeros((b, n))
        self.effort = np.zeros((b, n))
        self.last = np.zeros((b, n, len(LOG_COLUMNS)))
        self.peaks = np.full((b, 2), np.nan)
        self.counts = np.tile(np.array([-1, 0], dtype=np.int64), (b, 1))
        self.touching = np.zeros((b, n * (n - 1) // 2 if self.pairs else 0), dtype=np.bool_)
        self.closest = np.tile(np.array([0, 1], dtype=np.int64), (b, 1))
        self.world = np.zeros(b, dtype=np.bool_)  # clearances were given
        self.lowest_clearance = np.full(b, np.nan)
        self.world_collisions = np.zeros(b, dtype=np.int64)
        self.in_contact = np.zeros((b, n), dtype=np.bool_)  # with the world, at the last row

    def reserve(self, rows: int) -> None:
        """Room for ``rows`` rows per run (at least twice as much as before when it grows)."""
        have = self.e.shape[1]
        if rows <= have:
            return
        more = max(rows, 2 * have) - have
        for name in ("e", "shape", "heading", "gaps"):
            old = getattr(self, name)
            setattr(self, name, np.concatenate([old, np.full((old.shape[0], more), np.nan)], 1))

    def add(
        self,
        log: np.ndarray,
        t: np.ndarray,
        psi: np.ndarray,
        radius: np.ndarray,
        clearance: np.ndarray | None = None,
        team: int = 0,
    ) -> None:
        """The next rows of run ``team``: ``log`` ``(rows, N, 19)``, ``clearance`` ``(rows,
        N)`` (None: no world); ``t`` and ``psi`` the run's, for every row (indexed by row)."""
        b = team
        log = np.ascontiguousarray(log, dtype=np.float64)
        self.reserve(int(self.rows[b]) + len(log))
        _team_rows(
            log, len(log), self.rows[b], np.ascontiguousarray(t, dtype=np.float64),
            np.ascontiguousarray(psi, dtype=np.float64),
            np.ascontiguousarray(radius, dtype=np.float64), self.edges, self.pairs, self.e[b],
            self.shape[b], self.heading[b], self.gaps[b], self.turn[b], self.effort[b],
            self.last[b], self.peaks[b], self.counts[b], self.touching[b], self.closest[b],
        )  # fmt: skip
        self.rows[b] += len(log)
        if clearance is not None:
            self.world[b] = True
            lowest, events = _clearance_kernel(
                np.ascontiguousarray(clearance, dtype=np.float64), self.in_contact[b]
            )
            self.lowest_clearance[b] = np.fmin(self.lowest_clearance[b], lowest)
            self.world_collisions[b] += events

    def result(
        self,
        t: np.ndarray,
        frame: np.ndarray | None,
        *,
        team: int = 0,
        diverged: bool = False,
        diverged_at: float | None = None,
        band: float = 0.05,
        threshold: float = 1.0,
        path: np.ndarray | None = None,
        separations: tuple[np.ndarray, int] | None = None,
    ) -> dict[str, Any]:
        """The team metrics of the rows read of run ``team`` (:func:`team_metrics`'s dict);
        ``t`` and ``frame`` are the run's, ``path`` its :func:`reference_distance` if known
        (a prefix is the same: runs sharing a frame table share it; ``frame`` is then not
        read and may be None), ``separations`` the
        per-row gaps and collision events when the pairs were scanned otherwise (a KD-tree)."""
        b, rows = team, int(self.rows[team])
        t = t[:rows]
        collisions = int(self.counts[b, 1])
        gaps = self.gaps[b]
        if separations is not None:
            gaps, collisions = np.ascontiguousarray(separations[0], float), int(separations[1])
        first_bad = int(self.counts[b, 0])
        nonfinite = first_bad >= 0 or has_nonfinite(t)
        if diverged_at is None and nonfinite:
            diverged_at = float(t[first_bad]) if first_bad >= 0 else None
        path = reference_distance(t, frame[:rows]) if path is None else path[:rows]
        got = np.empty(11)
        _series_summary(
            self.e[b], self.shape[b], self.heading[b], gaps, self.turn[b], self.effort[b],
            np.ascontiguousarray(path, float), rows, float(band),
            _check_level("threshold", threshold), got,
        )  # fmt: skip
        settle = int(got[3])
        some_edges = self.edges.size > 0
        world = bool(self.world[b])
        return {
            "final_error_m": float(got[0]),
            "max_error_m": float(got[1]),
            "rms_error_m": float(got[2]),
            "settling_time_s": None if settle < 0 else float(t[settle]),
            "stable_distance_m": float(got[4]),
            "path_length_m": float(path[-1]),
            "diverged": bool(diverged) or nonfinite,
            "diverged_at_s": None if diverged_at is None else float(diverged_at),
            "final_shape_error_m": _none_if_nan(float(got[5])) if some_edges else None,
            "max_shape_error_m": _none_if_nan(float(got[6])) if some_edges else None,
            "heading_swing_rad": float(got[7]),
            "turn_accel_integral_rad_per_s": float(got[9]),
            "control_effort": float(got[10]),
            "peak_force_N": float(self.peaks[b, 0]),
            "peak_torque_Nm": float(self.peaks[b, 1]),
            "min_separation_m": _none_if_nan(float(got[8])),
            "collisions": collisions,
            "min_clearance_m": _none_if_nan(float(self.lowest_clearance[b])) if world else None,
            "world_collisions": int(self.world_collisions[b]) if world else 0,
            "n_robots": self.turn.shape[1],
            "duration_s": float(t[-1] - t[0]),
        }


def robot_metrics(
    t: np.ndarray, log: np.ndarray, frame: np.ndarray, *, band: float = 0.05
) -> list[dict[str, Any]]:
    """Per-robot metrics of one run, one dict per robot, robot 1 first.

    Parameters
    ----------
    t, log, frame : numpy.ndarray
        The logged arrays (see the module docstring).
    band : float, default 0.05
        Settling band in metres, applied to each robot's own error ``‖h̃_i‖``.

    Returns
    -------
    list of dict
        Keys, in this order: ``robot`` (1-based), ``final_error_m, max_error_m, rms_error_m,
        settling_time_s`` (of ``‖h̃_i‖``), ``heading_swing_rad`` (from the robot's own settling
        time on, all rows if never settled), ``peak_force_N, peak_torque_Nm, control_effort``.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 3); log = np.zeros((3, 2, 19)); log[:, 1, 9] = 1.0
    >>> [(m["robot"], m["final_error_m"], m["settling_time_s"])
    ...  for m in robot_metrics(t, log, np.zeros((3, 9)))]
    [(1, 0.0, 0.0), (2, 1.0, None)]
    """
    log = _check_log(log)
    t = _check_series("t", t, log.shape[0])
    frame = _check_frame(frame, log.shape[0])
    band = _check_level("band", band)

    err = robot_errors(log)
    settle = _settle_index(err <= band)
    swing = _swing_after(heading_error(log, frame), settle)
    with np.errstate(over="ignore", invalid="ignore"):
        rms = np.sqrt(_nanmean(err * err, axis=0))
    columns = {
        "final_error_m": err[-1],
        "max_error_m": _nanmax(err, axis=0),
        "rms_error_m": rms,
        "settling_time_s": np.where(settle >= 0, t[np.maximum(settle, 0)], np.nan),
        "heading_swing_rad": swing,
        "peak_force_N": _nanmax(np.abs(log[:, :, _F]), axis=0),
        "peak_torque_Nm": _nanmax(np.abs(log[:, :, _TAU]), axis=0),
        "control_effort": control_effort(t, log),
    }
    # tolist() turns whole columns into Python floats at once, NaN for "never settled".
    lists = {key: np.asarray(values, dtype=np.float64).tolist() for key, values in columns.items()}
    out = []
    for i in range(log.shape[1]):
        row: dict[str, Any] = {"robot": i + 1}
        row.update({key: values[i] for key, values in lists.items()})
        if settle[i] < 0:
            row["settling_time_s"] = None
        out.append(row)
    return out

"""The team metrics of runs in SIMD lanes, summed inside the lanes' kernel at each logged tick.

A sweep keeps of each run its team metrics, never its log (:mod:`formationlab.summaries`).
When its teams run side by side in lanes (:mod:`formationlab.lanes`), the metrics are added to
the runs' accumulators (:class:`~formationlab.metrics.TeamAccumulator`, with the clearance to the
world and the actuator saturation of :class:`~formationlab.summaries.RunningMetrics`) by the
kernel itself, from the values it holds for the tick, every lane at once: the log is neither
written nor read back. Reading it back cost a sweep about half as much again as the kernel
(docs/benchmarks.md).

The sums are those of :func:`~formationlab.metrics._team_rows` and the world clearance of
``summaries._accumulate_team``, bit for bit, and leave the accumulators as those leave them, so
that a run can go on in either (``tests/test_summaries.py``): the same formulas in the same order
per run. Two things differ in how, not in what:

- the minimum gap between two robots is pruned against the least gap of the run so far, not
  of the row (only the run's least is ever read: ``min_separation_m``). ``TeamAccumulator.gaps``
  holds, at the rows where that least fell, its new value (NaN elsewhere), so that its
  NaN-minimum is the same;
- a lane has no robot out of the formation: the lanes run no failures and no joins, and a
  desired point that is not finite makes the run diverge at that tick (whose inputs are not
  logged, NaN here as in the log).

The accumulators travel into the kernel team-major (:func:`team_sums`, :func:`shared_sums`)
and are grouped into lanes there like the state; :func:`store_sums` writes them back.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from formationlab.layout import (
    FR_PSI,
    LOG_BODY,
    LOG_DESIRED,
    LOG_F,
    LOG_HAND,
    LOG_NU,
    LOG_TAU,
    ST_ROWS,
    TI_FRAME,
)
from formationlab.metrics import _fmax, _fmin, _pairwise_sum, _remainder
from formationlab.world import point_distance

__all__ = ["beyond_box", "disc_clearance", "no_sums", "shared_sums", "store_sums", "team_sums"]

# the per-robot float sums (mf): turn integral, effort, and the previous logged row's turn
# rate, force and torque (NaN before the run's first row)
_TURN, _EFFORT, _OMEGA, _FORCE, _TORQUE = range(5)
# the per-run float sums (ml) and counts (mi)
_PEAK_F, _PEAK_TAU, _LEAST_GAP, _LEAST_CLEARANCE = range(4)
_FIRST_BAD, _COLLISIONS, _WORLD_COLLISIONS, _ON_LIMIT = range(4)


def team_sums(running: Any) -> tuple[np.ndarray, ...]:
    """The accumulators of ``running`` (a :class:`~formationlab.summaries.RunningMetrics`)
    that the lanes hold per lane, team-major: ``mf (B, 5, N)`` per-robot floats, ``radius (B,
    N)``, ``touching (B, pairs)`` and ``in_contact (B, N)`` flags, ``ml (B, 4)`` per-run floats,
    ``mi (B, 4)`` per-run counts (the names above).

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import prepare
    >>> from formationlab.summaries import RunningMetrics
    >>> teams = [prepare(fl.get_scenario("line-forward").with_seed(s)) for s in range(8)]
    >>> running = RunningMetrics(teams, rows=10)
    >>> [a.shape for a in team_sums(running)]  # 8 runs of 5 robots, 10 pairs
    [(8, 5, 5), (8, 5), (8, 10), (8, 5), (8, 4), (8, 4)]
    >>> bool(np.isnan(team_sums(running)[0][:, 2]).all())  # no row before the first
    True
    """
    a = running.acc
    started = (a.rows > 0)[:, None]
    mf = np.empty((len(a.rows), 5, running.n))
    mf[:, _TURN] = a.turn
    mf[:, _EFFORT] = a.effort
    for c, col in ((_OMEGA, LOG_BODY + 4), (_FORCE, LOG_F), (_TORQUE, LOG_TAU)):
        mf[:, c] = np.where(started, a.last[:, :, col], np.nan)
    ml = np.stack([a.peaks[:, 0], a.peaks[:, 1], running.least_gap(), a.lowest_clearance], 1)
    mi = np.stack([a.counts[:, 0], a.counts[:, 1], a.world_collisions,
                   np.zeros_like(a.world_collisions)], 1)  # fmt: skip
    return mf, running.radius, a.touching, a.in_contact, ml, mi


def shared_sums(running: Any, t: np.ndarray) -> tuple[Any, ...]:
    """What every lane group reads or writes team by team: the per-row outputs ``e, shape,
    heading, gaps (B, rows)`` and the last row ``last (B, N, 19)`` of the accumulators, the
    topology's ``edges``, the runs' logged times ``t`` and the worlds (``summaries._Worlds``).

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import prepare
    >>> from formationlab.summaries import RunningMetrics
    >>> running = RunningMetrics([prepare(fl.get_scenario("door-crossing"))], rows=4)
    >>> shared = shared_sums(running, np.arange(4) * 0.01)
    >>> len(shared), shared[0] is running.acc.e, shared[5].tolist()  # the ring's edges
    (14, True, [[0, 1], [0, 4], [1, 2], [2, 3], [3, 4]])
    """
    a, w = running.acc, running.world
    t = np.ascontiguousarray(t, dtype=np.float64)
    edges = np.array(a.edges, dtype=np.int64)  # writable: one compiled kernel, with or without
    return (a.e, a.shape, a.heading, a.gaps, a.last, edges, t, w.of, w.segment_ptr,
            w.segments, w.ringset_ptr, w.ring_ptr, w.ring_xy, w.box)  # fmt: skip


def store_sums(running: Any, mf: np.ndarray, touching: np.ndarray, in_contact: np.ndarray,
               ml: np.ndarray, mi: np.ndarray, status: np.ndarray) -> None:  # fmt: skip
    """Write back what :func:`team_sums` gave, summed by the kernel (team-major again), with
    the rows read: those the engine's ``status`` says were logged.

    Examples
    --------
    What the lanes' kernel does after summing (here nothing was summed: the same values
    back, and 3 rows read):

    >>> import formationlab as fl
    >>> from formationlab.layout import ST_ROWS
    >>> from formationlab.simulation import prepare
    >>> from formationlab.summaries import RunningMetrics
    >>> running = RunningMetrics([prepare(fl.get_scenario("line-forward"))], rows=4)
    >>> mf, _, touching, in_contact, ml, mi = team_sums(running)
    >>> status = np.zeros((1, 4)); status[0, ST_ROWS] = 3
    >>> store_sums(running, mf, touching, in_contact, ml, mi, status)
    >>> running.acc.rows.tolist(), running.acc.turn.tolist()
    ([3], [[0.0, 0.0, 0.0, 0.0, 0.0]])
    """
    a = running.acc
    a.turn[:] = mf[:, _TURN]
    a.effort[:] = mf[:, _EFFORT]
    a.touching[:] = touching
    a.in_contact[:] = in_contact
    a.peaks[:] = ml[:, :2]
    a.lowest_clearance[:] = ml[:, _LEAST_CLEARANCE]
    a.counts[:, 0] = mi[:, _FIRST_BAD]
    a.counts[:, 1] = mi[:, _COLLISIONS]
    a.world_collisions[:] = mi[:, _WORLD_COLLISIONS]
    running.on_limit += mi[:, _ON_LIMIT]
    a.rows[:] = status[:, ST_ROWS].astype(np.int64)
    running.keep_least_gap(ml[:, _LEAST_GAP])


def no_sums(groups: int) -> tuple[np.ndarray, ...]:
    """Grouped accumulators of no size, for a kernel call that sums nothing (the types of
    :func:`team_sums` grouped, so that the kernel is compiled once).

    Examples
    --------
    >>> [a.shape for a in no_sums(2)]
    [(2, 5, 0, 0), (2, 0, 0), (2, 0, 0), (2, 0, 0), (2, 4, 0), (2, 4, 0)]
    """
    return (np.empty((groups, 5, 0, 0)), np.empty((groups, 0, 0)),
            np.empty((groups, 0, 0), dtype=np.bool_), np.empty((groups, 0, 0), dtype=np.bool_),
            np.empty((groups, 4, 0)), np.empty((groups, 4, 0), dtype=np.int64))  # fmt: skip


def no_shared() -> tuple[Any, ...]:
    """:func:`shared_sums` of no size."""
    f1, f2 = np.empty(0), np.empty((0, 0))
    i1, i2 = np.empty(0, dtype=np.int64), np.empty((0, 0), dtype=np.int64)
    return (f2, f2, f2, f2, np.empty((0, 0, 0)), i2, f1, i1, i1, np.empty((0, 4)), i1, i1,
            np.empty((0, 2)), np.empty((0, 4)))  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def beyond_box(x, y, r, x0, x1, y0, y1, best):
    """Whether a disc is farther from a world's bounding box ``(x0, x1, y0, y1)`` than the
    least clearance ``best`` so far (NaN: none, then never) and than touching, with a margin
    for rounding: its clearance cannot lower ``best`` nor be a contact.

    Examples
    --------
    >>> beyond_box(5.0, 0.0, 0.5, -1.0, 1.0, -1.0, 1.0, 1.0), beyond_box(2.0, 0.0, 0.5, -1.0,
    ...                                                                   1.0, -1.0, 1.0, 1.0)
    (True, False)
    """
    dx = max(x0 - x, x - x1, 0.0)
    dy = max(y0 - y, y - y1, 0.0)
    reach = max(best, 0.0) + r
    return (best == best) & (reach >= 0.0) & ((dx * dx + dy * dy) * (1.0 - 1e-9) > reach * reach)


@nb.njit(cache=True, inline="always", error_model="numpy")
def disc_clearance(x, y, r, box, best, was_touching, segments, ring_xy, ring_ptr):
    """One disc's clearance to a world, for the least clearance ``best`` so far (NaN: none)
    and the contact rule of the metrics: returns the least clearance, whether the disc touches
    the world and whether that contact starts here. A disc farther from the world's bounding
    box ``(x0, x1, y0, y1)`` than ``best`` (and than touching) changes neither: its exact
    clearance, at least that far (to rounding: the margin), is not computed. Most rows of a
    run are far.

    Examples
    --------
    A 2 m box at the origin, a disc of 0.5 m at 3 m from its centre (2 m from its side):

    >>> from formationlab.world import World, compile_world, geometry_arrays
    >>> world = World.model_validate({"obstacles": [{"name": "b", "center": [0, 0],
    ...                                              "size": [2, 2]}]})
    >>> seg, xy, ptr = geometry_arrays(compile_world(world))
    >>> box = np.array([-1.0, 1.0, -1.0, 1.0])
    >>> disc_clearance(3.0, 0.0, 0.5, box, np.nan, False, seg, xy, ptr)
    (1.5, False, False)
    >>> disc_clearance(3.0, 0.0, 0.5, box, 0.2, False, seg, xy, ptr)  # farther than 0.2 m
    (0.2, False, False)
    >>> disc_clearance(1.2, 0.0, 0.5, box, 0.2, False, seg, xy, ptr)  # touching: it starts
    (-0.30000000000000004, True, True)
    """
    if beyond_box(x, y, r, box[0], box[1], box[2], box[3], best):
        return best, False, False
    c = point_distance(x, y, segments, ring_xy, ring_ptr) - r
    touch = c < 0.0
    return _fmin(best, c), touch, touch and not was_touching


# per lane scratch rows of state_sums (lane_f)
_PSI_ROW, _SWING, _SHAPE, _X0, _X1, _Y0, _Y1, _E = range(8)
#: Rows of the per-lane scratch ``lane_f`` of :func:`state_sums` (``lane_b``: 2).
LANE_SCRATCH = 8


@nb.njit(cache=True, inline="always", error_model="numpy")
def _every_lane(rowing):
    """Whether every lane adds this row or is padding (``rowing`` 1 or -1): the sums then
    need no mask (a padding lane's sums are never kept, nor written to the runs' series)."""
    every = True
    for q in range(rowing.shape[0]):
        every = every & ((rowing[q] == 1) | (rowing[q] == -1))
    return every


# called, not inlined, once a group and logged tick: compiled once, not into each law's runner
@nb.njit(cache=True, error_model="numpy")
def state_sums(kr, final, rowing, lanes, st, hand, ref, err, err2, frames, team_int,
               frame_step, mf, radius, touching, in_contact, ml, mi, bad, need, scratch,
               lane_f, lane_b, shared):  # fmt: skip
    """Row ``kr`` of the lanes with ``rowing`` > 0 (2: the run diverged at this tick; -1: a
    padding lane): what the state, hand points and references of the tick give (before the
    law moves the state on). ``final``: the call's last logged row, whose values the
    accumulators keep.

    Every formula runs every lane at once where it can (loops over the lanes of one robot,
    which LLVM vectorises: without a branch, and without a mask when every lane adds the row,
    the common case); what rarely happens runs lane by lane after it: an angle outside the
    heading wrap's fast path, a disc near the world, a pair that may touch or come closer
    than the run has been."""
    if _every_lane(rowing):  # the same code, its masks constant (LLVM drops them)
        _state_sums(True, kr, final, rowing, lanes, st, hand, ref, err, err2, frames,
                    team_int, frame_step, mf, radius, touching, in_contact, ml, mi, bad, need,
                    scratch, lane_f, lane_b, shared)  # fmt: skip
    else:
        _state_sums(False, kr, final, rowing, lanes, st, hand, ref, err, err2, frames,
                    team_int, frame_step, mf, radius, touching, in_contact, ml, mi, bad, need,
                    scratch, lane_f, lane_b, shared)  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def _state_sums(every, kr, final, rowing, lanes, st, hand, ref, err, err2, frames, team_int,
                frame_step, mf, radius, touching, in_contact, ml, mi, bad, need, scratch,
                lane_f, lane_b, shared):  # fmt: skip
    """:func:`state_sums`, ``every`` lane adding the row or not (then masked)."""
    e_out, shape_out, heading_out, gaps_out = shared[0], shared[1], shared[2], shared[3]
    last = shared[4]
    edges, world_of, segment_ptr, segments = shared[5], shared[7], shared[8], shared[9]
    ringset_ptr, ring_ptr, ring_xy, box = shared[10], shared[11], shared[12], shared[13]
    n, width = st.shape[1], st.shape[2]
    n_edges = edges.shape[0]
    pi, two_pi = np.pi, 2.0 * np.pi
    slow, in_world = lane_b[0], lane_b[1]
    # lane by lane: the frame's heading, the world's bounding box
    for q in range(width):
        b = lanes[q]
        lane_f[_PSI_ROW, q] = frames[team_int[b, TI_FRAME], frame_step, FR_PSI]
        lane_f[_SWING, q] = np.nan
        lane_f[_SHAPE, q] = 0.0
        w = world_of[b]
        in_world[q] = (every | (rowing[q] > 0)) & (w >= 0)
        slow[q] = False
        for c in range(4):
            lane_f[_X0 + c, q] = box[max(w, 0), c] if w >= 0 else 0.0
    # per robot, every lane at once: the turn integral, the finite check, the heading swing
    # (bitwise & and |: `and`, `or` are branches, which keep LLVM from vectorising)
    for i in range(n):
        for q in range(width):
            on = every | (rowing[q] > 0)
            w = st[4, i, q]
            dw = abs(w - mf[_OMEGA, i, q])  # NaN before the run's first row
            mf[_TURN, i, q] += dw if (on & (kr > 0) & (dw == dw)) else 0.0
            mf[_OMEGA, i, q] = w if on else mf[_OMEGA, i, q]
            # x - x is 0 for a finite x, NaN for ±inf and NaN: one test for the fifteen
            z = 0.0
            for c in range(5):
                z += st[c, i, q] - st[c, i, q]
            for c in range(4):
                z += hand[c, i, q] - hand[c, i, q]
            for c in range(6):
                z += ref[c, i, q] - ref[c, i, q]
            bad[q] = bad[q] | (on & (z != 0.0))
            # metrics._remainder's fast path (0 < a < 2π: a itself); the others lane by lane
            a = pi - (st[2, i, q] - lane_f[_PSI_ROW, q])
            fast = (a > 0.0) & (a < two_pi)
            swing = lane_f[_SWING, q]
            lane_f[_SWING, q] = _fmax(swing, abs(pi - a)) if (on & fast) else swing
            slow[q] = slow[q] | (on & (not fast))
    for q in range(width):
        if slow[q]:  # the whole swing again, exactly (fmax: any order)
            swing = np.nan
            for i in range(n):
                wrapped = pi - _remainder(pi - (st[2, i, q] - lane_f[_PSI_ROW, q]), two_pi)
                swing = _fmax(swing, abs(wrapped))
            lane_f[_SWING, q] = swing
    # the shape error over the topology's edges (NumPy's pairwise sum is the sum in order
    # below 8 terms; with more, lane by lane)
    if 0 < n_edges < 8:
        for m in range(n_edges):
            u, v = edges[m, 0], edges[m, 1]
            for q in range(width):
                dx = err[0, u, q] - err[0, v, q]
                dy = err[1, u, q] - err[1, v, q]
                lane_f[_SHAPE, q] += dx * dx + dy * dy
    # the world: a disc far from a world's bounding box is ruled out every lane at once
    # (disc_clearance's test), the others are measured lane by lane
    for i in range(n):
        some = False
        for q in range(width):
            far = beyond_box(
                st[0, i, q], st[1, i, q], radius[i, q], lane_f[_X0, q], lane_f[_X1, q],
                lane_f[_Y0, q], lane_f[_Y1, q], ml[_LEAST_CLEARANCE, q],
            )  # fmt: skip
            on = in_world[q]
            in_contact[i, q] = in_contact[i, q] & (not (on & far))
            need[q] = on & (not far)
            some = some | need[q]
        if some:
            for q in range(width):
                if not need[q]:
                    continue
                w = world_of[lanes[q]]
                best, touch, starts = disc_clearance(
                    st[0, i, q], st[1, i, q], radius[i, q], box[w], ml[_LEAST_CLEARANCE, q],
                    in_contact[i, q], segments[segment_ptr[w] : segment_ptr[w + 1]], ring_xy,
                    ring_ptr[ringset_ptr[w] : ringset_ptr[w + 1] + 1],
                )  # fmt: skip
                ml[_LEAST_CLEARANCE, q] = best
                in_contact[i, q] = touch
                mi[_WORLD_COLLISIONS, q] += starts
    # the row's errors, every lane at once, into the runs' series lane by lane; the last row
    if n < 8:  # NumPy's pairwise sum is then the sum in order, as err2 was summed
        for q in range(width):
            lane_f[_E, q] = math.sqrt(err2[q] / n)
    if 0 < n_edges < 8:
        for q in range(width):
            lane_f[_SHAPE, q] = math.sqrt(lane_f[_SHAPE, q] / n_edges)
    for q in range(width):
        if rowing[q] <= 0:
            continue
        b = lanes[q]
        if n >= 8:
            for i in range(n):
                scratch[i] = err[0, i, q] * err[0, i, q] + err[1, i, q] * err[1, i, q]
            lane_f[_E, q] = math.sqrt(_pairwise_sum(scratch, n) / n)
        e_out[b, kr] = lane_f[_E, q]
        if n_edges >= 8:
            for m in range(n_edges):
                u, v = edges[m, 0], edges[m, 1]
                dx = err[0, u, q] - err[0, v, q]
                dy = err[1, u, q] - err[1, v, q]
                scratch[m] = dx * dx + dy * dy
            lane_f[_SHAPE, q] = math.sqrt(_pairwise_sum(scratch, n_edges) / n_edges)
        if n_edges > 0:
            shape_out[b, kr] = lane_f[_SHAPE, q]
        heading_out[b, kr] = lane_f[_SWING, q]
        if final or rowing[q] == 2:
            for i in range(n):
                for c in range(5):
                    last[b, i, LOG_BODY + c] = st[c, i, q]
                for c in range(4):
                    last[b, i, LOG_HAND + c] = hand[c, i, q]
                for c in range(6):
                    last[b, i, LOG_DESIRED + c] = ref[c, i, q]
    # the pairs: the squares of the distances rule out, every lane at once, the pairs that
    # can neither touch nor come closer than the run's least gap so far (the margin of
    # metrics._row_pairs); libm's hypot for the others, lane by lane
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            some = False
            for q in range(width):
                dx = st[0, i, q] - st[0, j, q]
                dy = st[1, i, q] - st[1, j, q]
                reach = radius[i, q] + radius[j, q]
                d2 = dx * dx + dy * dy
                far = ml[_LEAST_GAP, q] + reach
                out = (
                    (d2 > 1e-200)
                    & (d2 < 1e200)
                    & (far > 0.0)
                    & (d2 > (far * far) * (1.0 + 1e-13))
                    & (d2 > (reach * reach) * (1.0 + 1e-13))
                )
                on = every | (rowing[q] > 0)
                touching[p, q] = touching[p, q] & (not (on & out))
                need[q] = on & (not out)
                some = some | need[q]
            if some:
                for q in range(width):
                    if not need[q] or rowing[q] <= 0:  # (a padding lane writes no series)
                        continue
                    gap = math.hypot(st[0, i, q] - st[0, j, q], st[1, i, q] - st[1, j, q]) - (
                        radius[i, q] + radius[j, q]
                    )
                    least = ml[_LEAST_GAP, q]
                    if gap < least or least != least:
                        ml[_LEAST_GAP, q] = gap
                        gaps_out[lanes[q], kr] = gap
                    touch = gap < 0.0
                    if touch and not touching[p, q]:
                        mi[_COLLISIONS, q] += 1
                    touching[p, q] = touch
            p += 1


# called, not inlined, once a group and logged tick: compiled once, not into each law's runner
@nb.njit(cache=True, error_model="numpy")
def input_sums(kr, final, rowing, lanes, u, nu, fmax, tmax, mf, ml, mi, bad, shared):
    """Row ``kr`` of the lanes with ``rowing`` > 0, its inputs (force, torque, ν: NaN in a
    lane that diverged at this tick, which ran no law): effort, peaks, saturation, then the
    row's finite check (with :func:`state_sums`'s part)."""
    if _every_lane(rowing):  # (as state_sums)
        _input_sums(True, kr, final, rowing, lanes, u, nu, fmax, tmax, mf, ml, mi, bad, shared)
    else:
        _input_sums(False, kr, final, rowing, lanes, u, nu, fmax, tmax, mf, ml, mi, bad, shared)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _input_sums(every, kr, final, rowing, lanes, u, nu, fmax, tmax, mf, ml, mi, bad, shared):
    """:func:`input_sums`, ``every`` lane adding the row or not (then masked)."""
    last, t = shared[4], shared[6]
    n, width = u.shape[1], u.shape[2]
    # the previous row's work is known once this row's time is (never for the run's last row)
    dt = t[kr] - t[kr - 1] if kr > 0 else 0.0
    nan = np.nan
    for i in range(n):
        for q in range(width):
            on = every | (rowing[q] > 0)
            stopped = (not every) & (rowing[q] == 2)
            f = nan if stopped else u[0, i, q]
            tau = nan if stopped else u[1, i, q]
            nx = nan if stopped else nu[0, i, q]
            ny = nan if stopped else nu[1, i, q]
            f0, tau0 = mf[_FORCE, i, q], mf[_TORQUE, i, q]
            work = (f0 * f0 + tau0 * tau0) * dt
            mf[_EFFORT, i, q] += work if (on & (kr > 0) & (work == work)) else 0.0
            mf[_FORCE, i, q] = f if on else f0
            mf[_TORQUE, i, q] = tau if on else tau0
            peak_f, peak_tau = ml[_PEAK_F, q], ml[_PEAK_TAU, q]
            ml[_PEAK_F, q] = _fmax(peak_f, abs(f)) if on else peak_f
            ml[_PEAK_TAU, q] = _fmax(peak_tau, abs(tau)) if on else peak_tau
            # on an actuator limit: the unicycle's saturation (models.unicycle.on_limit)
            fl, tl = fmax[i, q], tmax[i, q]
            cut = (math.isfinite(fl) & (abs(f) >= fl * (1.0 - 1e-12))) | (
                math.isfinite(tl) & (abs(tau) >= tl * (1.0 - 1e-12))
            )
            mi[_ON_LIMIT, q] += 1 if (on & cut) else 0
            z = (f - f) + (tau - tau) + (nx - nx) + (ny - ny)  # 0 only when all four are finite
            bad[q] = bad[q] | (on & (z != 0.0))
    for q in range(width):
        if rowing[q] <= 0:
            continue
        if bad[q] and mi[_FIRST_BAD, q] < 0:
            mi[_FIRST_BAD, q] = kr
        bad[q] = False
        if final or rowing[q] == 2:
            b = lanes[q]
            stopped = rowing[q] == 2
            for i in range(n):
                last[b, i, LOG_F] = nan if stopped else u[0, i, q]
                last[b, i, LOG_TAU] = nan if stopped else u[1, i, q]
                last[b, i, LOG_NU] = nan if stopped else nu[0, i, q]
                last[b, i, LOG_NU + 1] = nan if stopped else nu[1, i, q]

"""Run summaries without the log: what a sweep keeps of each run, accumulated while it runs.

A sweep's row needs a run's team metrics, its first and last logged rows and its flags, never
its log. A batch whose teams run side by side in lanes (:mod:`formationlab.lanes`, the common
sweep) runs whole in one kernel call that adds every logged tick to the runs' accumulators
itself (:mod:`formationlab.lane_metrics`): no log is written. Any other batch
:func:`summarize_batch` runs through the kernel in time chunks of about
:data:`CHUNK_ROBOT_ROWS` logged robot-rows into one buffer it reuses, and after each chunk
hands every team's rows to its accumulators (:class:`~formationlab.metrics.TeamAccumulator`,
with the clearances to the world and the actuator saturation), teams in parallel. A shard of
125 door crossings then holds 30 MB of log instead of 0.9 GB: the kernel writes into memory it
has written before rather than faulting in fresh pages, and the accumulators read it from the
cache (docs/benchmarks.md).

The summaries are the whole-log path's numbers bit for bit (``tests/test_summaries.py``): each
metric is summed in the order one pass over all the rows takes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from formationlab.compiled import CompiledScenario
from formationlab.engine import kernel_for, log_rows, run_engine, start_carry
from formationlab.errors import ConfigError
from formationlab.lane_metrics import disc_clearance
from formationlab.layout import FRAME_COLUMNS, LOG_BODY, N_LOG, TI_FRAME
from formationlab.metrics import (
    DENSE_MAX_ROBOTS,
    TeamAccumulator,
    _team_rows,
    reference_distance,
)
from formationlab.result import saturated_rows
from formationlab.simulation import (
    _logged_frame,
    engine_inputs,
    prepare,
    simulate_batch,
    to_scenario,
)
from formationlab.world import geometry_arrays

__all__ = ["CHUNK_ROBOT_ROWS", "RunSummary", "RunningMetrics", "summarize_batch"]

#: Logged robot-rows per kernel call (all teams): large enough that a call's fixed cost and
#: starting the threads are small next to it, small enough that the chunk's log (30 MB)
#: stays in the processor's last-level cache while the accumulators read it.
CHUNK_ROBOT_ROWS = 200_000
#: Chunks with fewer robot-rows than this are accumulated on one thread.
PARALLEL_ROBOT_ROWS = 20_000

_PSI = FRAME_COLUMNS.index("psi")
LOG_X, LOG_Y = LOG_BODY, LOG_BODY + 1  # the robot's centre, what its clearance is measured at


@dataclass(frozen=True)
class RunSummary:
    """What a sweep keeps of a run (:func:`summarize_batch`): its team metrics, the formation
    error at its first and last logged rows, and the engine's flags.

    Examples
    --------
    >>> import formationlab as fl
    >>> sc = fl.get_scenario("door-crossing").with_overrides({"integration.duration": 2.0})
    >>> summary, = summarize_batch([sc], chunk_rows=50)
    >>> summary.team_metrics() == fl.simulate(sc).team_metrics()
    True
    """

    team: CompiledScenario
    metrics: dict[str, Any]
    end_errors: tuple[float, float]
    diverged: bool
    diverged_at: float | None
    switch_times: list[float | None]

    def team_metrics(self) -> dict[str, Any]:
        """As :meth:`SimulationResult.team_metrics
        <formationlab.result.SimulationResult.team_metrics>` of the same run (a copy)."""
        return dict(self.metrics)


def summarize_batch(scenarios: Sequence[Any], chunk_rows: int | None = None) -> list[Any]:
    """Run the scenarios and summarise each, in input order, without keeping a log.

    Runs that share a kernel call are run together in time chunks. A run
    the summary cannot follow chunk by chunk — timed events or failures (a run of its own),
    more than :data:`~formationlab.metrics.DENSE_MAX_ROBOTS` robots (separations by KD-tree
    over the whole log) — comes back as the :class:`~formationlab.simulation.TeamRun` of
    ``simulate_batch(..., raw=True)``, which answers ``team_metrics()`` the same way.

    Parameters
    ----------
    scenarios : sequence
        Scenarios, compiled scenarios, catalogue names or files.
    chunk_rows : int, optional
        Logged rows per kernel call (≥ 1; default: :data:`CHUNK_ROBOT_ROWS` robot-rows over
        the teams); the summaries do not depend on it.

    Returns
    -------
    list of RunSummary or TeamRun

    Examples
    --------
    >>> import formationlab as fl
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 2.0})
    >>> both = [sc, sc.with_overrides({"law.kf": 3.0})]
    >>> a, b = summarize_batch(both, chunk_rows=30)  # seven kernel calls of 30 rows or fewer
    >>> [a.team_metrics(), b.team_metrics()] == [r.team_metrics() for r in simulate_batch(both)]
    True
    >>> a.diverged, a.end_errors[1] < a.end_errors[0]  # the error fell from start to end
    (False, True)
    """
    counted = isinstance(chunk_rows, int) and not isinstance(chunk_rows, bool)  # True is no size
    if chunk_rows is not None and not (counted and chunk_rows >= 1):
        raise ConfigError("chunk_rows", chunk_rows, "an integer ≥ 1 (or None)")
    teams = [s if isinstance(s, CompiledScenario) else prepare(to_scenario(s)) for s in scenarios]
    out: list[Any] = [None] * len(teams)
    whole, groups = [], {}
    for k, team in enumerate(teams):
        if team.segments or team.failures is not None or team.n_robots > DENSE_MAX_ROBOTS:
            whole.append(k)
        else:
            groups.setdefault(team.batch_key(), []).append(k)
    for members in groups.values():
        for k, summary in zip(members, _summarize_group([teams[k] for k in members], chunk_rows),
                              strict=True):  # fmt: skip
            out[k] = summary
    missing = [k for k, summary in enumerate(out) if summary is None]  # whole, or no row at all
    for k, run in zip(missing, simulate_batch([teams[k] for k in missing], raw=True), strict=True):
        out[k] = run
    return out


def _summarize_group(teams: list[CompiledScenario], chunk_rows: int | None) -> list[Any]:
    """The summaries of teams that share a kernel call (None for a team that logged no row:
    the caller runs it whole)."""
    inputs = engine_inputs(teams)
    g = teams[0].timing
    n_teams, n = len(teams), teams[0].n_robots
    total_rows = inputs.n_rows
    row_steps = np.arange(total_rows) * g.log_every * g.steps_per_tick
    t = row_steps * g.dt
    frame_of = inputs.team_int[:, TI_FRAME].astype(np.int64)
    frames = {f: _logged_frame(inputs.frames[f], row_steps) for f in np.unique(frame_of)}
    paths = {f: reference_distance(t, frame) for f, frame in frames.items()}
    psi = np.zeros((int(frame_of.max()) + 1, total_rows))
    for f, frame in frames.items():
        psi[f] = frame[:, _PSI]
    running = RunningMetrics(teams, total_rows)

    carry = start_carry(inputs)
    end = inputs.n_ticks + 1
    # teams side by side in lanes add their rows to the metrics in the kernel: no log
    in_lanes = kernel_for(inputs, carry) == "lanes"
    if chunk_rows is None:  # with no log, the lanes run the whole run in one call
        chunk_rows = total_rows if in_lanes else max(1, CHUNK_ROBOT_ROWS // (n_teams * n))
    ticks = chunk_rows * g.log_every  # a chunk starts on a logged tick
    rows = 0 if in_lanes else min(chunk_rows, total_rows)
    buffer = np.empty((n_teams, rows, n, N_LOG))
    while carry.tick < end:
        if in_lanes:
            out = run_engine(inputs, buffer, carry=carry, ticks=ticks, advance_carry=True,
                             sums=running, t=t)  # fmt: skip
            continue
        r0, r1 = log_rows(carry.tick, min(end, carry.tick + ticks), g.log_every)
        if r1 - r0 != buffer.shape[1]:  # the last chunk (the kernel takes whole arrays)
            buffer = np.empty((n_teams, r1 - r0, n, N_LOG))
        out = run_engine(inputs, buffer, carry=carry, ticks=ticks, advance_carry=True)
        # a team that diverged stopped logging
        valid = np.clip(np.minimum(r1, out.rows) - r0, 0, r1 - r0).astype(np.int64)
        running.add(buffer, valid, r0, t, psi, frame_of)
    # the formation error at the first and the last row logged
    last = np.maximum(running.acc.rows - 1, 0)
    errors = np.stack([running.acc.e[:, 0], running.acc.e[np.arange(n_teams), last]], 1)

    summaries: list[Any] = []
    for b, team in enumerate(teams):
        if running.acc.rows[b] == 0:
            summaries.append(None)
            continue
        diverged = bool(out.diverged[b])
        diverged_at = float(out.diverged_at[b]) if diverged else None
        f = int(frame_of[b])
        n_switch = len(team.scenario.plan)
        metrics = running.team_metrics(b, t, frames[f], diverged=diverged,
                                       diverged_at=diverged_at, path=paths[f])  # fmt: skip
        summaries.append(
            RunSummary(
                team=team,
                metrics=metrics,
                end_errors=(float(errors[b, 0]), float(errors[b, 1])),
                diverged=diverged,
                diverged_at=diverged_at,
                switch_times=[
                    None if np.isnan(x) else float(x) for x in out.fire_time[b, :n_switch]
                ],
            )
        )
    return summaries


class RunningMetrics:
    """The team metrics of runs that share a kernel call, read a chunk of logged rows at a
    time: :class:`~formationlab.metrics.TeamAccumulator`, with the clearances to the world
    and the actuator saturation. What a sweep keeps of its runs (:func:`summarize_batch`) and
    what a live session shows while it runs (:meth:`Session.team_metrics
    <formationlab.session.Session.team_metrics>`): each costs the rows it is given, not the
    run so far, and gives the whole log's :meth:`SimulationResult.team_metrics
    <formationlab.result.SimulationResult.team_metrics>` bit for bit.

    Parameters
    ----------
    teams : list of CompiledScenario
        Teams with one batch key (robots, topology, robot model).
    rows : int
        Rows per run to make room for (:meth:`add` makes more as they come).

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import prepare
    >>> run = fl.simulate("line-forward", integration__duration=1.0)
    >>> running = RunningMetrics([prepare(fl.get_scenario("line-forward"))], rows=10)
    >>> psi = run.frame[None, :, 6]  # per frame table: the heading at each row
    >>> for r0 in range(0, run.n_rows, 40):  # three chunks of at most 40 rows
    ...     chunk = run.log[r0 : r0 + 40]
    ...     running.add(chunk[None], np.array([len(chunk)]), r0, run.t, psi, np.zeros(1, int))
    >>> running.team_metrics(0, run.t, run.frame) == run.team_metrics()
    True
    """

    def __init__(self, teams: Sequence[CompiledScenario], rows: int):
        self.teams = list(teams)
        self.n = n = self.teams[0].n_robots
        self.acc = TeamAccumulator(rows, n, self.teams[0].topology.edges(), pairs=True,
                                   teams=len(self.teams))  # fmt: skip
        self.world = _Worlds(self.teams)
        self.acc.world[:] = self.world.of >= 0
        self.radius = np.stack([team.radius for team in self.teams]).astype(np.float64)
        model = self.teams[0].model
        self.on_limit = np.zeros(len(self.teams), dtype=np.int64)  # robot-rows on a limit
        self.saturation = None if model.saturation is None else _Saturation(model, self.teams)
        # each run's least gap between two robots in its first _gap_rows rows (lane_metrics)
        self._least_gap = np.full(len(self.teams), np.nan)
        self._gap_rows = np.zeros(len(self.teams), dtype=np.int64)

    def least_gap(self) -> np.ndarray:
        """Each run's least gap between two robots in the rows read (NaN: none yet)."""
        a = self.acc
        for b in np.flatnonzero(a.rows > self._gap_rows):
            more = np.fmin.reduce(a.gaps[b, self._gap_rows[b] : a.rows[b]])
            self._least_gap[b] = np.fmin(self._least_gap[b], more)
        self._gap_rows = a.rows.copy()
        return self._least_gap.copy()

    def keep_least_gap(self, least: np.ndarray) -> None:
        """The runs' least gaps in the rows read, as summed in the lanes' kernel."""
        self._least_gap[:] = least
        self._gap_rows = self.acc.rows.copy()

    def add(self, buffer: np.ndarray, valid: np.ndarray, r0: int, t: np.ndarray,
            psi: np.ndarray, frame_of: np.ndarray,
            robot_par: np.ndarray | None = None) -> None:  # fmt: skip
        """Rows ``r0 …`` of every run: ``buffer (B, rows, N, N_LOG)``, of which ``valid[b]``
        rows are run b's (one that diverged stopped logging); ``t`` the runs' times and
        ``psi[f]`` frame table f's heading, by row (as far as this chunk at least), and
        ``frame_of[b]`` run b's frame table. ``robot_par``: one run's packed robot parameters
        in force for these rows, when they are no longer its scenario's (a live session's
        limits changed)."""
        a = self.acc
        a.reserve(r0 + buffer.shape[1])
        w = self.world
        many = len(self.teams) > 1 and valid.sum() * self.n >= PARALLEL_ROBOT_ROWS
        accumulate = _accumulate_parallel if many else _accumulate_serial
        accumulate(
            buffer, valid, r0, t, psi, frame_of, self.radius, a.edges, a.pairs, a.e, a.shape,
            a.heading, a.gaps, a.turn, a.effort, a.last, a.peaks, a.counts, a.touching,
            a.closest, w.of, w.segment_ptr, w.segments, w.ringset_ptr, w.ring_ptr, w.ring_xy,
            w.box, a.lowest_clearance, a.in_contact, a.world_collisions,
        )  # fmt: skip
        a.rows += valid
        if self.saturation is None:
            return
        if robot_par is None:
            self.on_limit += self.saturation.counts(buffer, valid)
        else:
            cut = saturated_rows(self.saturation.model, robot_par, buffer[0, : valid[0]])
            self.on_limit[0] += np.count_nonzero(cut)

    def team_metrics(self, b: int, t: np.ndarray, frame: np.ndarray | None, *,
                     diverged: bool = False,
                     diverged_at: float | None = None,
                     path: np.ndarray | None = None) -> dict[str, Any]:  # fmt: skip
        """Run b's team metrics so far, with its own thresholds; ``t`` and ``frame`` the
        run's logged times and frame rows (at least as far as read), ``path`` their
        :func:`~formationlab.metrics.reference_distance` if known (``frame`` is then not
        read)."""
        own = self.teams[b].thresholds
        metrics = self.acc.result(
            t, frame, team=b, diverged=diverged, diverged_at=diverged_at,
            band=own.settle_band, threshold=own.stable_threshold, path=path,
        )  # fmt: skip
        rows = int(self.acc.rows[b])
        metrics["saturated_fraction"] = (
            None if self.saturation is None else float(self.on_limit[b] / (rows * self.n))
        )
        return metrics


class _Saturation:
    """The robot-rows of each chunk whose logged command sat on an actuator limit, per team.
    ``model.saturation`` is written for one team's arrays: the teams with the same parameters
    (grouped once) and every row of the chunk valid go through it together, as one long run."""

    def __init__(self, model: Any, teams: list[CompiledScenario]):
        self.model = model
        groups: dict[bytes, list[int]] = {}
        for b, team in enumerate(teams):
            groups.setdefault(team.robot_par.tobytes(), []).append(b)
        self.groups = [np.array(members) for members in groups.values()]
        self.par = [teams[members[0]].robot_par for members in groups.values()]
        self.teams = teams

    def counts(self, buffer: np.ndarray, valid: np.ndarray) -> np.ndarray:
        counts = np.zeros(len(self.teams), dtype=np.int64)
        rows = buffer.shape[1]
        for members, par in zip(self.groups, self.par, strict=True):
            full = members[valid[members] == rows]
            if full.size == 0:
                continue
            block = buffer if full.size == buffer.shape[0] else buffer[full]
            cut = saturated_rows(self.model, par, block.reshape(-1, *block.shape[2:]))
            counts[full] = np.count_nonzero(cut.reshape(full.size, -1), axis=1)
        for b in np.flatnonzero((valid > 0) & (valid < rows)):  # a team that stopped
            cut = saturated_rows(self.model, self.teams[b].robot_par, buffer[b, : valid[b]])
            counts[b] = np.count_nonzero(cut)
        return counts


class _Worlds:
    """The teams' worlds as the arrays :func:`~formationlab.world.point_distance` reads, each
    distinct world once: team b's is world ``of[b]`` (-1: none), whose segments are
    ``segments[segment_ptr[w] : segment_ptr[w + 1]]`` and whose rings start at
    ``ring_ptr[ringset_ptr[w] : ringset_ptr[w + 1] + 1]`` in ``ring_xy``."""

    def __init__(self, teams: list[CompiledScenario]):
        index: dict[int, int] = {}
        segments, ring_xy, ring_ptr = [np.empty((0, 4))], [np.empty((0, 2))], [0]
        segment_ptr, ringset_ptr = [0], [0]
        self.of = np.full(len(teams), -1, dtype=np.int64)
        for b, team in enumerate(teams):
            geometry = team.geometry
            if geometry.empty:
                continue
            if id(geometry) not in index:
                index[id(geometry)] = len(index)
                seg, xy, ptr = geometry_arrays(geometry)
                segments.append(seg)
                segment_ptr.append(segment_ptr[-1] + len(seg))
                ring_ptr.extend((ptr[1:] + ring_ptr[-1]).tolist())
                ring_xy.append(xy)
                ringset_ptr.append(len(ring_ptr) - 1)
            self.of[b] = index[id(geometry)]
        self.segments = np.ascontiguousarray(np.concatenate(segments))
        self.ring_xy = np.ascontiguousarray(np.concatenate(ring_xy))
        self.ring_ptr = np.array(ring_ptr, dtype=np.int64)
        self.segment_ptr = np.array(segment_ptr, dtype=np.int64)
        self.ringset_ptr = np.array(ringset_ptr, dtype=np.int64)
        # each world's bounding box (x0, x1, y0, y1): segments and the rings' vertices
        self.box = np.zeros((max(1, len(index)), 4))
        for w in range(len(index)):
            seg = self.segments[self.segment_ptr[w] : self.segment_ptr[w + 1]]
            first, last = self.ring_ptr[self.ringset_ptr[w]], self.ring_ptr[self.ringset_ptr[w + 1]]
            xs = np.concatenate([seg[:, 0], seg[:, 2], self.ring_xy[first:last, 0]])
            ys = np.concatenate([seg[:, 1], seg[:, 3], self.ring_xy[first:last, 1]])
            self.box[w] = xs.min(), xs.max(), ys.min(), ys.max()


@nb.njit(cache=True, error_model="numpy")
def _accumulate_team(
    b, buffer, valid, k0, t, psi, frame_of, radius, edges, pairs, e, shape, heading, gaps, turn,
    effort, last, peaks, counts, touching, closest, world_of, segment_ptr, segments,
    ringset_ptr, ring_ptr, ring_xy, box, lowest, in_contact, world_events,
):  # fmt: skip
    """Team b's rows of a chunk into its accumulators (TeamAccumulator's arrays, and the world
    clearances of :func:`~formationlab.world.clearance` with the contact rule of the
    metrics)."""
    rows = valid[b]
    if rows <= 0:
        return
    log = buffer[b]
    _team_rows(
        log, rows, k0, t, psi[frame_of[b]], radius[b], edges, pairs, e[b], shape[b], heading[b],
        gaps[b], turn[b], effort[b], last[b], peaks[b], counts[b], touching[b], closest[b],
    )  # fmt: skip
    w = world_of[b]
    if w < 0:
        return
    seg = segments[segment_ptr[w] : segment_ptr[w + 1]]
    ptr = ring_ptr[ringset_ptr[w] : ringset_ptr[w + 1] + 1]
    best = lowest[b]
    events = 0
    touch_before = in_contact[b]
    for j in range(rows):
        for i in range(log.shape[1]):
            best, touch, starts = disc_clearance(
                log[j, i, LOG_X], log[j, i, LOG_Y], radius[b, i], box[w], best,
                touch_before[i], seg, ring_xy, ptr,
            )  # fmt: skip
            touch_before[i] = touch
            events += starts
    lowest[b] = best
    world_events[b] += events


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _accumulate_parallel(*args):
    """:func:`_accumulate_team` for every team of a chunk, teams in parallel."""
    for b in nb.prange(args[0].shape[0]):
        _accumulate_team(b, *args)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _accumulate_serial(*args):
    """:func:`_accumulate_team` for every team of a chunk, one after the other: for a chunk
    too small to share (starting and joining threads costs milliseconds when another process
    holds the other core). Without the GIL: a live session sums a chunk in a thread of its
    own while the next chunk runs."""
    for b in range(args[0].shape[0]):
        _accumulate_team(b, *args)

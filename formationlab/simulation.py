"""From scenarios to results: stack compiled scenarios, run the kernel, wrap the logs.

:func:`simulate` runs one scenario; :func:`simulate_batch` runs many as batches — scenarios that
share the robot model, law, team size, topology and time grid go through the kernel together
(in parallel over teams), the others in as few kernel calls as possible. Results come back in
input order. Everything a scenario derives is built once, by :mod:`formationlab.compiled`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formationlab.compiled import CompiledScenario, check_memory, desired_hand
from formationlab.engine import (
    EngineInputs,
    history_depth,
    log_rows,
    run_engine,
    start_carry,
)
from formationlab.layout import LOG_BODY, TI_FRAME
from formationlab.result import BatchResult, SimulationResult, run_team_metrics, saturated_rows
from formationlab.scenario import Scenario, load_scenario, parse_scenario
from formationlab.world import clearance, to_geojson

__all__ = [
    "TeamRun",
    "desired_hand",
    "engine_inputs",
    "prepare",
    "simulate",
    "simulate_batch",
    "to_scenario",
]


def to_scenario(spec: Scenario | dict | str | Path) -> Scenario:
    """Accept a Scenario, plain data, a YAML path or a built-in scenario name.

    Examples
    --------
    >>> sc = to_scenario("line-forward")  # a name of the catalogue
    >>> to_scenario(sc) is sc, to_scenario(sc.resolved()) == sc
    (True, True)
    """
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, dict):
        return parse_scenario(spec)
    path = Path(spec)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return load_scenario(path)
    from formationlab.catalogue import get_scenario

    return get_scenario(str(spec))


def prepare(scenario: Scenario | CompiledScenario) -> CompiledScenario:
    """The compiled form of a scenario: everything the engine needs, nothing run yet.

    Examples
    --------
    >>> team = prepare(to_scenario("line-forward"))
    >>> team.n_robots, prepare(team) is team
    (5, True)
    """
    if isinstance(scenario, CompiledScenario):
        return scenario
    return scenario.compile()


def engine_inputs(
    teams: Sequence[CompiledScenario], frames: np.ndarray | None = None
) -> EngineInputs:
    """Stack compiled scenarios (same model, law, team size, topology and time grid) into one
    batch: the engine's ``(batch, N, …)`` arrays. ``frames``: the teams' frame tables stacked
    already, one per team (a live session keeps its own rather than copy them per change).

    Examples
    --------
    >>> sc = to_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc), prepare(sc.with_overrides({"seed": 2}))])
    >>> inp.state.shape, inp.law_params.shape[0]  # two teams of 5 in one batch
    ((2, 5, 5), 2)
    """
    first = teams[0]
    g = first.timing
    n = first.n_robots
    if frames is None:
        frames, frame_ids = _unique_frames([t.frame for t in teams])
    else:
        frame_ids = np.arange(len(teams), dtype=np.int64)
    team_int = np.stack([t.team_int for t in teams])
    team_int[:, TI_FRAME] = frame_ids
    b = len(teams)
    k_max = max(t.plan.shapes.shape[0] for t in teams)
    s_max = max(t.plan.sw_int.shape[0] for t in teams)
    g_max = max(t.plan.sw_geom.shape[1] for t in teams)
    p = first.plan
    shapes = np.zeros((b, k_max, n, 2))
    sw_int = np.zeros((b, s_max, p.sw_int.shape[1]), dtype=np.int64)
    sw_float = np.zeros((b, s_max, p.sw_float.shape[1]))
    sw_geom = np.zeros((b, s_max, g_max, 4))
    sw_robots = np.zeros((b, s_max, n), dtype=np.uint8)
    for k, t in enumerate(teams):
        p = t.plan
        shapes[k, : len(p.shapes)] = p.shapes
        sw_int[k, : len(p.sw_int)] = p.sw_int
        sw_float[k, : len(p.sw_float)] = p.sw_float
        sw_geom[k, : len(p.sw_geom), : p.sw_geom.shape[1]] = p.sw_geom
        sw_robots[k, : len(p.sw_robots)] = p.sw_robots
    views = roster = radius = edge_draw = None
    nbr_ptr, nbr_idx = first.topology.ptr, first.topology.idx
    if first.failures is not None:
        if b != 1:
            raise ValueError("a team whose robots fail or join runs alone (simulate_batch does)")
        fp = first.failures
        shapes = np.array(fp.shapes[None])
        views = tuple(np.array(a[None]) for a in (fp.view_tick, fp.view_id, fp.view_ptr,
                                                  fp.view_idx, fp.view_edge, fp.views))  # fmt: skip
        roster = np.array(fp.roster[None])
        hand = first.model.hand(first.robot_par, first.state0)[:, :2]
        offset = np.hypot(*(hand - first.state0[:, :2]).T)
        radius = np.stack([first.radius, first.radius + offset], axis=1)[None]
        # every robot hears every robot that sends
        nbr_ptr, nbr_idx = np.array(fp.sup_ptr), np.array(fp.sup_idx)
        edge_draw = np.array(fp.sup_draw[None])
    return EngineInputs(
        state=np.stack([t.state0 for t in teams]),
        robot_par=np.stack([t.robot_par for t in teams]),
        model=first.model,
        law=first.law.kernel,
        law_params=np.stack([t.law_params for t in teams]),
        law_state=np.stack([t.law_state0 for t in teams]),
        nbr_ptr=nbr_ptr,
        nbr_idx=nbr_idx,
        frames=frames,
        shapes=shapes,
        sw_int=sw_int,
        sw_float=sw_float,
        sw_geom=sw_geom,
        sw_robots=sw_robots,
        team_int=team_int,
        team_float=np.stack([t.team_float for t in teams]),
        dt=g.dt,
        steps_per_tick=g.steps_per_tick,
        n_ticks=g.n_ticks,
        log_every=g.log_every,
        views=views,
        roster=roster,
        radius=radius,
        edge_draw=edge_draw,
    )


@dataclass(frozen=True)
class TeamRun:
    """One team of a kernel call before a result is built around it: its logged arrays and
    its compiled scenario, and no more (no resolved scenario, no world JSON). What a sweep's
    row reads (:func:`simulate_batch` with ``raw=True``); :meth:`result` makes the
    :class:`~formationlab.result.SimulationResult` of the same run.

    Examples
    --------
    >>> sc = to_scenario("door-crossing").with_overrides({"integration.duration": 2.0})
    >>> raw, = simulate_batch([sc], raw=True)
    >>> raw.log.shape, raw.clearance.shape, raw.team_metrics() == simulate(sc).team_metrics()
    ((201, 5, 19), (201, 5), True)
    >>> raw.result() == simulate(sc)
    True
    """

    team: CompiledScenario
    t: np.ndarray
    log: np.ndarray
    frame: np.ndarray
    diverged: bool
    diverged_at: float | None
    switch_times: list[float | None]
    clearance: np.ndarray | None

    @property
    def radius(self) -> np.ndarray:
        return self.team.radius

    @property
    def edges(self) -> np.ndarray:
        return self.team.topology.edges()

    def saturated(self) -> np.ndarray | None:
        """As :meth:`SimulationResult.saturated <formationlab.result.SimulationResult.saturated>`,
        from the compiled robot parameters."""
        model = self.team.model
        if model.saturation is None:
            return None
        return saturated_rows(model, self.team.robot_par, self.log)

    def team_metrics(self) -> dict[str, Any]:
        """As :meth:`SimulationResult.team_metrics
        <formationlab.result.SimulationResult.team_metrics>` (the run's own thresholds)."""
        own = self.team.thresholds
        return run_team_metrics(
            self, self.saturated(), band=own.settle_band, threshold=own.stable_threshold
        )

    def result(self, event_times: list[float | None] | None = None) -> SimulationResult:
        """The run as a SimulationResult (its resolved scenario and world JSON built now)."""
        team, world = self.team, None
        if not team.geometry.empty or team.scenario.plan:
            world = to_geojson(team.scenario.world, team.geometry, team.radius)
            world["plan"] = [
                {**sw.model_dump(mode="json"), "fired_at_s": self.switch_times[j]}
                for j, sw in enumerate(team.scenario.plan)
            ]
        return SimulationResult(
            t=self.t,
            log=self.log,
            frame=self.frame,
            radius=team.radius,
            edges=self.edges,
            diverged=self.diverged,
            diverged_at=self.diverged_at,
            switch_times=self.switch_times,
            event_times=[] if event_times is None else event_times,
            scenario=team.scenario.resolved(),
            world=world,
            clearance=self.clearance,
        )


def _run_group(teams: list[CompiledScenario], raw: bool = False) -> list[Any]:
    inputs = engine_inputs(teams)
    out = run_engine(inputs)
    g = teams[0].timing
    frame_ids = inputs.team_int[:, TI_FRAME]
    row_steps = np.arange(inputs.n_rows) * g.log_every * g.steps_per_tick
    # the frame at each logged row, once per distinct frame table (a sweep's runs share one)
    logged = {int(f): _logged_frame(inputs.frames[f], row_steps) for f in np.unique(frame_ids)}
    runs = [
        _team_run(team, out.log[k], logged[int(frame_ids[k])], row_steps, out, k)
        for k, team in enumerate(teams)
    ]
    return runs if raw else [run.result() for run in runs]


def _logged_frame(frame: np.ndarray, row_steps: np.ndarray) -> np.ndarray:
    """The rows of a frame table (one per physics step) at the logged steps (read-only: the
    runs of a kernel call share them)."""
    rows = frame[np.minimum(row_steps, frame.shape[0] - 1)]
    rows.setflags(write=False)
    return rows


def _team_run(
    team: CompiledScenario,
    log: np.ndarray,
    frame: np.ndarray,
    row_steps: np.ndarray,
    out: Any,
    k: int,
) -> TeamRun:
    """Team k of a kernel run (``row_steps``: the physics step of each log row, ``frame``:
    the team's frame at each of them, :func:`_logged_frame`)."""
    rows = max(int(out.rows[k]), 1)
    diverged = bool(out.diverged[k])
    log = log[:rows]
    n_switch = len(team.scenario.plan)
    gap = None
    if not team.geometry.empty:
        gap = clearance(team.geometry, log[:, :, LOG_BODY : LOG_BODY + 2], team.radius)
    return TeamRun(
        team=team,
        t=row_steps[:rows] * team.timing.dt,
        log=log,
        frame=frame[:rows],
        diverged=diverged,
        diverged_at=float(out.diverged_at[k]) if diverged else None,
        switch_times=[None if np.isnan(x) else float(x) for x in out.fire_time[k, :n_switch]],
        clearance=gap,
    )


def _result(
    team: CompiledScenario,
    log: np.ndarray,
    frame: np.ndarray,
    row_steps: np.ndarray,
    out: Any,
    k: int,
    event_times: list[float | None],
) -> SimulationResult:
    """Team k of a kernel run as a SimulationResult (``frame``: the team's frame table; see
    :func:`_team_run`)."""
    logged = _logged_frame(frame, row_steps[: max(int(out.rows[k]), 1)])
    return _team_run(team, log, logged, row_steps, out, k).result(event_times)


def _tick_at(time: float, tick: int, step: int, steps_per_tick: int, dt: float) -> int:
    """The first control tick at or after ``tick`` whose time is ≥ ``time`` (ticks of
    ``steps_per_tick`` physics steps from ``step``; a time that is a tick's, to rounding, is
    that tick)."""
    wanted = time / dt - 1e-9 * max(1.0, time / dt)
    return tick + max(0, math.ceil((wanted - step) / steps_per_tick))


def _run_with_events(team: CompiledScenario) -> SimulationResult:
    """One team whose timed events change its parameters: the run in chunks, one per event,
    each from the engine's carry with the compiled scenario then in force."""
    segments = [(0.0, team), *team.segments]
    g = team.timing
    dt = g.dt
    # the schedule: the tick and physics step each segment starts at, and the last tick
    starts, tick, step = [(0, 0)], 0, 0
    for (_, current), (at, _) in itertools.pairwise(segments):
        fire = _tick_at(at, tick, step, current.timing.steps_per_tick, dt)
        step += (fire - tick) * current.timing.steps_per_tick
        tick = fire
        starts.append((tick, step))
    last = segments[-1][1].timing.steps_per_tick
    n_ticks = max(tick, tick + math.ceil((g.n_steps - step) / last))
    latency = max(max(c.timing.latency_own_steps, c.timing.latency_neighbour_steps)
                  for _, c in segments)  # fmt: skip
    depth = history_depth(latency, max(c.timing.steps_per_tick for _, c in segments))
    base = engine_inputs([team])
    carry = start_carry(base, depth=depth)
    logs, row_steps, out = [], [], None
    for i, (_, current) in enumerate(segments):
        end = min(starts[i + 1][0] if i + 1 < len(segments) else n_ticks + 1, n_ticks + 1)
        if end <= carry.tick:
            continue  # two events at one tick, or an event past the end
        inp = dataclasses.replace(engine_inputs([current]), frames=base.frames, n_ticks=n_ticks)
        k0, s0 = carry.tick, carry.step
        out = run_engine(inp, carry=carry, ticks=end - k0)
        carry = out.carry
        r0, r1 = log_rows(k0, end, g.log_every)
        logs.append(out.log[0])
        row_steps.append(
            s0 + (np.arange(r0, r1) * g.log_every - k0) * current.timing.steps_per_tick
        )
    stopped = float(out.diverged_at[0]) if out.diverged[0] else math.inf
    acted = iter([s * dt if k <= n_ticks and s * dt <= stopped else None for k, s in starts[1:]])
    events = team.scenario.events
    period = dt * g.steps_per_tick
    event_times = []  # every event's, in time order (ties in list order)
    for k in sorted(range(len(events)), key=lambda k: (events[k].at, k)):
        if events[k].kind == "set":
            event_times.append(next(acted))
        else:
            from formationlab.failures import event_tick

            tick = event_tick(events[k].at, period)
            event_times.append(tick * period if tick <= n_ticks and tick * period <= stopped
                               else None)  # fmt: skip
    return _result(
        team, np.concatenate(logs, axis=0), base.frames[0], np.concatenate(row_steps), out, 0,
        event_times,
    )  # fmt: skip


def _unique_frames(tables: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack distinct frame tables once: a gain sweep shares one path (usually one object, so
    equal tables are found by identity first and compared by content only when needed)."""
    objects: dict[int, int] = {}
    for table in tables:
        objects.setdefault(id(table), len(objects))
    distinct = {id(t): t for t in tables}
    if len(distinct) > 1:
        by_bytes: dict[bytes, int] = {}
        for key, table in distinct.items():
            objects[key] = by_bytes.setdefault(table.tobytes(), len(by_bytes))
    ids = np.array([objects[id(t)] for t in tables], dtype=np.int64)
    firsts = {}
    for table, k in zip(tables, ids, strict=True):
        firsts.setdefault(int(k), table)
    return np.stack([firsts[k] for k in range(len(firsts))]), ids


def simulate(scenario: Scenario | dict | str | Path, **overrides: Any) -> SimulationResult:
    """Run one scenario and return its :class:`~formationlab.result.SimulationResult`.

    Parameters
    ----------
    scenario : Scenario, dict, path or built-in name
    **overrides
        Dotted-path replacements with ``__`` for dots, e.g. ``law__kg=2.0``.

    Examples
    --------
    >>> res = simulate({"robots": {"count": 3}, "initial": {"offset": [0.3, 0.0]},
    ...                 "integration": {"duration": 10.0}})
    >>> res.metrics()["team"]["final_error_m"] < 1e-3
    True
    """
    sc = to_scenario(scenario)
    if overrides:
        sc = sc.with_overrides({k.replace("__", "."): v for k, v in overrides.items()})
    return simulate_batch([sc])[0]


def simulate_batch(
    scenarios: Sequence[Scenario | CompiledScenario | dict | str | Path],
    progress: Callable[[int, int], None] | None = None,
    raw: bool = False,
) -> Any:
    """Run many scenarios, batching those that can share a kernel call; input order kept.

    ``progress(done, total)`` is called after every kernel call (a large group is run in a few
    chunks so that the count moves; teams are independent, so chunking changes no number).
    Returns a BatchResult; with ``raw`` a list of each run's :class:`TeamRun` instead (what a
    sweep's rows read, with no result built; a run with timed events, whose log is stitched
    from chunks, is a SimulationResult there too).

    Examples
    --------
    >>> sc = to_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> runs = simulate_batch([sc, sc.with_overrides({"law.kf": 2.0})])  # one kernel call
    >>> len(runs), runs[0].log.shape, bool(np.array_equal(runs[0].log, simulate(sc).log))
    (2, (101, 5, 19), True)
    """
    teams = [prepare(s if isinstance(s, CompiledScenario) else to_scenario(s)) for s in scenarios]
    groups: dict[tuple, list[int]] = {}
    for k, team in enumerate(teams):
        groups.setdefault(team.batch_key(), []).append(k)
    total = len(teams)
    results: list[SimulationResult | None] = [None] * total
    done = 0
    for k, team in enumerate(teams):
        if team.segments or team.failures is not None:  # timed events: a run of its own
            results[k] = _run_with_events(team)
            done += 1
            if progress is not None:
                progress(done, total)
    for members in groups.values():
        members = [k for k in members if not teams[k].segments and teams[k].failures is None]
        if not members:
            continue
        first = teams[members[0]]
        check_memory(first.n_robots, first.timing, first.timing.log_every, batch=len(members))
        size = len(members) if progress is None else max(4, math.ceil(len(members) / 10))
        for c0 in range(0, len(members), size):
            chunk = members[c0 : c0 + size]
            for k, res in zip(chunk, _run_group([teams[k] for k in chunk], raw), strict=True):
                results[k] = res
            done += len(chunk)
            if progress is not None:
                progress(done, total)
    return results if raw else BatchResult(results)

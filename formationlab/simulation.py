"""From scenarios to results: build the engine's arrays, run the kernel, wrap the logs.

:func:`simulate` runs one scenario; :func:`simulate_batch` runs many as batches — scenarios that
share the law, team size, topology and time grid go through the kernel together (in parallel
over teams), the others in as few kernel calls as possible. Results come back in input order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formationlab.comms import Topology, build_topology
from formationlab.engine import (
    N_SW_FLOAT,
    N_SW_INT,
    N_TEAM_FLOAT,
    N_TEAM_INT,
    TF_DIVERGENCE,
    TF_LOSS,
    TF_NOISE,
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_SWITCH,
    TI_SEED,
    TI_SEQUENTIAL,
    EngineInputs,
    run_engine,
)
from formationlab.laws import get_law
from formationlab.planning import PlanArrays, compile_plan, travel_direction
from formationlab.reference import ConstantVelocity, Motion, PathMotion, Stationary, frame_table
from formationlab.result import BatchResult, SimulationResult
from formationlab.scenario import Scenario, load_scenario, parse_scenario
from formationlab.world import (
    WorldGeometry,
    check_start_clear,
    clearance,
    compile_world,
    to_geojson,
)

__all__ = [
    "PreparedTeam",
    "desired_hand",
    "engine_inputs",
    "initial_states",
    "prepare",
    "simulate",
    "simulate_batch",
    "to_scenario",
]


def to_scenario(spec: Scenario | dict | str | Path) -> Scenario:
    """Accept a Scenario, plain data, a YAML path or a built-in scenario name."""
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, dict):
        return parse_scenario(spec)
    path = Path(spec)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return load_scenario(path)
    from formationlab.catalogue import get_scenario

    return get_scenario(str(spec))


def motion_of(scenario: Scenario) -> Motion:
    """The formation-frame motion described by ``scenario.motion``."""
    mo = scenario.motion
    x, y, heading = mo.start
    if mo.kind == "static":
        return Stationary(x, y, heading)
    if mo.kind == "constant_velocity":
        return ConstantVelocity(x, y, heading, mo.velocity)
    return PathMotion(
        mo.path, start=mo.start, cruise_speed=mo.cruise_speed, max_accel=mo.max_accel,
        field="motion.path",
    )  # fmt: skip


def desired_hand(frame: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Desired hand point, velocity and acceleration ``(…, N, 6)`` for static slot offsets.

    ``frame`` is ``(…, 9)`` rows of the frame table, ``offsets`` ``(N, 2)``:
    ``h^d = p + R d``, ``ḣ^d = ṗ + ψ̇ R J d``, ``ḧ^d = p̈ + ψ̈ R J d − ψ̇² R d``.
    """
    frame = np.asarray(frame, dtype=float)[..., None, :]
    c, s = np.cos(frame[..., 6]), np.sin(frame[..., 6])
    rx = c * offsets[:, 0] - s * offsets[:, 1]
    ry = s * offsets[:, 0] + c * offsets[:, 1]
    w, wd = frame[..., 7], frame[..., 8]
    return np.stack(
        [
            frame[..., 0] + rx,
            frame[..., 1] + ry,
            frame[..., 2] - w * ry,
            frame[..., 3] + w * rx,
            frame[..., 4] - wd * ry - w * w * rx,
            frame[..., 5] + wd * rx - w * w * ry,
        ],
        axis=-1,
    )


def initial_states(
    scenario: Scenario, frame0: np.ndarray, offsets: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Robot states ``(N, 5)`` at t = 0 from ``scenario.initial``.

    Hand points start at their slots plus ``offset`` plus Gaussian ``position_noise``, headings
    at the formation heading plus ``heading_noise``; with ``match_velocity`` the hand moves with
    its slot (v and ω solved from ḣ = v e_θ + L ω e_θ⊥).
    """
    ini = scenario.initial
    if ini.states is not None:
        return np.asarray(ini.states, dtype=float)
    n = scenario.n_robots
    L = np.array([r.L for r in scenario.robots])
    target = desired_hand(frame0, offsets)
    hand = target[:, :2] + np.asarray(ini.offset) + ini.position_noise * rng.standard_normal((n, 2))
    theta = frame0[6] + ini.heading_noise * rng.standard_normal(n)
    c, s = np.cos(theta), np.sin(theta)
    state = np.zeros((n, 5))
    state[:, 0] = hand[:, 0] - L * c
    state[:, 1] = hand[:, 1] - L * s
    state[:, 2] = theta
    if ini.match_velocity:
        vx, vy = target[:, 2], target[:, 3]
        state[:, 3] = vx * c + vy * s
        state[:, 4] = (-vx * s + vy * c) / L
    return state


@dataclass
class PreparedTeam:
    """One scenario turned into per-team arrays (before stacking into a batch)."""

    scenario: Scenario
    topology: Topology
    state: np.ndarray
    robot_par: np.ndarray
    law_params: np.ndarray
    law_state: np.ndarray
    frame: np.ndarray
    plan: PlanArrays
    geometry: WorldGeometry
    team_int: np.ndarray
    team_float: np.ndarray

    def batch_key(self) -> tuple:
        sc = self.scenario
        g = sc.integration
        return (
            sc.law.name,
            sc.n_robots,
            self.topology.ptr.tobytes(),
            self.topology.idx.tobytes(),
            g.dt,
            g.steps_per_tick,
            g.n_ticks,
            g.log_every,
        )


def prepare(scenario: Scenario) -> PreparedTeam:
    """One scenario turned into the per-team arrays the engine needs (nothing run yet)."""
    n = scenario.n_robots
    g = scenario.integration
    rng = np.random.default_rng(scenario.seed)
    topology = build_topology(scenario.topology, n)
    shapes = scenario.shapes()
    offsets = shapes[0]
    n_steps = g.n_ticks * g.steps_per_tick
    motion = motion_of(scenario)
    frame = frame_table(motion, g.dt, n_steps)
    state = initial_states(scenario, frame[0], offsets, rng)
    geometry = compile_world(scenario.world)
    check_start_clear(geometry, state[:, :2], np.array([r.radius for r in scenario.robots]))
    # the direction of this run's travel, from where the frame starts to where it is at the end
    direction = travel_direction(frame[0, :2], frame[-1, :2], scenario.motion.start[2])
    plan = compile_plan(scenario.plan, shapes, geometry, direction, n)

    robot_par = np.empty((n, 5))
    robot_par[:, 0] = [r.m for r in scenario.robots]
    robot_par[:, 1] = [r.J for r in scenario.robots]
    robot_par[:, 2] = [r.L for r in scenario.robots]
    robot_par[:, 3] = np.inf if scenario.limits.force is None else scenario.limits.force
    robot_par[:, 4] = np.inf if scenario.limits.torque is None else scenario.limits.torque

    law = get_law(scenario.law.name)
    gains = scenario.law.gains()
    law_params = law.pack(gains, g.control_period)
    law_state = np.zeros((n, max(law.state_size, 1)))
    if law.initial_state is not None:
        hand = state[:, :2] + robot_par[:, 2:3] * np.stack(
            [np.cos(state[:, 2]), np.sin(state[:, 2])], axis=1
        )
        error = hand - desired_hand(frame[0], offsets)[:, :2]
        law_state[:, : law.state_size] = law.initial_state(gains, error)

    comms = scenario.comms
    team_int = np.zeros(N_TEAM_INT, dtype=np.int64)
    team_int[TI_FEEDFORWARD] = int(scenario.law.feedforward)
    team_int[TI_LAT_OWN] = round(comms.latency_own / g.dt)
    team_int[TI_LAT_NBR] = round(comms.latency_neighbour / g.dt)
    team_int[TI_SEQUENTIAL] = int(comms.order == "sequential")
    team_int[TI_SEED] = int(rng.integers(0, 2**32 - 1))
    team_int[TI_N_SWITCH] = len(scenario.plan)
    team_float = np.zeros(N_TEAM_FLOAT)
    team_float[TF_LOSS] = comms.loss
    team_float[TF_DIVERGENCE] = scenario.metrics.divergence_threshold
    team_float[TF_NOISE : TF_NOISE + 5] = scenario.noise.vector()
    return PreparedTeam(
        scenario, topology, state, robot_par, law_params, law_state, frame, plan, geometry,
        team_int, team_float,
    )  # fmt: skip


def engine_inputs(teams: list[PreparedTeam]) -> EngineInputs:
    """Stack prepared teams (same law, team size, topology and time grid) into one batch."""
    first = teams[0]
    sc = first.scenario
    g = sc.integration
    n = sc.n_robots
    frames, frame_ids = _unique_frames([t.frame for t in teams])
    team_int = np.stack([t.team_int for t in teams])
    team_int[:, TI_FRAME] = frame_ids
    b = len(teams)
    k_max = max(t.plan.shapes.shape[0] for t in teams)
    s_max = max(t.plan.sw_int.shape[0] for t in teams)
    g_max = max(t.plan.sw_geom.shape[1] for t in teams)
    shapes = np.zeros((b, k_max, n, 2))
    sw_int = np.zeros((b, s_max, N_SW_INT), dtype=np.int64)
    sw_float = np.zeros((b, s_max, N_SW_FLOAT))
    sw_geom = np.zeros((b, s_max, g_max, 4))
    sw_robots = np.zeros((b, s_max, n), dtype=np.uint8)
    for k, t in enumerate(teams):
        p = t.plan
        shapes[k, : len(p.shapes)] = p.shapes
        sw_int[k, : len(p.sw_int)] = p.sw_int
        sw_float[k, : len(p.sw_float)] = p.sw_float
        sw_geom[k, : len(p.sw_geom), : p.sw_geom.shape[1]] = p.sw_geom
        sw_robots[k, : len(p.sw_robots)] = p.sw_robots
    inputs = EngineInputs(
        state=np.stack([t.state for t in teams]),
        robot_par=np.stack([t.robot_par for t in teams]),
        law=get_law(sc.law.name).kernel,
        law_params=np.stack([t.law_params for t in teams]),
        law_state=np.stack([t.law_state for t in teams]),
        nbr_ptr=first.topology.ptr,
        nbr_idx=first.topology.idx,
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
    )
    return inputs


def _run_group(teams: list[PreparedTeam]) -> list[SimulationResult]:
    inputs = engine_inputs(teams)
    out = run_engine(inputs)
    g = teams[0].scenario.integration
    frames = inputs.frames
    frame_ids = inputs.team_int[:, TI_FRAME]
    row_steps = np.arange(inputs.n_rows) * g.log_every * g.steps_per_tick
    results = []
    for k, team in enumerate(teams):
        rows = max(int(out.rows[k]), 1)
        diverged = bool(out.diverged[k])
        log = out.log[k, :rows]
        radius = np.array([r.radius for r in team.scenario.robots])
        n_switch = len(team.scenario.plan)
        fired = [None if np.isnan(x) else float(x) for x in out.fire_time[k, :n_switch]]
        world = None
        gap = None
        if not team.geometry.empty or n_switch:
            gap = clearance(team.geometry, log[:, :, :2], radius)
            world = to_geojson(team.scenario.world, team.geometry, radius)
            world["plan"] = [
                {**sw.model_dump(mode="json"), "fired_at_s": fired[j]}
                for j, sw in enumerate(team.scenario.plan)
            ]
        results.append(
            SimulationResult(
                t=row_steps[:rows] * g.dt,
                log=log,
                frame=frames[frame_ids[k], np.minimum(row_steps[:rows], frames.shape[1] - 1)],
                radius=radius,
                edges=team.topology.edges(),
                diverged=diverged,
                diverged_at=float(out.diverged_at[k]) if diverged else None,
                switch_times=fired,
                scenario=team.scenario.resolved(),
                world=world,
                clearance=None if team.geometry.empty else gap,
            )
        )
    return results


def _unique_frames(tables: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack distinct frame tables once (a gain sweep shares one path)."""
    keys: dict[bytes, int] = {}
    ids = np.empty(len(tables), dtype=np.int64)
    unique: list[np.ndarray] = []
    for k, table in enumerate(tables):
        key = table.tobytes()
        if key not in keys:
            keys[key] = len(unique)
            unique.append(table)
        ids[k] = keys[key]
    return np.stack(unique), ids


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


def simulate_batch(scenarios: Sequence[Scenario | dict | str | Path]) -> BatchResult:
    """Run many scenarios, batching those that can share a kernel call; input order kept."""
    teams = [prepare(to_scenario(s)) for s in scenarios]
    groups: dict[tuple, list[int]] = {}
    for k, team in enumerate(teams):
        groups.setdefault(team.batch_key(), []).append(k)
    results: list[SimulationResult | None] = [None] * len(teams)
    for members in groups.values():
        for k, res in zip(members, _run_group([teams[k] for k in members]), strict=True):
            results[k] = res
    return BatchResult(results)

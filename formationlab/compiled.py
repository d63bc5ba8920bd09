"""A scenario compiled once: every derived object the engine and the tools need, immutable.

A :class:`~formationlab.scenario.Scenario` is the validated *document*. Compiling it builds, once,
everything derived from it — the robot model's packed parameters, the law's parsed and packed
gains, the topology, the shapes, the reference motion and its frame table, the world geometry,
the plan's kernel arrays, the integer time grid (steps per tick, latency steps, ticks), the
thresholds, the initial states and the kernel's per-team arrays — and checks that they fit
together (doors wide enough, robots not overlapping, the log fitting in memory). A scenario is
valid exactly when it compiles.

:func:`compile_scenario` takes the previous compiled form of a related scenario and reuses every
piece whose inputs did not change: a gain change re-packs the gains and nothing else, so the live
simulator can recompile on every slider move. The simulator (:mod:`formationlab.simulation`),
the predictor, tuning, comparisons and the result all read this one object.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"duration": 2.0}})
>>> cs = sc.compile()
>>> cs.timing.steps_per_tick, cs.timing.n_ticks, cs.state0.shape
(10, 200, (3, 5))
>>> faster = compile_scenario(sc.with_overrides({"law.kg": 2.0}), previous=cs)
>>> faster.frame is cs.frame, faster.law_params is cs.law_params
(True, False)
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from formationlab.comms import Topology, build_topology
from formationlab.errors import ConfigError
from formationlab.formations import shape_offsets
from formationlab.laws import Law, get_law
from formationlab.layout import (
    FR_PSI,
    MAX_STATE,
    N_FRAME,
    N_LOG,
    N_TEAM_FLOAT,
    N_TEAM_INT,
    TF_AVOID_ACCEL,
    TF_AVOID_DIST,
    TF_DIVERGENCE,
    TF_LOSS,
    TF_NOISE,
    TF_REFORM,
    TF_REST,
    TI_FEEDFORWARD,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_STAGES,
    TI_N_SWITCH,
    TI_RESILIENT,
    TI_SEED,
    TI_SEQUENTIAL,
)
from formationlab.models import RobotModel, get_model
from formationlab.planning import PlanArrays, compile_plan, lateral_width, travel_direction
from formationlab.world import WorldGeometry, check_start_clear, compile_world

if TYPE_CHECKING:
    from formationlab.failures import FailurePlan
    from formationlab.reference import Motion
    from formationlab.scenario import Scenario

__all__ = [
    "CompiledScenario",
    "Thresholds",
    "Timing",
    "compile_scenario",
    "desired_hand",
    "latency_steps",
    "memory_estimate",
]


def latency_steps(latency: float, dt: float) -> int:
    """A latency in seconds as whole physics steps (the engine's resolution is ``dt``).

    Examples
    --------
    >>> latency_steps(0.0504, 0.001), latency_steps(0.0, 0.001)
    (50, 0)
    """
    return round(latency / dt)


@dataclass(frozen=True)
class Timing:
    """The integer time grid of a run.

    ``n_ticks`` control ticks of ``steps_per_tick`` physics steps of ``dt``; one log row every
    ``log_every`` ticks (``n_rows`` rows, t = 0 included); latencies in physics steps.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> t = parse_scenario({"integration": {"duration": 2.0, "log_every": 10}}).compile().timing
    >>> t.steps_per_tick, t.n_ticks, t.n_rows  # 10 ms ticks of 1 ms steps; rows at t = 0, 0.1 …
    (10, 200, 21)
    """

    dt: float
    control_period: float
    steps_per_tick: int
    n_ticks: int
    log_every: int
    latency_own_steps: int
    latency_neighbour_steps: int

    @property
    def n_steps(self) -> int:
        return self.n_ticks * self.steps_per_tick

    @property
    def n_rows(self) -> int:
        return self.n_ticks // self.log_every + 1

    @property
    def duration(self) -> float:
        return self.n_steps * self.dt

    @property
    def latency_own(self) -> float:
        """The own-measurement latency the engine applies [s] (rounded to dt)."""
        return self.latency_own_steps * self.dt

    @property
    def latency_neighbour(self) -> float:
        """The neighbour-data latency the engine applies [s] (rounded to dt)."""
        return self.latency_neighbour_steps * self.dt


@dataclass(frozen=True)
class Thresholds:
    """The error thresholds of a run [m]: settling band, end of stable distance, divergence.

    Examples
    --------
    >>> Thresholds()
    Thresholds(settle_band=0.05, stable_threshold=1.0, divergence_threshold=100.0)
    """

    settle_band: float = 0.05
    stable_threshold: float = 1.0
    divergence_threshold: float = 100.0


def desired_hand(frame: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Desired hand point, velocity and acceleration ``(R, N, 6)`` for static slot offsets.

    ``frame`` is ``(R, 9)`` (or one ``(9,)`` row → ``(N, 6)``) rows of the frame table and
    ``offsets`` ``(N, 2)``: ``h^d = p + R d``, ``ḣ^d = ṗ + ψ̇ R J d``,
    ``ḧ^d = p̈ + ψ̈ R J d − ψ̇² R d`` — computed by the engine's own compiled formula.

    Examples
    --------
    A frame moving along x at 1 m/s; a slot 2 m to its left:

    >>> row = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # px py vx vy ax ay ψ ψ̇ ψ̈
    >>> desired_hand(row, np.array([[0.0, 2.0]])).tolist()  # h, ḣ, ḧ of the slot
    [[0.0, 2.0, 1.0, 0.0, 0.0, 0.0]]
    """
    from formationlab.engine import desired_rows

    frame = np.ascontiguousarray(frame, dtype=np.float64)
    rows = frame[None, :] if frame.ndim == 1 else frame
    out = desired_rows(rows, np.ascontiguousarray(offsets, dtype=np.float64))
    return out[0] if frame.ndim == 1 else out


def memory_estimate(n_robots: int, timing: Timing, batch: int = 1) -> int:
    """Bytes a run holds at its peak: the frame table, the log, and the log's copy as a table.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> timing = parse_scenario({"integration": {"duration": 2.0}}).compile().timing
    >>> memory_estimate(5, timing) < memory_estimate(5, timing, batch=10)
    True
    >>> memory_estimate(5, timing) // 1000  # kB
    602
    """
    frame = (timing.n_steps + 1) * N_FRAME * 8
    log = timing.n_rows * n_robots * N_LOG * 8 * batch
    return frame + 3 * log


def available_memory() -> int:
    """Bytes the system can give this process now (MemAvailable, else physical memory)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 34


def check_memory(n_robots: int, timing: Timing, log_every: int, batch: int = 1) -> None:
    """Refuse a run whose log and reference would not fit in memory, saying what would."""
    budget = available_memory() // 2
    need = memory_estimate(n_robots, timing, batch)
    if need <= budget:
        return
    frame = (timing.n_steps + 1) * N_FRAME * 8
    gib = 2.0**30
    text = f"a run that fits in memory (needs ~{need / gib:.3g} GiB, {budget / gib:.3g} GiB usable)"
    if frame >= budget:
        raise ConfigError(
            "integration.duration", timing.duration, text,
            "the reference alone is too large: shorten the run or raise integration.dt",
        )  # fmt: skip
    per_row = 3 * n_robots * N_LOG * 8 * batch
    rows_fit = max(1, (budget - frame) // per_row - 1)
    every = max(log_every + 1, math.ceil(timing.n_ticks / rows_fit))
    raise ConfigError(
        "integration.duration", timing.duration, text, f"integration.log_every ≥ {every} would fit"
    )


@dataclass(frozen=True, eq=False)
class CompiledScenario:
    """Everything derived from one scenario, immutable (arrays are read-only).

    Build it with :meth:`Scenario.compile <formationlab.scenario.Scenario.compile>` or
    :func:`compile_scenario`; :meth:`with_overrides` recompiles only what the changed fields
    feed.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> c = parse_scenario({"robots": {"count": 3}, "integration": {"duration": 2.0}}).compile()
    >>> c.n_robots, c.frame.shape, c.state0.shape  # the frame table: one row per physics step
    (3, (2001, 9), (3, 5))
    >>> faster = c.with_overrides({"law.kg": 2.0})  # only the law's parameters are rebuilt
    >>> faster.gains["kg"], faster.shapes is c.shapes
    (2.0, True)
    """

    scenario: Scenario
    model: RobotModel
    model_params: Any
    robot_par: np.ndarray  # (N, P) the model's packed per-robot parameters
    radius: np.ndarray  # (N,)
    law: Law
    gains: Mapping[str, Any]
    law_params: np.ndarray  # the law's packed gains for this control period
    topology: Topology
    shapes: tuple[np.ndarray, ...]  # (N, 2) slot offsets: the formation, then each switch's
    motion: Motion
    frame: np.ndarray  # (n_steps + 1, N_FRAME) the formation frame at every physics step
    geometry: WorldGeometry
    direction: np.ndarray  # unit vector of the run's travel (for "past" triggers)
    plan: PlanArrays
    timing: Timing
    thresholds: Thresholds
    state0: np.ndarray  # (N, S) initial robot states
    law_state0: np.ndarray  # (N, max(1, law state size)) initial law states
    team_int: np.ndarray  # (N_TEAM_INT,)
    team_float: np.ndarray  # (N_TEAM_FLOAT,)
    #: robots that fail or join and how the team finds out (formationlab.failures); None
    failures: FailurePlan | None
    #: the scenario's timed events: (at [s], the compiled scenario in force from then on)
    segments: tuple[tuple[float, CompiledScenario], ...]
    keys: Mapping[str, Any] = field(repr=False)

    @property
    def n_robots(self) -> int:
        return len(self.radius)

    def batch_key(self) -> tuple:
        """Teams with equal keys can share one kernel call."""
        g = self.timing
        return (
            self.model.name,
            self.law.name,
            self.n_robots,
            self.topology.ptr.tobytes(),
            self.topology.idx.tobytes(),
            g.dt,
            g.steps_per_tick,
            g.n_ticks,
            g.log_every,
        )

    def with_overrides(self, overrides: Mapping[str, Any]) -> CompiledScenario:
        """The compiled form of ``scenario.with_overrides(overrides)``, reusing what it can."""
        return self.scenario.with_overrides(overrides).compile()

    def resolved(self) -> dict[str, Any]:
        """The fully resolved scenario (plain data, derived values included)."""
        return self.scenario.resolved()


# --- the pieces, each a pure function of a few scenario sections ----------------------------


def _model_piece(sc: Scenario) -> dict[str, Any]:
    model = get_model(sc.model.name)
    params = sc.model.params()
    par = model.pack(sc.robots, params, sc.limits)
    par.setflags(write=False)
    radius = np.array([r.radius for r in sc.robots], dtype=float)
    radius.setflags(write=False)
    return {"model": model, "model_params": params, "robot_par": par, "radius": radius}


def _law_piece(sc: Scenario) -> dict[str, Any]:
    law = get_law(sc.law.name)
    return {"law": law, "gains": sc.law.gains()}


def _law_params_piece(sc: Scenario, law: Law, gains: Mapping[str, Any], timing: Timing):
    params = law.pack(dict(gains), timing.control_period)
    params.setflags(write=False)
    return {"law_params": params}


def _timing_piece(sc: Scenario) -> dict[str, Any]:
    g = sc.integration
    c = sc.comms
    timing = Timing(
        dt=g.dt,
        control_period=g.control_period,
        steps_per_tick=g.steps_per_tick,
        n_ticks=g.n_ticks,
        log_every=g.log_every,
        latency_own_steps=latency_steps(c.latency_own, g.dt),
        latency_neighbour_steps=latency_steps(c.latency_neighbour, g.dt),
    )
    check_memory(sc.n_robots, timing, g.log_every)
    # the reference is sampled on the physics grid alone: a latency change leaves it alone
    return {"timing": timing, "grid": (timing.dt, timing.n_steps)}


def _shapes_piece(sc: Scenario, frame, model, robot_par) -> dict[str, Any]:
    """Each stage's slots for the robots present at the start; a robot that joins later holds,
    in its row, its hand point where it appears, in the formation frame of that moment (what
    it morphs from to its slot, formationlab.failures)."""
    from formationlab.failures import join_states, robot_events

    joins = [e for e in robot_events(sc) if e.kind == "joins"]
    absent = {e.robot for e in joins}
    present = [i for i in range(sc.n_robots) if i not in absent]
    placeholder = np.zeros((sc.n_robots, 2))
    if joins:
        states = join_states(sc, frame, model)
        hands = model.hand(robot_par, np.nan_to_num(states))[:, :2]
        for e in joins:
            row = frame[min(e.tick * round(sc.integration.control_period / sc.integration.dt),
                            frame.shape[0] - 1)]  # fmt: skip
            c, sn = math.cos(row[FR_PSI]), math.sin(row[FR_PSI])
            dx, dy = hands[e.robot] - row[:2]
            placeholder[e.robot] = (c * dx + sn * dy, -sn * dx + c * dy)
    shapes = []
    n = len(present)
    for k, f in enumerate(sc.formations()):
        prefix = "formation" if k == 0 else f"plan[{k}].formation"
        try:
            offsets = shape_offsets(
                f.shape, n, f.spacing, half_angle_deg=f.half_angle_deg, offsets=f.offsets,
                centre=f.centre,
            )  # fmt: skip
        except ConfigError as exc:
            field_name = exc.field.replace("formation", prefix, 1)
            raise ConfigError(field_name, exc.value, exc.expected, exc.hint) from None
        if joins:
            full = placeholder.copy()
            full[present] = offsets
            offsets = full
        offsets.setflags(write=False)
        shapes.append(offsets)
    return {"shapes": tuple(shapes)}


def _motion_piece(sc: Scenario, grid: tuple[float, int]) -> dict[str, Any]:
    from formationlab.reference import frame_table

    motion = motion_of(sc)
    frame = frame_table(motion, *grid)
    frame.setflags(write=False)
    return {"motion": motion, "frame": frame}


def motion_of(sc: Scenario) -> Motion:
    """The formation-frame motion described by ``sc.motion``."""
    from formationlab.reference import ConstantVelocity, PathMotion, Stationary

    mo = sc.motion
    x, y, heading = mo.start
    if mo.kind == "static":
        return Stationary(x, y, heading)
    if mo.kind == "constant_velocity":
        return ConstantVelocity(x, y, heading, mo.velocity)
    return PathMotion(
        mo.path, start=mo.start, cruise_speed=mo.cruise_speed, max_accel=mo.max_accel,
        field="motion.path",
    )  # fmt: skip


def _world_piece(sc: Scenario) -> dict[str, Any]:
    return {"geometry": compile_world(sc.world)}


def _plan_piece(sc: Scenario, shapes, geometry, frame) -> dict[str, Any]:
    # the direction of this run's travel, from where the frame starts to where it is at the end
    direction = travel_direction(frame[0, :2], frame[-1, :2], sc.motion.start[2])
    plan = compile_plan(sc.plan, list(shapes), geometry, direction, sc.n_robots)
    for arr in (plan.shapes, plan.sw_int, plan.sw_float, plan.sw_geom, plan.sw_robots):
        arr.setflags(write=False)
    return {"direction": direction, "plan": plan}


def _draws_piece(sc: Scenario) -> dict[str, Any]:
    """Every random draw of the set-up, in the order the seed's stream gives them."""
    rng = np.random.default_rng(sc.seed)
    n = sc.n_robots
    if sc.initial.states is None:
        hand_noise = rng.standard_normal((n, 2))
        heading_noise = rng.standard_normal(n)
    else:
        hand_noise = heading_noise = None
    return {"draws": (hand_noise, heading_noise, int(rng.integers(0, 2**32 - 1)))}


def _start_slots_piece(sc: Scenario, frame, shapes) -> dict[str, Any]:
    """The hand points' desired slots at t = 0 (what a seed's start is drawn around)."""
    slots = desired_hand(frame[0], shapes[0])
    slots.setflags(write=False)
    return {"start_slots": slots}


def _initial_piece(sc: Scenario, model, robot_par, frame, start_slots, draws) -> dict[str, Any]:
    ini = sc.initial
    n = sc.n_robots
    if ini.states is not None:
        state = np.asarray(ini.states, dtype=float)
        if state.shape != (n, model.state_size):
            raise ConfigError(
                "initial.states", ini.states,
                f"{n} states, one per robot, each ({', '.join(model.state_columns)}) for the "
                f"{model.name} model",
            )  # fmt: skip
    else:
        hand_noise, heading_noise, _ = draws
        hand = start_slots[:, :2] + np.asarray(ini.offset) + ini.position_noise * hand_noise
        heading = frame[0, FR_PSI] + ini.heading_noise * heading_noise
        velocity = start_slots[:, 2:4] if ini.match_velocity else None
        state = model.from_hand(robot_par, hand, velocity, heading)
    if any(ev.joins is not None for ev in sc.events):
        from formationlab.failures import join_states

        joining = join_states(sc, frame, model)
        rows = ~np.isnan(joining[:, 0])
        state = np.array(state, dtype=float)
        state[rows] = joining[rows]  # absent until then, at rest where it will appear
    state.setflags(write=False)
    return {"state0": state}


def _law_state_piece(sc, law, gains, model, robot_par, state0, start_slots) -> dict[str, Any]:
    n = sc.n_robots
    law_state = np.zeros((n, max(law.state_size, 1)))
    if law.initial_state is not None:
        hand = model.hand(robot_par, state0)[:, :2]
        error = hand - start_slots[:, :2]
        law_state[:, : law.state_size] = law.initial_state(dict(gains), error)
    law_state.setflags(write=False)
    return {"law_state0": law_state}


def _team_piece(sc: Scenario, model, timing: Timing) -> dict[str, Any]:
    team_int = np.zeros(N_TEAM_INT, dtype=np.int64)
    team_int[TI_FEEDFORWARD] = int(sc.law.feedforward)
    team_int[TI_LAT_OWN] = timing.latency_own_steps
    team_int[TI_LAT_NBR] = timing.latency_neighbour_steps
    team_int[TI_SEQUENTIAL] = int(sc.comms.order == "sequential")
    team_int[TI_N_SWITCH] = len(sc.plan)
    team_float = np.zeros(N_TEAM_FLOAT)
    team_float[TF_LOSS] = sc.comms.loss
    team_float[TF_DIVERGENCE] = sc.metrics.divergence_threshold
    team_float[TF_NOISE : TF_NOISE + MAX_STATE] = model.noise_vector(sc.noise)
    resilient = any(ev.kind != "set" for ev in sc.events)
    team_int[TI_RESILIENT] = int(resilient)
    team_int[TI_N_STAGES] = len(sc.plan) + 1
    team_float[TF_REST : TF_REST + MAX_STATE] = 1.0
    for c, kind in enumerate(model.state_noise):
        if kind in ("speed", "turn_rate"):  # velocities: zero when a robot stops dead
            team_float[TF_REST + c] = 0.0
    team_float[TF_REFORM] = sc.recovery.transition
    team_float[TF_AVOID_DIST] = sc.recovery.avoid_distance
    team_float[TF_AVOID_ACCEL] = sc.recovery.avoid_accel
    team_float.setflags(write=False)
    m = sc.metrics
    thresholds = Thresholds(m.settle_band, m.stable_threshold, m.divergence_threshold)
    return {"team_int_unseeded": team_int, "team_float": team_float, "thresholds": thresholds}


def _seed_piece(sc: Scenario, team_int_unseeded, draws) -> dict[str, Any]:
    """The team's integers with the seed of its noise and losses (a sweep's seeds rebuild
    only this of them)."""
    team_int = team_int_unseeded.copy()
    team_int[TI_SEED] = draws[2]
    team_int.setflags(write=False)
    return {"team_int": team_int}


def _check_start(sc: Scenario, geometry, state0, radius) -> dict[str, Any]:
    check_start_clear(geometry, state0[:, :2], radius)  # state columns 0, 1: the body's x, y
    return {}


def _check_shapes(sc: Scenario, model, robot_par, shapes, radius) -> dict[str, Any]:
    """Slots whose robots' discs overlap would collide by design: say so now.

    The discs are where the robots sit when their hand points hold the slots and they head the
    formation's way (for the unicycle: each slot shifted back by the robot's L).
    """
    from scipy.spatial import cKDTree  # lazy: keeps start-up short

    heading = np.zeros(len(radius))
    for k, offsets in enumerate(shapes):
        centres = model.from_hand(robot_par, offsets, None, heading)[:, :2]
        # only pairs closer than the largest reach can overlap: O(N log N) for any team size
        pairs = cKDTree(centres).query_pairs(2.0 * float(radius.max()), output_type="ndarray")
        if not len(pairs):
            continue
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # ties: name the lowest numbers
        i, j = pairs[:, 0], pairs[:, 1]
        gaps = np.hypot(*(centres[i] - centres[j]).T)
        reach = radius[i] + radius[j]
        worst = int(np.argmin(gaps - reach))
        if gaps[worst] < reach[worst]:
            a, b = sorted((int(i[worst]), int(j[worst])))
            where = "formation" if k == 0 else f"plan[{k}].formation"
            spacing = sc.formations()[k].spacing
            raise ConfigError(
                f"{where}.spacing", spacing,
                f"slots at least the robots' diameters apart: robots {a + 1} and {b + 1} sit "
                f"{gaps[worst]:.3g} m apart but their discs need {reach[worst]:.3g} m",
            )  # fmt: skip
    return {}


def _check_doors(sc: Scenario, shapes, radius) -> dict[str, Any]:
    used = {s.trigger.feature for s in sc.plan}
    narrowest = min(lateral_width(s) for s in shapes) + 2 * float(radius.max())
    for w, wall in enumerate(sc.world.walls):
        wname = wall.name or f"wall{w + 1}"
        for d, door in enumerate(wall.doors):
            dname = door.name or f"{wname}.door{d + 1}"
            if dname in used and door.width <= narrowest:
                raise ConfigError(
                    f"world.walls[{w + 1}].doors[{d + 1}].width", door.width,
                    f"more than {narrowest:.3g} m, the narrowest planned formation with its "
                    "robot discs",
                )  # fmt: skip
    return {}


def _check_team(sc: Scenario) -> dict[str, Any]:
    if sc.n_robots < 2:
        raise ConfigError("robots", sc.n_robots, "at least 2 robots for a coupled topology")
    return {}


#: What an event may change: fields the kernel reads at every tick, without new array shapes.
RUNTIME_SECTIONS = ("law", "comms", "noise", "limits", "model", "formation")
RUNTIME_FIELDS = ("integration.control_period", "metrics.divergence_threshold")
_FIXED_NAMES = ("law.name", "model.name")
_ROBOT_RUNTIME = ("m", "J", "L")


def event_field_error(path: str, k: int) -> ConfigError | None:
    """Why ``path`` cannot be set by event ``k`` (1-based), or None when it can."""
    from formationlab.scenario import normalise_path

    norm = normalise_path(path)
    parts = norm.split(".")
    where = f"events[{k}].set"
    if norm in _FIXED_NAMES:
        return ConfigError(
            where, path, "a run-time field", "the law or robot model cannot change mid-run"
        )
    if parts[0] in RUNTIME_SECTIONS or norm in RUNTIME_FIELDS:
        return None
    if parts[0] == "robots" and len(parts) in (2, 3) and parts[-1] in _ROBOT_RUNTIME:
        return None
    return ConfigError(
        where, path,
        "a run-time field: law gains, comms.*, noise.*, limits.*, model parameters, "
        "formation.*, robots' m/J/L, integration.control_period, metrics.divergence_threshold",
        "the number of robots, the topology, dt, the motion, world, plan, initial state and "
        "seed are fixed for a run",
    )  # fmt: skip


def _events_piece(sc: Scenario) -> dict[str, Any]:
    """The scenario in force after each event (events in time order, ties in list order)."""
    if not any(ev.kind == "set" for ev in sc.events):
        return {"segments": ()}
    from formationlab.scenario import parse_scenario

    order = [k for k in sorted(range(len(sc.events)), key=lambda k: (sc.events[k].at, k))
             if sc.events[k].kind == "set"]  # fmt: skip
    for k in order:
        for path in sc.events[k].set:
            error = event_field_error(path, k + 1)
            if error is not None:
                raise error
    data = sc.resolved()
    # failures and joins stay in every segment: each compiles the same failure plan
    data["events"] = [e for e in data["events"] if e.get("set") is None]
    data["law"].pop("P", None)
    base = parse_scenario(data)
    changes: dict[str, Any] = {}
    segments = []
    previous = base
    for k in order:
        changes.update(sc.events[k].set)
        try:
            now = previous.with_overrides(changes)
        except ConfigError as exc:
            raise ConfigError(
                f"events[{k + 1}].set", exc.value, exc.expected,
                f"{exc.field}" + (f": {exc.hint}" if exc.hint else ""),
            ) from None  # fmt: skip
        segments.append((float(sc.events[k].at), now.compile()))
        previous = now
    return {"segments": tuple(segments)}


def _failures_piece(sc: Scenario, timing, topology, shapes, frame, model, robot_par, draws):
    from formationlab.failures import failure_plan

    plan = failure_plan(sc, timing, topology, shapes, frame, model, robot_par, draws[2])
    return {"failures": plan}


def _topology_piece(sc: Scenario) -> dict[str, Any]:
    return {"topology": build_topology(sc.topology, sc.n_robots)}


#: (piece, the scenario sections (dotted paths) and earlier results it reads) in dependency
#: order. A piece is rebuilt only when one of its inputs differs from the previous compilation's.
_PIECES: tuple[tuple[Callable[..., dict[str, Any]], tuple[str, ...], tuple[str, ...]], ...] = (
    (_check_team, ("robots",), ()),
    (_model_piece, ("model", "robots", "limits"), ()),
    (_law_piece, ("law",), ()),
    (_timing_piece, ("integration", "comms", "robots"), ()),
    (_law_params_piece, (), ("law", "gains", "timing")),
    (_topology_piece, ("topology", "robots"), ()),
    (_motion_piece, ("motion",), ("grid",)),
    (_shapes_piece, ("formation", "plan", "robots", "events"), ("frame", "model", "robot_par")),
    (_check_shapes, (), ("model", "robot_par", "shapes", "radius")),
    (_world_piece, ("world",), ()),
    (_plan_piece, ("plan", "motion"), ("shapes", "geometry", "frame")),
    (_check_doors, ("plan", "world"), ("shapes", "radius")),
    (_draws_piece, ("seed", "robots", "initial"), ()),
    (_start_slots_piece, (), ("frame", "shapes")),
    (
        _initial_piece,
        ("initial", "events"),
        ("model", "robot_par", "frame", "start_slots", "draws"),
    ),
    (_check_start, (), ("geometry", "state0", "radius")),
    (_law_state_piece, (), ("law", "gains", "model", "robot_par", "state0", "start_slots")),
    (
        _team_piece,
        ("law.feedforward", "comms", "plan", "noise", "metrics", "events", "recovery"),
        ("model", "timing"),
    ),
    (_seed_piece, (), ("team_int_unseeded", "draws")),
    (
        _failures_piece,
        ("events", "recovery", "comms", "topology", "formation", "plan", "integration"),
        ("timing", "topology", "shapes", "frame", "model", "robot_par", "draws"),
    ),
    (_events_piece, ("events",), ()),
)


def _section(scenario: Scenario, path: str) -> Any:
    value: Any = scenario
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _same(old: Any, new: Any) -> bool:
    """Whether a rebuilt value equals the previous one, so its readers need not be rebuilt
    (values compare by ==; arrays and anything holding them count as changed)."""
    if old is new:
        return True
    if old is None or type(old) is not type(new) or isinstance(new, np.ndarray):
        return False
    try:
        return bool(old == new)
    except (TypeError, ValueError):  # an array inside: element-wise comparison
        return False


#: What the pieces make only for other pieces to read: not fields of a CompiledScenario.
_SCAFFOLDING = ("draws", "grid", "start_slots", "team_int_unseeded")


def _assembled(scenario: Scenario, keys: dict[str, Any], values: dict[str, Any]):
    """The compiled scenario of the pieces' results ``values`` (their scaffolding dropped)."""
    for name in _SCAFFOLDING:
        values.pop(name)
    return CompiledScenario(scenario=scenario, keys=keys, **values)


def compile_scenario(
    scenario: Scenario,
    previous: CompiledScenario | None = None,
    changed: frozenset[str] | None = None,
):
    """Compile ``scenario``, reusing every piece of ``previous`` whose inputs are unchanged.
    ``changed``: the only sections (dotted paths as in ``_PIECES``) that may differ from
    ``previous``'s scenario, when the caller knows (``Scenario.with_seed``: the seed); the
    others are then not compared.

    Raises :class:`~formationlab.errors.ConfigError` (field, value, expectation) when the
    scenario does not compile.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"duration": 2.0}})
    >>> c = compile_scenario(sc)
    >>> c.timing.n_ticks, c.law.name
    (200, 'coupled')
    >>> again = compile_scenario(sc.with_overrides({"law.kg": 2.0}), previous=c)
    >>> again.frame is c.frame  # the motion did not change: its frame table is reused
    True
    """
    if previous is not None and changed is not None:
        return _rebuild(scenario, previous, changed)
    values: dict[str, Any] = {}
    keys: dict[str, Any] = {}
    rebuilt: set[str] = set()  # results that differ from previous's
    old = previous.keys if previous is not None else {}
    for piece, sections, needs in _PIECES:
        name = piece.__name__
        key = tuple(_section(scenario, s) for s in sections)
        if name in old and old[name][0] == key and rebuilt.isdisjoint(needs):
            produced = old[name][1]
        else:
            produced = piece(scenario, *(values[k] for k in needs))
            before = old[name][1] if name in old else {}
            rebuilt.update(k for k, v in produced.items() if not _same(before.get(k), v))
        values.update(produced)
        keys[name] = (key, produced)
    return _assembled(scenario, keys, values)


def _rebuild(scenario: Scenario, previous: CompiledScenario, changed: frozenset[str]):
    """:func:`compile_scenario` when only the sections ``changed`` differ from
    ``previous``'s scenario: the pieces that read them, and those that read what those make,
    are rebuilt; nothing else is looked at (a sweep compiles each seed of a setting so, in a
    fraction of the general path's time)."""
    values: dict[str, Any] = {}
    for _key, produced in previous.keys.values():
        values.update(produced)
    keys = dict(previous.keys)
    rebuilt: set[str] = set()
    for piece, sections, needs in _PIECES:
        if changed.isdisjoint(sections) and rebuilt.isdisjoint(needs):
            continue
        produced = piece(scenario, *(values[k] for k in needs))
        name = piece.__name__
        key = keys[name][0] if name in keys and changed.isdisjoint(sections) else None
        if key is None:  # (a piece rebuilt for what it reads has previous's sections)
            key = tuple(_section(scenario, s) for s in sections)
        keys[name] = (key, produced)
        values.update(produced)
        rebuilt.update(produced)
    return _assembled(scenario, keys, values)

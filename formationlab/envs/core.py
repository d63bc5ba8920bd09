"""The batched core every environment shares: ``B`` teams of one scenario, stepped together.

:class:`TeamBatch` holds the state of ``B`` teams as ``(B, N, …)`` arrays and moves them with
one call of the compiled tick (:func:`formationlab.envs._kernel.tick_teams`, the engine's own
pieces) per environment step: no Python loop over robots or teams. Each team has its own tick,
so some teams can start a new episode while the others go on (autoreset).

A team's episode with seed ``s`` is the scenario run with ``seed: s``: the initial states and
the counter-based noise and packet-loss streams are the ones :func:`formationlab.simulate`
draws (:func:`episode_starts`), so with the registered law as the policy an episode is that
run, tick for tick.

Examples
--------
>>> batch = TeamBatch(env_scenario({"robots": {"count": 3},
...                                 "integration": {"duration": 0.05}}), 2)
>>> batch.start(np.arange(2), [0, 1])
>>> batch.obs.shape                       # (teams, robots, 4 own + 5 per neighbour slot)
(2, 3, 14)
>>> batch.act(np.zeros((2, 3, 2)))
>>> batch.tick.tolist(), batch.reward.shape
([1, 1], (2, 3))
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from formationlab.compiled import CompiledScenario, desired_hand
from formationlab.engine import function_value, history_depth
from formationlab.envs._kernel import (
    ACT,
    N_OWN,
    N_SLOT,
    N_TEAM_OUT,
    SKIP,
    START,
    TO_DIVERGED,
    TO_ERROR,
    TO_TERMINATED,
    TO_TRUNCATED,
    tick_teams,
    tick_teams_serial,
)
from formationlab.errors import ConfigError
from formationlab.layout import FR_PSI, N_U, TI_SEED, U_SATURATED
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    HAND_SIGNATURE,
    VIEW_SIGNATURE,
)
from formationlab.scenario import Scenario

__all__ = [
    "ACTIONS",
    "DEFAULT_NU_MAX",
    "PARALLEL_MIN_TEAMS",
    "EpisodeSeeds",
    "Reward",
    "TeamBatch",
    "action_bounds",
    "as_reward",
    "env_scenario",
    "episode_starts",
    "observation_columns",
]

#: The action kinds: ``"nu"`` the hand-point acceleration command ν [m/s²] (the feed-forward
#: ḧ^d is added by the environment when the scenario's ``law.feedforward`` is on, as the
#: engine adds it to a law's output), ``"force"`` the unicycle's F [N] and τ [N·m].
ACTIONS = ("nu", "force")

#: Bound of the ν action box [m/s²] (about 1 g) when the robots have no actuator limits.
DEFAULT_NU_MAX = 10.0

#: Fewer teams than this are stepped on the calling thread: entering a parallel region costs
#: tens of µs (milliseconds when another process holds the other cores), a team's tick ~3 µs.
PARALLEL_MIN_TEAMS = 256


@dataclass(frozen=True)
class Reward:
    """Weights of a robot's reward; per control tick of length ``T``,

        r_i = −T · (error · ‖h̃_i‖² + effort · (F_i² + τ_i²) + collision · c_i)

    with ``h̃_i`` robot i's true hand-point error at the end of the tick [m], ``F_i, τ_i`` the
    body force and torque held over the tick (what ``trajectory.parquet`` logs and the effort
    metric integrates) and ``c_i`` the number of discs — other robots' and the world's — that
    robot i's disc overlaps at the end of the tick. An episode's return is then an integral:
    with the default weights, ``−∫ (‖h̃_i‖² + 10⁻³ (F_i² + τ_i²) + 10 c_i) dt``; a team's
    reward (the Gymnasium environments) is the mean over its robots, so the error part of its
    return is ``−∫ e(t)² dt`` with ``e`` the formation error.

    At the tick the team diverges (the engine's check, which ends the episode) every robot's
    reward is ``−divergence`` instead: finite where the formula may not be (a team that blew
    up), and large against an episode's return, so that ending an episode early by diverging
    does not pay.

    Examples
    --------
    >>> Reward(effort=0.0)
    Reward(error=1.0, effort=0.0, collision=10.0, divergence=100.0)
    >>> Reward(error=-1.0)
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: reward.error: got -1.0, expected a finite weight ≥ 0
    """

    error: float = 1.0
    effort: float = 1e-3
    collision: float = 10.0
    divergence: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or value < 0:
                raise ConfigError(f"reward.{f.name}", value, "a finite weight ≥ 0")


def as_reward(reward: Reward | Mapping[str, float] | None) -> Reward:
    """A :class:`Reward` from itself, a mapping of its weights, or None (the defaults).

    Examples
    --------
    >>> as_reward({"collision": 0.0}).collision
    0.0
    >>> as_reward({"colision": 1.0})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: reward.colision: got 1.0, expected one of error, effort, ...
    """
    if reward is None:
        return Reward()
    if isinstance(reward, Reward):
        return reward
    if not isinstance(reward, Mapping):
        raise ConfigError("reward", reward, "a Reward, a mapping of its weights, or None")
    names = [f.name for f in fields(Reward)]
    for key, value in reward.items():
        if key not in names:
            raise ConfigError(f"reward.{key}", value, "one of " + ", ".join(names))
    return Reward(**reward)


def env_scenario(
    scenario: Scenario | CompiledScenario | dict | str | Path,
    overrides: Mapping[str, Any] | None = None,
    action: str = "nu",
) -> CompiledScenario:
    """The compiled scenario an environment runs, checked for what an environment supports.

    ``overrides`` are dotted paths (``"law.kg"``) or their keyword form (``"law__kg"``), as
    :func:`formationlab.simulate` takes them. Refused with a ConfigError: the sequential order
    (robot i would observe robots before it after they moved in the same tick, which agents
    acting at once cannot), timed events, and ``action="force"`` for a model other than the
    unicycle.

    Examples
    --------
    >>> env_scenario("line-forward", {"integration__duration": 1.0}).timing.n_ticks
    100
    >>> env_scenario("line-forward", {"comms.order": "sequential"})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: comms.order: got 'sequential', expected synchronous ...
    """
    from formationlab.simulation import prepare, to_scenario

    if isinstance(scenario, CompiledScenario):
        compiled = scenario
        if overrides:
            compiled = compiled.with_overrides(_dotted(overrides))
    else:
        sc = to_scenario(scenario)
        if overrides:
            sc = sc.with_overrides(_dotted(overrides))
        compiled = prepare(sc)
    sc = compiled.scenario
    if action not in ACTIONS:
        raise ConfigError("action", action, " or ".join(repr(a) for a in ACTIONS))
    if sc.comms.order != "synchronous":
        raise ConfigError(
            "comms.order", sc.comms.order,
            "synchronous (every agent acts on one snapshot of the team)",
        )  # fmt: skip
    if sc.events:
        raise ConfigError(
            "events", [e.at for e in sc.events], "no timed events in an environment",
            "change parameters between episodes instead",
        )  # fmt: skip
    if action == "force" and sc.model.name != "unicycle":
        raise ConfigError(
            "model.name", sc.model.name, "unicycle for action='force' (its inputs are F and τ)",
            "use action='nu' for any robot model",
        )  # fmt: skip
    return compiled


def _dotted(overrides: Mapping[str, Any]) -> dict[str, Any]:
    return {k.replace("__", "."): v for k, v in overrides.items()}


def episode_starts(
    compiled: CompiledScenario, seeds: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Initial states ``(B, N, S)`` and kernel seeds ``(B,)`` of the scenario run with each seed.

    The same draws, in the same order and arithmetic, as compiling the scenario with
    ``seed: s`` (``compiled.py``'s draws and initial-state pieces), vectorised over the seeds:
    ``tests/test_envs.py`` checks them against ``compiled.with_overrides({"seed": s})``.
    Unlike compiling, a start is not checked against the world.

    Examples
    --------
    >>> cs = env_scenario("line-forward")
    >>> state, seeds = episode_starts(cs, [cs.scenario.seed])
    >>> bool(np.array_equal(state[0], cs.state0))
    True
    """
    sc = compiled.scenario
    n = compiled.n_robots
    ini = sc.initial
    b = len(seeds)
    team_seed = np.empty(b, dtype=np.int64)
    if ini.states is not None:
        for k, s in enumerate(seeds):
            team_seed[k] = int(np.random.default_rng(_seed(s)).integers(0, 2**32 - 1))
        return np.repeat(np.asarray(compiled.state0)[None], b, axis=0), team_seed
    hand_noise = np.empty((b, n, 2))
    heading_noise = np.empty((b, n))
    for k, s in enumerate(seeds):
        rng = np.random.default_rng(_seed(s))
        hand_noise[k] = rng.standard_normal((n, 2))
        heading_noise[k] = rng.standard_normal(n)
        team_seed[k] = int(rng.integers(0, 2**32 - 1))
    frame = compiled.frame
    target = desired_hand(frame[0], compiled.shapes[0])
    hand = target[:, :2] + np.asarray(ini.offset) + ini.position_noise * hand_noise
    heading = frame[0, FR_PSI] + ini.heading_noise * heading_noise
    velocity = None
    if ini.match_velocity:
        velocity = np.broadcast_to(target[:, 2:4], (b, n, 2)).reshape(-1, 2)
    par = np.tile(compiled.robot_par, (b, 1))
    state = compiled.model.from_hand(par, hand.reshape(-1, 2), velocity, heading.reshape(-1))
    return state.reshape(b, n, -1), team_seed


def _seed(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ConfigError("seed", value, "a whole number ≥ 0")
    return int(value)


def action_bounds(
    compiled: CompiledScenario, action: str = "nu", nu_max: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Low and high ``(N, 2)`` of a team's action box.

    ``"nu"``: ``±nu_max`` on both axes; by default the largest hand acceleration the actuator
    limits let a robot at rest reach, ``max(F_max/m, τ_max·|L|/J)``, when both limits are set,
    else :data:`DEFAULT_NU_MAX`. ``"force"``: ``±limits.force`` and ``±limits.torque``; an
    unlimited input gets the one that gives ``nu_max`` at rest (``m·nu_max``, ``J·nu_max/|L|``).

    Examples
    --------
    >>> cs = env_scenario({"robots": {"count": 2}, "limits": {"force": 20.0, "torque": 2.0}})
    >>> action_bounds(cs)[1].tolist()              # F/m = 2, τ|L|/J = 1 [m/s²]
    [[2.0, 2.0], [2.0, 2.0]]
    >>> action_bounds(cs, "force")[1].tolist()
    [[20.0, 2.0], [20.0, 2.0]]
    """
    sc = compiled.scenario
    n = compiled.n_robots
    force, torque = sc.limits.force, sc.limits.torque
    m = np.array([r.m for r in sc.robots])
    J = np.array([r.J for r in sc.robots])
    L = np.abs(np.array([r.L for r in sc.robots]))
    if nu_max is None:
        if force is not None and torque is not None:
            nu_max = float(np.max(np.maximum(force / m, torque * L / J)))
        else:
            nu_max = DEFAULT_NU_MAX
    elif (
        isinstance(nu_max, bool)
        or not isinstance(nu_max, int | float)
        or not (math.isfinite(nu_max) and nu_max > 0)
    ):
        raise ConfigError("nu_max", nu_max, "a finite bound > 0 m/s²")
    if action == "nu":
        high = np.full((n, 2), float(nu_max))
    else:
        high = np.empty((n, 2))
        high[:, 0] = m * nu_max if force is None else force
        high[:, 1] = J * nu_max / L if torque is None else torque
    return -high, high


def observation_columns(max_degree: int) -> tuple[str, ...]:
    """Names of a robot's observation vector for a topology of ``max_degree``.

    Own measurement first (``eh`` the hand-point position error, ``ev`` the velocity error —
    the absolute hand velocity when ``law.feedforward`` is off), then one slot per neighbour
    (in the topology's order): ``present`` (1, or 0 for padding when robots have fewer
    neighbours than ``max_degree``) and the errors that neighbour last delivered.

    Examples
    --------
    >>> observation_columns(1)
    ('eh_x', 'eh_y', 'ev_x', 'ev_y', 'n1_present', 'n1_eh_x', 'n1_eh_y', 'n1_ev_x', 'n1_ev_y')
    """
    own = ("eh_x", "eh_y", "ev_x", "ev_y")
    slot = ("present", "eh_x", "eh_y", "ev_x", "ev_y")
    return own + tuple(f"n{s + 1}_{c}" for s in range(max_degree) for c in slot)


class TeamBatch:
    """``n_teams`` teams of one scenario, stepped by one compiled call per step.

    Parameters
    ----------
    compiled : CompiledScenario
        From :func:`env_scenario`.
    n_teams : int
        Batch size B.
    action : {"nu", "force"}
        What :meth:`act` receives per robot (see :data:`ACTIONS`).
    reward : Reward, mapping or None
        The reward weights (:class:`Reward`).
    nu_max : float, optional
        Bound of the ν box (:func:`action_bounds`).
    terminate_on_collision : bool
        End a team's episode when two discs (or a disc and the world) overlap. Off by default:
        the engine has no contact forces and runs through a contact, like ``formationlab run``;
        the reward penalises it.

    Attributes
    ----------
    obs : ndarray (B, N, D)
        Each robot's observation at its team's current tick (:func:`observation_columns`).
    reward : ndarray (B, N)
        Each robot's reward for the last tick its team acted on (0 after a start).
    terminated, truncated : ndarray (B,) of bool
        The team diverged (or collided, if asked); the team reached the scenario's duration.
    tick : ndarray (B,) of int
        The current control tick of every team.

    Examples
    --------
    >>> batch = TeamBatch(env_scenario({"robots": {"count": 2}}), 1, action="force")
    >>> batch.action_high.tolist()
    [[100.0, 20.0], [100.0, 20.0]]
    """

    def __init__(
        self,
        compiled: CompiledScenario,
        n_teams: int,
        *,
        action: str = "nu",
        reward: Reward | Mapping[str, float] | None = None,
        nu_max: float | None = None,
        terminate_on_collision: bool = False,
    ) -> None:
        from formationlab.simulation import engine_inputs

        if isinstance(n_teams, bool) or not isinstance(n_teams, int | np.integer) or n_teams < 1:
            raise ConfigError("num_envs", n_teams, "a whole number ≥ 1")
        if not isinstance(terminate_on_collision, bool):
            raise ConfigError("terminate_on_collision", terminate_on_collision, "True or False")
        compiled = env_scenario(compiled, action=action)
        self.compiled = compiled
        self.action = action
        self.weights = as_reward(reward)
        self.terminate_on_collision = terminate_on_collision
        self.action_low, self.action_high = action_bounds(compiled, action, nu_max)
        b = int(n_teams)
        self.n_teams = b
        n = compiled.n_robots
        self.n_robots = n
        inp = engine_inputs([compiled])
        g = compiled.timing
        self.dt = g.dt
        self.steps_per_tick = g.steps_per_tick
        self.n_ticks = g.n_ticks
        self.control_period = g.dt * g.steps_per_tick
        s = inp.state.shape[2]
        model = compiled.model
        self._functions = (
            function_value(model.hand_kernel, HAND_SIGNATURE),
            function_value(model.actuate_kernel, ACTUATE_SIGNATURE),
            function_value(model.advance_kernel, ADVANCE_SIGNATURE),
            function_value(model.view_kernel, VIEW_SIGNATURE),
        )
        self.nbr_ptr = np.ascontiguousarray(inp.nbr_ptr, dtype=np.int64)
        self.nbr_idx = np.ascontiguousarray(inp.nbr_idx, dtype=np.int64)
        degree = np.diff(self.nbr_ptr)
        self.max_degree = int(degree.max()) if n else 0
        self.obs_dim = N_OWN + N_SLOT * self.max_degree
        self.frames = np.ascontiguousarray(inp.frames)

        def rep(a: np.ndarray, dtype: Any) -> np.ndarray:
            return np.ascontiguousarray(np.repeat(np.asarray(a, dtype=dtype), b, axis=0))

        self.robot_par = rep(inp.robot_par, np.float64)
        self.shapes = rep(inp.shapes, np.float64)
        self.sw_int = rep(inp.sw_int, np.int64)
        self.sw_float = rep(inp.sw_float, np.float64)
        self.sw_geom = rep(inp.sw_geom, np.float64)
        self.sw_robots = rep(inp.sw_robots, np.uint8)
        self.team_int = rep(inp.team_int, np.int64)
        self.team_float = rep(inp.team_float, np.float64)
        self.radius = rep(compiled.radius[None], np.float64)
        lat = max(g.latency_own_steps, g.latency_neighbour_steps)
        depth = history_depth(lat, g.steps_per_tick)
        e = len(self.nbr_idx)
        self.state = np.zeros((b, n, s))
        self.history = np.zeros((b, depth, n, s))
        self.recv_h = np.zeros((b, e, 2))
        self.recv_v = np.zeros((b, e, 2))
        self.fire_time = np.full((b, inp.sw_int.shape[1]), np.nan)
        self.own_meas = np.zeros((b, n, s))
        self.ref = np.zeros((b, n, 6))
        self.own_err = np.zeros((b, n, 4))
        self._nb_err = np.zeros((b, n, 4))
        self._nb_meas = np.zeros((b, n, s))
        self._hv_all = np.zeros((b, n, 4))
        self._trace = np.zeros((b, n, g.steps_per_tick if depth > 1 else 0, s))
        self._scratch = np.zeros((b, 16))
        self.hand = np.zeros((b, n, 4))
        self.body = np.zeros((b, n, 5))
        self.err_sq = np.zeros((b, n))
        self.nu = np.full((b, n, 2), np.nan)
        self.u = np.zeros((b, n, N_U))
        self.obs = np.zeros((b, n, self.obs_dim))
        self.contact = np.zeros((b, n))
        self.reward = np.zeros((b, n))
        self._team_out = np.zeros((b, N_TEAM_OUT))
        self._pos = np.zeros((b, n, 2))
        self._clear = np.zeros((b, n))
        self.tick = np.zeros(b, dtype=np.int64)
        self.step = np.zeros(b, dtype=np.int64)
        self.started = np.zeros(b, dtype=bool)
        self._mode = np.zeros(b, dtype=np.uint8)
        self._zero_action = np.zeros((b, n, 2))
        w = self.weights
        self._weights = np.array([w.error, w.effort, w.collision, w.divergence])
        geometry = compiled.geometry
        rings = geometry.polygons
        self._ring_ptr = np.cumsum([0, *(len(r) for r in rings)]).astype(np.int64)
        self._ring_xy = np.ascontiguousarray(np.concatenate([*rings, np.empty((0, 2))]))
        self._segments = np.ascontiguousarray(geometry.segments, dtype=float).reshape(-1, 4)
        self._has_world = int(not geometry.empty)

    # ------------------------------------------------------------------ properties

    @property
    def formation_error(self) -> np.ndarray:
        """``(B,)`` true formation error ``sqrt(mean_i ‖h_i − h_i^d‖²)`` at the current tick [m]."""
        return self._team_out[:, TO_ERROR].copy()

    @property
    def diverged(self) -> np.ndarray:
        """``(B,)`` whether the engine's divergence check stops the team at this tick."""
        return self._team_out[:, TO_DIVERGED] > 0

    @property
    def terminated(self) -> np.ndarray:
        """``(B,)`` whether the team's episode ended at this tick: diverged (or, with
        ``terminate_on_collision``, a contact)."""
        return self._team_out[:, TO_TERMINATED] > 0

    @property
    def truncated(self) -> np.ndarray:
        """``(B,)`` whether the team reached the scenario's duration (and did not terminate)."""
        return self._team_out[:, TO_TRUNCATED] > 0

    # ------------------------------------------------------------------ stepping

    def start(self, teams: np.ndarray, seeds: Sequence[int]) -> None:
        """Begin new episodes (tick 0) for ``teams`` with one seed each; the others wait."""
        self.tick_teams(start=teams, seeds=seeds)

    def act(self, action: np.ndarray, teams: np.ndarray | None = None) -> None:
        """Apply ``action (B, N, 2)`` at the current tick of ``teams`` (default all)."""
        if teams is None and self.action == "nu":
            # the common case, kept lean: every team acts (a step of a vector environment)
            if int(self.tick.max()) >= self.n_ticks:
                raise ConfigError("action", "a team at its last tick", "reset() first")
            self._mode.fill(ACT)
            self._run(self._mode, self._action_array(action), self.n_teams)
            return
        self.tick_teams(action, act=np.arange(self.n_teams) if teams is None else teams)

    def tick_teams(
        self,
        action: np.ndarray | None = None,
        act: np.ndarray | None = None,
        start: np.ndarray | None = None,
        seeds: Sequence[int] | None = None,
    ) -> None:
        """One compiled call: teams in ``start`` begin an episode with ``seeds``, teams in
        ``act`` apply their rows of ``action`` and move one control tick (rows of other teams
        are ignored). Index arrays or boolean masks of length B."""
        mode = self._mode
        mode[:] = SKIP
        if act is not None:
            mode[act] = ACT
            if np.any(self.tick[mode == ACT] >= self.n_ticks):
                raise ConfigError("action", "a team at its last tick", "reset() first")
        if start is not None:
            start = np.flatnonzero(start) if np.asarray(start).dtype == bool else np.asarray(start)
            if seeds is None or len(seeds) != len(start):
                raise ConfigError("seeds", seeds, f"one seed per started team ({len(start)})")
            if len(start):
                state, team_seed = episode_starts(self.compiled, seeds)
                self.state[start] = state
                self.team_int[start, TI_SEED] = team_seed
                self.fire_time[start] = np.nan
                self.tick[start] = 0
                self.step[start] = 0
                # the measurement ring and the received messages need no clearing: a tick
                # reads only steps of its own episode, and tick 0 delivers every message
                mode[start] = START
        acting = mode == ACT
        saturated = None
        if action is None or not acting.any():
            action = self._zero_action
        else:
            action = self._action_array(action)
            if self.action == "force":
                clipped = np.clip(action, self.action_low, self.action_high)
                saturated = np.any(clipped != action, axis=-1)
                action = clipped
        busy = int(np.count_nonzero(mode))
        if busy:
            self._run(mode, action, busy)
        if saturated is not None:
            self.u[acting, :, U_SATURATED] = saturated[acting]
        self.started[mode == START] = True

    def _action_array(self, action: Any) -> np.ndarray:
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self._zero_action.shape:
            want = self._zero_action.shape
            raise ConfigError("action", f"an array of shape {arr.shape}", f"shape {want}")
        return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)

    def _run(self, mode: np.ndarray, action: np.ndarray, busy: int) -> None:
        hand, actuate, advance, view = self._functions
        args = (
            mode, int(self.action == "force"), action, self.state, self.robot_par, hand,
            actuate, advance, view, self.nbr_ptr, self.nbr_idx, self.frames, self.shapes,
            self.sw_int, self.sw_float, self.sw_geom, self.sw_robots, self.team_int,
            self.team_float, float(self.dt), int(self.steps_per_tick), int(self.n_ticks),
            self.tick, self.step, self.history, self.recv_h, self.recv_v, self.fire_time,
            self.own_meas, self.ref, self.own_err, self._nb_err, self._nb_meas, self._hv_all,
            self._trace, self._scratch, self.hand, self.body, self.err_sq, self.nu, self.u,
            self.obs, self.radius, self._weights, float(self.control_period),
            int(self.terminate_on_collision), self._segments, self._ring_xy, self._ring_ptr,
            self._has_world, self._pos, self._clear, self.contact, self.reward,
            self._team_out,
        )  # fmt: skip
        threads = nb.get_num_threads()
        if busy < PARALLEL_MIN_TEAMS or threads < 2:
            tick_teams_serial(*args)
            return
        # a team runs on one thread: more threads than teams only spin (the engine's rule)
        nb.set_num_threads(max(1, min(threads, busy)))
        try:
            tick_teams(*args)
        finally:
            nb.set_num_threads(threads)


class EpisodeSeeds:
    """Where each team's episode seeds come from: the seed given to ``reset``, else the next
    draw of the team's generator (seeded by the last seed given); an unseeded first episode
    runs the scenario's own ``seed`` (plus the team's index in a batch).

    Examples
    --------
    >>> seeds = EpisodeSeeds(7, 2)
    >>> seeds.take([0, 1]), seeds.take([0, 1], 100)
    ([7, 8], [100, 101])
    >>> seeds.take([1]) == [int(np.random.default_rng(101).integers(0, 2**31))]
    True
    """

    def __init__(self, first: int, n_teams: int) -> None:
        self._first = int(first)
        self._rngs: list[np.random.Generator | None] = [None] * n_teams

    def take(self, teams: Sequence[int], seed: int | Sequence[int] | None = None) -> list[int]:
        """Episode seeds for ``teams``: ``seed + k`` (or ``seed[k]``) for the k-th team listed,
        or each team's next draw when ``seed`` is None."""
        teams = [int(t) for t in teams]
        if seed is None:
            out = []
            for t in teams:
                rng = self._rngs[t]
                if rng is None:
                    out.append(self._seed(t, self._first + t))
                else:
                    out.append(int(rng.integers(0, 2**31)))
            return out
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            given = [int(seed) + k for k in range(len(teams))]
        else:
            given = list(seed)
            if len(given) != len(teams):
                raise ConfigError("seed", seed, f"one seed per environment ({len(teams)})")
        return [self._seed(t, s) for t, s in zip(teams, given, strict=True)]

    def _seed(self, team: int, seed: Any) -> int:
        seed = _seed(seed)
        self._rngs[team] = np.random.default_rng(seed)
        return seed

"""Gymnasium environments: one team (:class:`FormationEnv`) and a batch of teams stepped by the
batched kernel (:class:`FormationVectorEnv`).

A team's observation is its robots' observation rows stacked, ``(N, D)``
(:func:`~formationlab.envs.core.observation_columns`), its action the robots' actions stacked,
``(N, 2)``, its reward the mean of its robots' rewards
(:class:`~formationlab.envs.core.Reward`). The vector environment holds ``num_envs`` teams as
``(num_envs, N, …)`` arrays and moves all of them with one compiled call per step
(:class:`~formationlab.envs.core.TeamBatch`); every team keeps its own tick, so a finished
team starts its next episode while the others go on.

Autoreset follows Gymnasium 1.x's :class:`~gymnasium.vector.AutoresetMode`: ``NEXT_STEP``
by default (the step after a team terminated or truncated resets it: that step ignores the
team's action and returns its first observation with reward 0 and both flags false), or
``SAME_STEP`` (the ending step returns the new episode's first observation, the last one in
``infos["final_obs"]``, masked by ``infos["_final_obs"]``).

Seeds: ``reset(seed=s)`` runs team k's episode as the scenario with ``seed: s + k`` (a list
gives one seed per team); later episodes draw their seeds from a generator seeded by that
(:class:`~formationlab.envs.core.EpisodeSeeds`).

Examples
--------
>>> from formationlab.envs import vector_env
>>> envs = vector_env("line-forward", 4, integration__duration=0.05)
>>> obs, infos = envs.reset(seed=0)
>>> obs.shape, envs.single_action_space.shape
((4, 5, 14), (5, 2))
>>> for _ in range(6):
...     obs, rewards, terminations, truncations, infos = envs.step(np.zeros((4, 5, 2)))
>>> rewards.tolist(), truncations.tolist()     # step 6: the autoreset step
([0.0, 0.0, 0.0, 0.0], [False, False, False, False])
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from formationlab.compiled import CompiledScenario
from formationlab.envs.core import EpisodeSeeds, Reward, TeamBatch
from formationlab.errors import ConfigError
from formationlab.scenario import Scenario

__all__ = ["FormationEnv", "FormationVectorEnv"]


def _spaces(batch: TeamBatch) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, (batch.n_robots, batch.obs_dim), np.float64)
    act = spaces.Box(batch.action_low, batch.action_high, (batch.n_robots, 2), np.float64)
    return obs, act


class FormationEnv(gym.Env):
    """One team as a Gymnasium environment (:func:`formationlab.envs.gym_env`).

    Parameters
    ----------
    compiled : CompiledScenario
        The scenario (:func:`~formationlab.envs.core.env_scenario`).
    action, reward, nu_max, terminate_on_collision
        As :class:`~formationlab.envs.core.TeamBatch` takes them.

    Examples
    --------
    >>> from formationlab.envs.core import env_scenario
    >>> env = FormationEnv(env_scenario({"robots": {"count": 3},
    ...                                  "integration": {"duration": 0.1}}))
    >>> obs, info = env.reset(seed=1)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros((3, 2)))
    >>> obs.shape, reward <= 0.0, terminated, truncated
    ((3, 14), True, False, False)
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (Gymnasium's attribute)

    def __init__(
        self,
        compiled: CompiledScenario,
        *,
        action: str = "nu",
        reward: Reward | Mapping[str, float] | None = None,
        nu_max: float | None = None,
        terminate_on_collision: bool = False,
    ) -> None:
        self.batch = TeamBatch(
            compiled, 1, action=action, reward=reward, nu_max=nu_max,
            terminate_on_collision=terminate_on_collision,
        )  # fmt: skip
        self.observation_space, self.action_space = _spaces(self.batch)
        self.render_mode = None
        self._first = int(compiled.scenario.seed)
        self._started = False
        self.episode_seed: int | None = None

    @property
    def scenario(self) -> Scenario:
        """The scenario the environment runs."""
        return self.batch.compiled.scenario

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: the scenario run with ``seed``; without one, with a seed drawn from
        the environment's generator (the scenario's own seed for an unseeded first episode)."""
        super().reset(seed=seed)
        if seed is not None:
            episode = int(seed)
        elif not self._started and self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random(self._first)
            episode = self._first
        else:
            episode = int(self.np_random.integers(0, 2**31))
        self._started = True
        self.episode_seed = episode
        self.batch.start(np.zeros(1, dtype=np.int64), [episode])
        return self.batch.obs[0].copy(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The team's action ``(N, 2)`` at this tick → the next tick's observation, the mean
        reward of the robots, terminated, truncated, info (``formation_error`` [m] and
        ``robot_rewards (N,)``)."""
        if not self._started:
            raise ConfigError("step", "before reset", "reset() first")
        b = self.batch
        b.act(np.asarray(action, dtype=np.float64)[None])
        info = self._info()
        info["robot_rewards"] = b.reward[0].copy()
        return (
            b.obs[0].copy(), float(b.reward[0].mean()), bool(b.terminated[0]),
            bool(b.truncated[0]), info,
        )  # fmt: skip

    def _info(self) -> dict[str, Any]:
        return {"formation_error": float(self.batch.formation_error[0])}


class FormationVectorEnv(VectorEnv):
    """``num_envs`` teams as one Gymnasium vector env (:func:`formationlab.envs.vector_env`).

    Parameters
    ----------
    compiled : CompiledScenario
        The scenario of every team.
    num_envs : int
        The number of teams.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default) or ``SAME_STEP`` (``DISABLED`` is not offered).
    copy : bool
        Return copies of the observation array (default); False returns the batch's own array,
        overwritten by the next step.
    action, reward, nu_max, terminate_on_collision
        As :class:`~formationlab.envs.core.TeamBatch` takes them.

    Examples
    --------
    >>> from formationlab.envs.core import env_scenario
    >>> envs = FormationVectorEnv(env_scenario("line-forward"), 3, autoreset_mode="same-step")
    >>> envs.metadata["autoreset_mode"], envs.observation_space.shape
    (<AutoresetMode.SAME_STEP: 'SameStep'>, (3, 5, 14))
    """

    def __init__(
        self,
        compiled: CompiledScenario,
        num_envs: int,
        *,
        action: str = "nu",
        reward: Reward | Mapping[str, float] | None = None,
        nu_max: float | None = None,
        terminate_on_collision: bool = False,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = True,
    ) -> None:
        self.batch = TeamBatch(
            compiled, num_envs, action=action, reward=reward, nu_max=nu_max,
            terminate_on_collision=terminate_on_collision,
        )  # fmt: skip
        mode = _autoreset_mode(autoreset_mode)
        self.num_envs = self.batch.n_teams
        self.single_observation_space, self.single_action_space = _spaces(self.batch)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"render_modes": [], "autoreset_mode": mode}
        self.render_mode = None
        self.copy = bool(copy)
        self._seeds = EpisodeSeeds(compiled.scenario.seed, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._pending = False  # some team waits for its autoreset (NEXT_STEP)
        self._ready = False  # every team has been reset once
        self._everyone = np.ones(self.num_envs, dtype=bool)
        self._all = np.arange(self.num_envs)
        self.episode_seeds = np.full(self.num_envs, -1, dtype=np.int64)

    @property
    def scenario(self) -> Scenario:
        """The scenario every team runs."""
        return self.batch.compiled.scenario

    @property
    def autoreset_mode(self) -> AutoresetMode:
        return self.metadata["autoreset_mode"]

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start episodes: every team's, or those of ``options["reset_mask"]`` (a boolean
        ``(num_envs,)``). ``seed``: an int (team k gets ``seed + k``), one per team started,
        or None (each team's next seed)."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        teams = self._all
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.dtype != bool or mask.shape != (self.num_envs,):
                raise ConfigError(
                    "options.reset_mask", options["reset_mask"], f"booleans ({self.num_envs},)"
                )
            teams = np.flatnonzero(mask)
        seeds = self._seeds.take(teams, seed)
        self.batch.start(teams, seeds)
        self.episode_seeds[teams] = seeds
        self._autoreset[teams] = False
        self._pending = bool(self._autoreset.any())
        return self._obs(), {}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Every team's action ``(num_envs, N, 2)`` → observations ``(num_envs, N, D)``, team
        rewards, terminations, truncations ``(num_envs,)`` and infos (``formation_error``)."""
        b = self.batch
        if not self._ready:
            if not b.started.all():
                raise ConfigError("step", "before every team was reset", "reset() first")
            self._ready = True
        infos: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if self._pending:
                restart = np.flatnonzero(self._autoreset)
                seeds = self._seeds.take(restart)
                b.tick_teams(actions, act=~self._autoreset, start=restart, seeds=seeds)
                self.episode_seeds[restart] = seeds
            else:
                b.act(actions)
                restart = None
            terminated = b.terminated
            truncated = b.truncated
            if restart is not None:
                terminated[restart] = truncated[restart] = False
            np.logical_or(terminated, truncated, out=self._autoreset)
            self._pending = bool(self._autoreset.any())
        else:
            b.act(actions)
            terminated = b.terminated
            truncated = b.truncated
            done = np.flatnonzero(terminated | truncated)
            if len(done):
                final_obs = np.full(self.num_envs, None, dtype=object)
                final_info = {"formation_error": np.zeros(self.num_envs)}
                final_info["formation_error"][done] = b.formation_error[done]
                for k in done:
                    final_obs[k] = b.obs[k].copy()
                mask = np.zeros(self.num_envs, dtype=bool)
                mask[done] = True
                infos["final_obs"], infos["_final_obs"] = final_obs, mask
                final_info["_formation_error"] = mask.copy()
                infos["final_info"], infos["_final_info"] = final_info, mask.copy()
                seeds = self._seeds.take(done)
                b.start(done, seeds)
                self.episode_seeds[done] = seeds
        infos["formation_error"] = b.formation_error
        infos["_formation_error"] = self._everyone
        return self._obs(), b.reward.mean(axis=1), terminated, truncated, infos

    def _obs(self) -> np.ndarray:
        return self.batch.obs.copy() if self.copy else self.batch.obs

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    try:
        value = AutoresetMode(mode)
    except ValueError:
        value = {m.name.lower().replace("_", "-"): m for m in AutoresetMode}.get(str(mode))
    if value not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise ConfigError("autoreset_mode", mode, "AutoresetMode.NEXT_STEP or SAME_STEP")
    return value

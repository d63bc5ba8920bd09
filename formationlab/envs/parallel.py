"""A PettingZoo ``ParallelEnv``: one agent per robot, one step per control tick.

Agents ``robot_0 … robot_{N−1}`` (robot i + 1 of the scenario's files and plots) act at once at
every control tick of the scenario's physics (:class:`~formationlab.envs.core.TeamBatch`, the
engine's own tick). Each observes only what a robot of the paper knows: its own measured
hand-point error and velocity error (with the scenario's sensor noise and own latency) and the
messages its neighbours' errors arrived in (with the neighbour latency and packet loss; a lost
message leaves the last one received) — columns in
:func:`~formationlab.envs.core.observation_columns`. The episode ends for every agent at once:
terminated when the engine's divergence check stops the team, truncated at the scenario's
duration.

Examples
--------
>>> from formationlab.envs import parallel_env
>>> env = parallel_env("line-forward", integration__duration=0.1)
>>> obs, infos = env.reset(seed=3)
>>> env.agents[:2], obs["robot_0"].shape, env.action_space("robot_0").shape
(['robot_0', 'robot_1'], (14,), (2,))
>>> obs, rewards, terminations, truncations, infos = env.step(
...     {a: np.zeros(2) for a in env.agents})
>>> sorted(set(truncations.values())), env.num_agents
([False], 5)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from formationlab.compiled import CompiledScenario
from formationlab.envs.core import EpisodeSeeds, Reward, TeamBatch
from formationlab.errors import ConfigError
from formationlab.scenario import Scenario

__all__ = ["FormationParallelEnv"]


class FormationParallelEnv(ParallelEnv):
    """The PettingZoo environment of :func:`formationlab.envs.parallel_env`.

    Parameters
    ----------
    compiled : CompiledScenario
        The scenario (:func:`~formationlab.envs.core.env_scenario`).
    action, reward, nu_max, terminate_on_collision
        As :class:`~formationlab.envs.core.TeamBatch` takes them.

    Attributes
    ----------
    batch : TeamBatch
        The team (a batch of one): true states, references, inputs of the last tick.

    Examples
    --------
    >>> from formationlab.envs.core import env_scenario
    >>> env = FormationParallelEnv(env_scenario({"robots": {"count": 3}}))
    >>> env.possible_agents, env.state_space.shape
    (['robot_0', 'robot_1', 'robot_2'], (15,))
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (PettingZoo's class attribute)
        "name": "formationlab_formation_v0",
        "render_modes": [],
        "is_parallelizable": True,
    }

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
        n = self.batch.n_robots
        self.render_mode = None
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space = spaces.Box(-np.inf, np.inf, (self.batch.obs_dim,), np.float64)
        low, high = self.batch.action_low, self.batch.action_high
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {
            a: spaces.Box(low[i], high[i], (2,), np.float64)
            for i, a in enumerate(self.possible_agents)
        }
        self.state_space = spaces.Box(-np.inf, np.inf, (n * 5,), np.float64)
        self._seeds = EpisodeSeeds(compiled.scenario.seed, 1)
        self.episode_seed: int | None = None

    @property
    def scenario(self) -> Scenario:
        """The scenario the environment runs."""
        return self.batch.compiled.scenario

    def observation_space(self, agent: str) -> spaces.Box:
        """Robot ``agent``'s observation box: ``N_OWN + N_SLOT · max_degree`` float64."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """Robot ``agent``'s action box (:func:`~formationlab.envs.core.action_bounds`)."""
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode: the scenario run with ``seed`` (see
        :class:`~formationlab.envs.core.EpisodeSeeds` for ``seed=None``); ``options`` unused."""
        (self.episode_seed,) = self._seeds.take([0], None if seed is None else [seed])
        self.batch.start(np.zeros(1, dtype=np.int64), [self.episode_seed])
        self.agents = self.possible_agents[:]
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Every live agent's action at this tick → the next tick's observations, rewards,
        terminations, truncations and infos (``hand_error``: the robot's true error [m])."""
        if not self.agents:
            raise ConfigError("step", "after the episode ended", "reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ConfigError("actions", sorted(actions), "one action per live agent", missing[0])
        arr = np.empty((1, self.batch.n_robots, 2))
        for agent in self.agents:
            arr[0, self._index[agent]] = np.asarray(actions[agent], dtype=np.float64)
        b = self.batch
        b.act(arr)
        obs = self._observations()
        rewards = {a: float(b.reward[0, i]) for a, i in self._index.items()}
        term = bool(b.terminated[0])
        trunc = bool(b.truncated[0])
        error = np.sqrt(b.err_sq[0])
        infos = {a: {"hand_error": float(error[i])} for a, i in self._index.items()}
        terminations = dict.fromkeys(self.agents, term)
        truncations = dict.fromkeys(self.agents, trunc)
        if term or trunc:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state: every robot's true ``x, y, θ, v, ω`` (the model's view), flat."""
        return self.batch.body[0].ravel().copy()

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.batch.obs[0]
        return {a: obs[i].copy() for a, i in self._index.items()}

    def render(self) -> None:
        """No render modes (plot a rollout with :mod:`formationlab.viz` instead)."""
        return None

    def close(self) -> None:
        """Nothing to release."""

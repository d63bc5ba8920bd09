"""Reinforcement-learning environments over the engine's physics: PettingZoo and Gymnasium.

* :func:`parallel_env` — a PettingZoo ``ParallelEnv``, one agent per robot
  (``robot_0 … robot_{N−1}``), one step per control tick;
* :func:`vector_env` — a Gymnasium ``VectorEnv`` of ``num_envs`` teams moved by the batched
  compiled tick (thousands of teams at once), explicit seeds, autoreset;
* :func:`gym_env` — one team as a Gymnasium ``Env`` (observation and action: the team's robots
  stacked); also registered as ``formationlab/Formation-v0`` for ``gymnasium.make`` and
  ``gymnasium.make_vec``;
* :func:`law_policy` — a registered law (``coupled``, ``passivity``, ``saturated``) as a
  decentralised baseline policy, so "RL vs Eq. 3" is one loop.

Every environment steps the engine's own tick (:mod:`formationlab.envs._kernel`): a rollout of
``law_policy(name)`` through any of them is :func:`formationlab.simulate` of the scenario, to
the bit. docs/envs.md is the tutorial. Needs the ``rl`` extra (gymnasium, pettingzoo).

Examples
--------
>>> import numpy as np
>>> from formationlab import simulate
>>> from formationlab.envs import gym_env, law_policy
>>> env = gym_env("line-forward", integration__duration=1.0)
>>> policy = law_policy("coupled", env)
>>> obs, info = env.reset(seed=4)
>>> done = False
>>> while not done:
...     obs, reward, terminated, truncated, info = env.step(policy(obs))
...     done = terminated or truncated
>>> run = simulate("line-forward", integration__duration=1.0, seed=4)
>>> bool(np.array_equal(env.batch.body[0], run.log[-1, :, :5]))   # the same trajectory
True
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as exc:  # pragma: no cover - the rl extra is part of dev
    raise ImportError(
        "formationlab.envs needs gymnasium and pettingzoo: pip install 'formationlab[rl]'"
    ) from exc

from formationlab.compiled import CompiledScenario
from formationlab.envs.core import (
    ACTIONS,
    DEFAULT_NU_MAX,
    Reward,
    TeamBatch,
    env_scenario,
    observation_columns,
)
from formationlab.envs.parallel import FormationParallelEnv
from formationlab.envs.policy import LawPolicy, law_policy
from formationlab.envs.vector import FormationEnv, FormationVectorEnv
from formationlab.errors import ConfigError
from formationlab.scenario import Scenario

__all__ = [
    "ACTIONS",
    "DEFAULT_NU_MAX",
    "ENV_ID",
    "FormationEnv",
    "FormationParallelEnv",
    "FormationVectorEnv",
    "LawPolicy",
    "Reward",
    "TeamBatch",
    "gym_env",
    "law_policy",
    "observation_columns",
    "parallel_env",
    "vector_env",
]

#: The id under which :func:`gym_env` (and :func:`vector_env` as its vector entry point) is
#: registered with Gymnasium: ``gymnasium.make(ENV_ID, scenario="door-crossing")``.
ENV_ID = "formationlab/Formation-v0"

ScenarioLike = Scenario | CompiledScenario | dict | str | Path


def parallel_env(
    scenario: ScenarioLike,
    *,
    action: str = "nu",
    reward: Reward | Mapping[str, float] | None = None,
    nu_max: float | None = None,
    terminate_on_collision: bool = False,
    **overrides: Any,
) -> FormationParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``scenario``: one agent per robot, a step per tick.

    Parameters
    ----------
    scenario : Scenario, dict, path or built-in name
        What to run (synchronous order, no timed events).
    action : {"nu", "force"}
        ``"nu"``: each agent commands its hand point's acceleration ν [m/s²] (the
        environment adds the reference's ḧ^d when ``law.feedforward`` is on, as the engine
        adds it to a law's output; the robot model's linearization and actuator limits
        apply); ``"force"``: the unicycle's F [N] and τ [N·m], clipped to the limits.
    reward : Reward or mapping, optional
        Weights of formation error, effort and collisions and the divergence penalty
        (:class:`Reward`; defaults 1, 10⁻³, 10, 100).
    nu_max : float, optional
        Bound of the ν box [m/s²] (:func:`~formationlab.envs.core.action_bounds`).
    terminate_on_collision : bool
        End the episode when discs overlap (default: penalise only, as the engine runs on).
    **overrides
        Dotted-path scenario replacements with ``__`` for dots, e.g. ``law__kg=2.0``.

    Returns
    -------
    FormationParallelEnv

    Examples
    --------
    >>> env = parallel_env("door-crossing", integration__duration=0.2)
    >>> obs, infos = env.reset(seed=0)
    >>> len(env.agents), env.observation_space("robot_4").shape
    (5, (14,))
    """
    compiled = env_scenario(scenario, overrides, action)
    return FormationParallelEnv(
        compiled, action=action, reward=reward, nu_max=nu_max,
        terminate_on_collision=terminate_on_collision,
    )  # fmt: skip


def gym_env(
    scenario: ScenarioLike,
    *,
    action: str = "nu",
    reward: Reward | Mapping[str, float] | None = None,
    nu_max: float | None = None,
    terminate_on_collision: bool = False,
    render_mode: str | None = None,
    **overrides: Any,
) -> FormationEnv:
    """One team of ``scenario`` as a Gymnasium ``Env``: observation ``(N, D)``, action
    ``(N, 2)``, reward the mean of the robots' (parameters as :func:`parallel_env`;
    ``render_mode`` must be None).

    Examples
    --------
    >>> env = gym_env("line-forward", action="force", limits__force=50.0, limits__torque=5.0)
    >>> env.action_space.high[0].tolist()
    [50.0, 5.0]
    """
    _no_render(render_mode)
    compiled = env_scenario(scenario, overrides, action)
    return FormationEnv(
        compiled, action=action, reward=reward, nu_max=nu_max,
        terminate_on_collision=terminate_on_collision,
    )  # fmt: skip


def vector_env(
    scenario: ScenarioLike,
    num_envs: int,
    *,
    action: str = "nu",
    reward: Reward | Mapping[str, float] | None = None,
    nu_max: float | None = None,
    terminate_on_collision: bool = False,
    autoreset_mode: Any = gymnasium.vector.AutoresetMode.NEXT_STEP,
    copy: bool = True,
    render_mode: str | None = None,
    **overrides: Any,
) -> FormationVectorEnv:
    """``num_envs`` teams of ``scenario`` as one Gymnasium ``VectorEnv`` on the batched kernel.

    Observations ``(num_envs, N, D)``, actions ``(num_envs, N, 2)``, rewards, terminations
    and truncations ``(num_envs,)``; one compiled call per step for the whole batch. Seeds:
    ``reset(seed=s)`` gives team k the scenario's run with ``seed: s + k``. Autoreset:
    Gymnasium's ``NEXT_STEP`` (default) or ``SAME_STEP`` (:mod:`formationlab.envs.vector`).
    Other parameters as :func:`parallel_env`; ``copy=False`` returns the batch's own
    observation array (no copy per step).

    Examples
    --------
    >>> envs = vector_env("line-forward", 1024)
    >>> obs, infos = envs.reset(seed=0)
    >>> obs.shape, envs.episode_seeds[:3].tolist()
    ((1024, 5, 14), [0, 1, 2])
    """
    _no_render(render_mode)
    compiled = env_scenario(scenario, overrides, action)
    return FormationVectorEnv(
        compiled, num_envs, action=action, reward=reward, nu_max=nu_max,
        terminate_on_collision=terminate_on_collision, autoreset_mode=autoreset_mode, copy=copy,
    )  # fmt: skip


def _no_render(render_mode: str | None) -> None:
    """``render_mode`` (which ``gymnasium.make`` may pass) must be None: nothing renders here
    (plot a rollout with :mod:`formationlab.viz`)."""
    if render_mode is not None:
        raise ConfigError("render_mode", render_mode, "None (the environments do not render)")


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="formationlab.envs:gym_env",
            vector_entry_point="formationlab.envs:vector_env",
            kwargs={"scenario": "line-forward"},
        )


_register()

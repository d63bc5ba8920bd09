"""Train a decentralised formation controller with Stable-Baselines3 against
``formationlab.envs.parallel_env`` and compare it with Eq. 3 on the same episodes.

    python scripts/train_sb3.py [--scenario line-forward] [--steps 200000] [--json]

Stable-Baselines3 (and torch, SuperSuit) are not formationlab dependencies: run this from an
environment that has them and formationlab installed, e.g.::

    python -m venv /tmp/peers && /tmp/peers/bin/pip install stable-baselines3 supersuit \\
        -e ".[rl]"
    /tmp/peers/bin/python scripts/train_sb3.py

The robots share one policy (parameter sharing, the usual way to train a decentralised
controller with a single-agent library): SuperSuit turns the PettingZoo env into a vector env
with one entry per robot, each acting on its own observation only (its measured errors and
its neighbours' messages), and PPO trains the shared MLP. The trained policy, Eq. 3
(``law_policy("coupled")``) and a zero action are then rolled out through the same
``parallel_env`` with the same evaluation seeds; printed: each one's mean episode return (the
env's default reward, team mean per tick, summed over the episode).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def rollout(env, act, seeds) -> float:
    """Mean episode return of ``act(obs) → actions`` over the evaluation seeds."""
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total = 0.0
        while env.agents:
            obs, rewards, _, _, _ = env.step(act(obs))
            total += sum(rewards.values()) / max(len(rewards), 1)
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenario", default="line-forward")
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    from formationlab.envs import law_policy, parallel_env

    def make():
        return parallel_env(args.scenario, integration__duration=args.duration)

    train = ss.pettingzoo_env_to_vec_env_v1(make())
    train = ss.concat_vec_envs_v1(train, 4, num_cpus=0, base_class="stable_baselines3")
    # (SuperSuit's vector env has no seed() for PPO(seed=…) to call: torch and numpy seeded
    # here; the training episodes follow the scenario's seeds)
    set_random_seed(args.seed)
    # a small initial action spread: ν of ±1 m/s² at random throws a team far off its slots
    model = PPO("MlpPolicy", train, n_steps=1024, batch_size=2048, learning_rate=3e-4,
                gamma=0.98, policy_kwargs={"log_std_init": -1.5}, verbose=0)  # fmt: skip
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    wall = time.perf_counter() - t0

    env = make()
    seeds = list(range(100, 110))

    def learned(obs):
        return {a: model.predict(o, deterministic=True)[0] for a, o in obs.items()}

    eq3 = law_policy("coupled", env)

    def zero(obs):
        return {a: np.zeros(env.action_space(a).shape) for a in obs}

    out = {"scenario": args.scenario, "duration_s": args.duration, "train_steps": args.steps,
           "train_wall_s": wall}  # fmt: skip
    for name, act in (("ppo", learned), ("eq3", eq3), ("zero", zero)):
        out[f"{name}_return"] = rollout(env, act, seeds)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k:>16}: {v}")


if __name__ == "__main__":
    main()

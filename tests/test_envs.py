"""The RL environments: API checkers, the engine's trajectory to the bit, seeds, locality,
batching, autoreset, rewards and refusals (formationlab.envs)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from pettingzoo.test import parallel_api_test

from formationlab import simulate
from formationlab.envs import (
    ENV_ID,
    Reward,
    gym_env,
    law_policy,
    observation_columns,
    parallel_env,
    vector_env,
)
from formationlab.envs.core import TeamBatch, env_scenario, episode_starts
from formationlab.errors import ConfigError
from formationlab.layout import LOG_BODY, LOG_DESIRED, LOG_F, LOG_HAND, LOG_NU, LOG_TAU, TI_SEED

#: latency on both paths (different), packet loss and sensor noise: every path of a message
LOSSY = {
    "comms.latency_own": 0.02,
    "comms.latency_neighbour": 0.05,
    "comms.loss": 0.3,
    "noise.position": 0.01,
    "noise.heading": 0.005,
    "noise.speed": 0.01,
}


def _short(name: str, duration: float, **extra) -> dict:
    return {"integration.duration": duration, **extra}


def _row(batch: TeamBatch) -> np.ndarray:
    """Team 0's state at its current tick in the engine log's layout (inputs: NaN)."""
    n = batch.n_robots
    row = np.full((n, 19), np.nan)
    row[:, LOG_BODY : LOG_BODY + 5] = batch.body[0]
    row[:, LOG_HAND : LOG_HAND + 4] = batch.hand[0]
    row[:, LOG_DESIRED : LOG_DESIRED + 6] = batch.ref[0]
    return row


def _inputs(row: np.ndarray, batch: TeamBatch) -> None:
    row[:, LOG_F] = batch.u[0, :, 2]
    row[:, LOG_TAU] = batch.u[0, :, 3]
    row[:, LOG_NU : LOG_NU + 2] = batch.nu[0]


def _rollout_parallel(env, policy, seed=None) -> np.ndarray:
    """A rollout through the PettingZoo API, as engine log rows (one per tick)."""
    obs, _ = env.reset(seed=seed)
    batch = env.unwrapped.batch
    rows = []
    while env.agents:
        row = _row(batch)
        obs, *_ = env.step(policy(obs))
        _inputs(row, batch)
        rows.append(row)
    rows.append(_row(batch))  # the last tick: logged, never acted on
    return np.stack(rows)


def _compare_with_log(rows: np.ndarray, log: np.ndarray) -> None:
    assert rows.shape == log.shape
    # the last row's inputs are never computed (the engine logs NaN or stale values there)
    rows = rows.copy()
    rows[-1, :, LOG_F : LOG_NU + 2] = log[-1, :, LOG_F : LOG_NU + 2]
    np.testing.assert_allclose(rows, log, rtol=0, atol=1e-9)
    assert np.array_equal(rows, log)  # in fact to the bit: the engine's arithmetic


# ----------------------------------------------------------------------------- API checkers


@pytest.mark.parametrize("action", ["nu", "force"])
def test_parallel_api_test_passes(action):
    env = parallel_env(
        "line-forward", action=action, limits__force=60.0, limits__torque=6.0,
        **{k.replace(".", "__"): v for k, v in LOSSY.items()}, integration__duration=0.2,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the test's own warnings are failures too
        parallel_api_test(env, num_cycles=40)


def _quiet_check_env(env) -> None:
    """check_env, failing on every warning but the infinite observation bounds (measured
    errors are unbounded: Gaussian noise, a diverging team)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=env.spec is None)
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []


def test_check_env_passes_on_the_single_team_env():
    _quiet_check_env(gym_env("line-forward", integration__duration=0.2))
    _quiet_check_env(gym_env("door-crossing", action="force", integration__duration=0.2))


def test_registered_with_gymnasium():
    env = gym.make(ENV_ID, scenario="latency-oscillation", integration__duration=0.2)
    _quiet_check_env(env.unwrapped)
    policy = law_policy("coupled", env)  # through the wrappers: the scenario's gains
    obs, _ = env.reset(seed=0)
    assert env.step(policy(obs))[0].shape == (5, 14)
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert envs.observation_space.shape == (3, 5, 14)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


def test_spaces_and_columns():
    env = parallel_env("line-forward", topology="chain", limits__force=20.0, limits__torque=2.0)
    assert env.observation_space("robot_0").shape == (len(observation_columns(2)),)
    assert env.action_space("robot_3").high.tolist() == [2.0, 2.0]  # max(F/m, τ|L|/J)
    obs, _ = env.reset()
    # a chain's end robots have one neighbour: the second slot is padding
    assert obs["robot_0"][4] == 1.0 and obs["robot_0"][9] == 0.0
    assert obs["robot_2"][9] == 1.0
    force = gym_env("line-forward", action="force", limits__torque=3.0)
    assert force.action_space.high[0].tolist() == [100.0, 3.0]  # F unlimited: m·nu_max


# ------------------------------------------------------- the engine's trajectory, to the bit


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("line-forward", {}),  # no latency, no loss: initial noise only
        ("latency-oscillation", {}),  # 0.345 s on both paths
        ("line-forward", LOSSY),
        ("line-forward", {**LOSSY, "law.feedforward": False}),
        ("line-forward", {**LOSSY, "topology": "chain"}),  # padded neighbour slots
    ],
)
def test_coupled_rollout_equals_simulate(name, overrides):
    sc = env_scenario(name, _short(name, 2.0, **overrides)).scenario
    env = parallel_env(sc)
    rows = _rollout_parallel(env, law_policy("coupled", env))
    _compare_with_log(rows, simulate(sc).log)


def test_coupled_rollout_equals_simulate_through_planned_switches():
    # the door crossing's first switch fires when robot 1 is 6 m from the door (t ≈ 30.9 s)
    sc = env_scenario("door-crossing", {"integration.duration": 32.0}).scenario
    res = simulate(sc)
    assert res.switch_times[0] is not None
    env = parallel_env(sc)
    _compare_with_log(_rollout_parallel(env, law_policy("coupled", env)), res.log)


@pytest.mark.parametrize("law", ["passivity", "saturated"])
def test_other_laws_equal_simulate(law):
    # the passivity filter starts from the measured error (the engine's from the true one):
    # the same without sensor noise
    over = _short("latency-oscillation", 2.0, **{"law.name": law, "comms.loss": 0.2})
    sc = env_scenario("latency-oscillation", over).scenario
    env = parallel_env(sc)
    _compare_with_log(_rollout_parallel(env, law_policy(law, env)), simulate(sc).log)


def test_rollout_equals_formationlab_run(tmp_path):
    import pyarrow.parquet as pq
    from typer.testing import CliRunner

    from formationlab.cli import app

    sets = ["integration.duration=1.0", "comms.loss=0.2", "noise.position=0.01"]
    args = ["run", "latency-oscillation", "--out", str(tmp_path / "run"), "--no-plots", "-q"]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "run" / "trajectory.parquet").to_pandas()
    over = {k: float(v) for k, v in (s.split("=") for s in sets)}
    env = parallel_env("latency-oscillation", **{k.replace(".", "__"): v for k, v in over.items()})
    rows = _rollout_parallel(env, law_policy("coupled", env))
    from formationlab.layout import LOG_COLUMNS

    n = env.batch.n_robots
    for c, column in enumerate(LOG_COLUMNS):
        ours = rows[:, :, c]
        theirs = table[column].to_numpy().reshape(-1, n)
        if column in ("F", "tau", "nu_x", "nu_y"):
            ours, theirs = ours[:-1], theirs[:-1]
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9, err_msg=column)


def test_force_actions_replay_the_inputs_of_a_nu_rollout():
    over = _short("line-forward", 1.0, **LOSSY)
    a = gym_env("line-forward", **{k.replace(".", "__"): v for k, v in over.items()})
    b = gym_env("line-forward", action="force",
                **{k.replace(".", "__"): v for k, v in over.items()})  # fmt: skip
    policy = law_policy("coupled", a)
    obs, _ = a.reset(seed=2)
    b.reset(seed=2)
    for _ in range(50):
        obs, *_ = a.step(policy(obs))
        b.step(a.batch.u[0, :, 2:4].copy())  # the F, τ the linearization produced
        assert np.array_equal(a.batch.state, b.batch.state)
        assert np.array_equal(a.batch.obs, b.batch.obs)


def test_force_actions_are_clipped_to_the_limits():
    env = gym_env("line-forward", action="force", limits__force=5.0, limits__torque=1.0)
    env.reset(seed=0)
    env.step(np.tile([50.0, -0.5], (5, 1)))
    u = env.batch.u[0]
    assert u[:, 2].tolist() == [5.0] * 5 and u[:, 3].tolist() == [-0.5] * 5
    assert u[:, 4].tolist() == [1.0] * 5  # saturated


# ------------------------------------------------------------------------------ seeds


def _random_rollout(env, seed, steps=15, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [np.stack(list(obs.values()))]
    rewards = []
    for _ in range(steps):
        actions = {a: rng.uniform(-1.0, 1.0, 2) for a in env.agents}
        obs, rew, *_ = env.step(actions)
        out.append(np.stack(list(obs.values())))
        rewards.append(list(rew.values()))
    return np.stack(out), np.array(rewards)


def test_same_seed_same_episode_different_seed_differs():
    over = {k.replace(".", "__"): v for k, v in LOSSY.items()}
    env = parallel_env("line-forward", integration__duration=1.0, **over)
    obs_a, rew_a = _random_rollout(env, 5)
    obs_b, rew_b = _random_rollout(parallel_env("line-forward", integration__duration=1.0,
                                                **over), 5)  # fmt: skip
    assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b)
    obs_c, rew_c = _random_rollout(env, 6)
    assert not np.array_equal(obs_c, obs_a) and not np.array_equal(rew_c, rew_a)


def test_seed_acts_only_through_noise_and_loss():
    # no random start, no sensor noise, no loss: the seed changes nothing
    plain = {
        "initial__position_noise": 0.0, "initial__heading_noise": 0.0,
        "integration__duration": 0.5,
    }  # fmt: skip
    a, _ = _random_rollout(parallel_env("line-forward", **plain), 1)
    b, _ = _random_rollout(parallel_env("line-forward", **plain), 2)
    assert np.array_equal(a, b)
    # packet loss alone: tick 0 delivers every message, then the seeds' losses differ
    lossy = {**plain, "comms__loss": 0.5}
    a, _ = _random_rollout(parallel_env("line-forward", **lossy), 1)
    b, _ = _random_rollout(parallel_env("line-forward", **lossy), 2)
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a, b)
    # sensor noise alone: the very first observation differs already
    noisy = {**plain, "noise__position": 0.01}
    a, _ = _random_rollout(parallel_env("line-forward", **noisy), 1)
    b, _ = _random_rollout(parallel_env("line-forward", **noisy), 2)
    assert not np.array_equal(a[0], b[0])


def test_unseeded_resets_follow_the_scenario_seed():
    env = gym_env("line-forward", seed=9)
    env.reset()
    assert env.episode_seed == 9  # an unseeded first episode is the scenario's run
    env.reset()
    second = env.episode_seed
    again = gym_env("line-forward", seed=9)
    again.reset(seed=9)
    again.reset()
    assert again.episode_seed == second


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("line-forward", {}),
        ("door-crossing", {"model.name": "diff_drive"}),
        ("line-forward", {"model.name": "double_integrator", "initial.match_velocity": False}),
        ("line-forward", {"initial.states": [[0.0, 2.0 * k, 0.1, 0.0, 0.0] for k in range(5)]}),
    ],
)
def test_episode_starts_are_the_compiled_starts(name, overrides):
    cs = env_scenario(name, overrides)
    seeds = [0, 3, 12345]
    state, team_seed = episode_starts(cs, seeds)
    for k, s in enumerate(seeds):
        other = cs.with_overrides({"seed": s})
        assert np.array_equal(state[k], other.state0)
        assert team_seed[k] == other.team_int[TI_SEED]


# ------------------------------------------------------------------------------ locality


def test_observation_holds_only_local_information():
    # a ring of 5: robot 0 hears robots 1 and 4; robot 2 is no neighbour of robot 0
    env_a = parallel_env("line-forward", integration__duration=1.0)
    env_b = parallel_env("line-forward", integration__duration=1.0)
    actions = {f"robot_{i}": np.array([0.1 * i, -0.2]) for i in range(5)}
    env_a.reset(seed=1)
    env_b.reset(seed=1)
    for _ in range(3):
        env_a.step(actions)
        env_b.step(actions)
    env_b.batch.state[0, 2, :2] += (0.7, -0.4)  # robot 2 is pushed
    obs_a, *_ = env_a.step(actions)
    obs_b, *_ = env_b.step(actions)
    for agent in ("robot_0", "robot_4"):
        assert np.array_equal(obs_a[agent], obs_b[agent]), agent
    for agent in ("robot_1", "robot_2", "robot_3"):  # robot 2 itself and its neighbours
        assert not np.array_equal(obs_a[agent], obs_b[agent]), agent
    # and what robot 1 sees differs in the slot of robot 2's message only
    changed = np.flatnonzero(obs_a["robot_1"] != obs_b["robot_1"])
    assert set(changed) <= set(range(9, 14))  # robot 1's second slot: the edge from robot 2


def test_law_policy_is_decentralised():
    env = vector_env("line-forward", 2, **{k.replace(".", "__"): v for k, v in LOSSY.items()})
    obs, _ = env.reset(seed=0)
    for name in ("coupled", "passivity", "saturated"):
        policy = law_policy(name, env)
        base = policy(obs)
        policy.reset()
        pushed = obs.copy()
        pushed[1, 3] += 1.0  # robot 3 of team 1 sees something else
        nu = policy(pushed)
        differs = np.any(nu != base, axis=-1)
        assert differs.tolist() == [[False] * 5, [False, False, False, True, False]], name


def test_policy_on_dicts_equals_policy_on_arrays():
    env = parallel_env("latency-oscillation", law__name="passivity")
    obs, _ = env.reset()
    by_dict = law_policy("passivity", env)
    by_array = law_policy("passivity", env)
    for _ in range(5):
        nu = by_dict(obs)
        assert np.array_equal(np.stack(list(nu.values())), by_array(np.stack(list(obs.values()))))
        obs, *_ = env.step(nu)


# ------------------------------------------------------------------------- vector env


def test_vector_env_equals_single_envs():
    over = {k.replace(".", "__"): v for k, v in LOSSY.items()}
    seeds = [11, 12, 13]
    envs = vector_env("line-forward", 3, integration__duration=1.0, **over)
    singles = [gym_env("line-forward", integration__duration=1.0, **over) for _ in seeds]
    obs, _ = envs.reset(seed=seeds)
    for k, env in enumerate(singles):
        assert np.array_equal(obs[k], env.reset(seed=seeds[k])[0])
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-1.0, 1.0, (3, 5, 2))
        obs, rew, term, trunc, _ = envs.step(actions)
        for k, env in enumerate(singles):
            o, r, te, tr, _ = env.step(actions[k])
            assert np.array_equal(obs[k], o) and rew[k] == r and term[k] == te and trunc[k] == tr


def test_vector_env_runs_the_law_like_simulate_batch():
    from formationlab.simulation import simulate_batch

    sc = env_scenario("line-forward", _short("line-forward", 1.0, **LOSSY)).scenario
    envs = vector_env(sc, 3)
    policy = law_policy("coupled", envs)
    obs, _ = envs.reset(seed=[4, 5, 6])
    for _ in range(envs.batch.n_ticks):
        obs, *_ = envs.step(policy(obs))
    runs = simulate_batch([sc.with_overrides({"seed": s}) for s in (4, 5, 6)])
    for k, run in enumerate(runs):
        assert np.array_equal(envs.batch.body[k], run.log[-1, :, :5])


def test_parallel_and_serial_kernels_agree(monkeypatch):
    import formationlab.envs.core as core

    over = {k.replace(".", "__"): v for k, v in LOSSY.items()}

    def run(min_teams):
        monkeypatch.setattr(core, "PARALLEL_MIN_TEAMS", min_teams)
        # 20 teams: two chunks of the parallel kernel; team 3 is driven to diverge
        envs = vector_env("door-crossing", 20, integration__duration=0.3, **over)
        obs, _ = envs.reset(seed=3)
        policy = law_policy("coupled", envs)
        out = []
        for _ in range(40):  # through the truncation at tick 30 and the autoreset after it
            actions = policy(obs)
            actions[3] = 1e6
            obs, rew, term, trunc, infos = envs.step(actions)
            out.append((obs, rew, term, trunc, infos["formation_error"], envs.batch.tick.copy()))
        return out, envs.batch.state.copy()

    (parallel, state_p), (serial, state_s) = run(1), run(10**9)
    assert np.array_equal(state_p, state_s, equal_nan=True)
    for a, b in zip(parallel, serial, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y, equal_nan=True)
    assert any(step[2][3] for step in parallel)  # team 3 diverged
    assert any(step[3][0] for step in parallel)  # the others truncated


def _next_seeds(seeds):
    return [int(np.random.default_rng(s).integers(0, 2**31)) for s in seeds]


def test_next_step_autoreset():
    envs = vector_env("line-forward", 4, integration__duration=0.05)  # 5 ticks
    obs, _ = envs.reset(seed=0)
    zeros = np.zeros((4, 5, 2))
    for step in range(5):
        obs, rew, term, trunc, _ = envs.step(zeros)
        assert trunc.tolist() == [step == 4] * 4 and not term.any()
    final = obs.copy()
    obs, rew, term, trunc, _ = envs.step(np.full((4, 5, 2), 100.0))  # ignored: the reset step
    assert rew.tolist() == [0.0] * 4 and not term.any() and not trunc.any()
    assert envs.episode_seeds.tolist() == _next_seeds([0, 1, 2, 3])
    fresh = vector_env("line-forward", 4, integration__duration=0.05)
    assert np.array_equal(obs, fresh.reset(seed=list(envs.episode_seeds))[0])
    assert not np.array_equal(obs, final)
    assert envs.batch.tick.tolist() == [0] * 4


def test_next_step_autoreset_of_one_diverging_team():
    envs = vector_env(
        "line-forward", 3, integration__duration=1.0, metrics__divergence_threshold=2.0,
        initial__position_noise=0.0, initial__heading_noise=0.0,
    )  # fmt: skip
    envs.reset(seed=0)
    actions = np.zeros((3, 5, 2))
    actions[1] = 10.0  # team 1 is driven away
    for _ in range(100):
        _, _, term, trunc, _ = envs.step(actions)
        if term.any():
            break
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert envs.batch.reward[1].tolist() == [-100.0] * 5  # the divergence penalty
    ticks = envs.batch.tick.copy()
    _, rew, term, _, _ = envs.step(actions)
    assert envs.batch.tick.tolist() == [ticks[0] + 1, 0, ticks[2] + 1]
    assert rew[1] == 0.0 and not term.any()


def test_same_step_autoreset():
    envs = vector_env("line-forward", 2, integration__duration=0.05, autoreset_mode="same-step")
    obs, _ = envs.reset(seed=[3, 8])
    for _ in range(4):
        envs.step(np.zeros((2, 5, 2)))
    last = envs.batch.obs.copy()
    obs, _, _, trunc, infos = envs.step(np.zeros((2, 5, 2)))
    assert trunc.all() and infos["_final_obs"].all()
    assert not np.array_equal(infos["final_obs"][0], last[0])  # the tick after, not before
    fresh = vector_env("line-forward", 2, integration__duration=0.05)
    assert np.array_equal(obs, fresh.reset(seed=_next_seeds([3, 8]))[0])
    assert envs.batch.tick.tolist() == [0, 0]


def test_partial_reset_with_a_mask():
    envs = vector_env("line-forward", 3)
    envs.reset(seed=0)
    envs.step(np.zeros((3, 5, 2)))
    envs.reset(seed=[7], options={"reset_mask": np.array([False, True, False])})
    assert envs.batch.tick.tolist() == [1, 0, 1] and envs.episode_seeds.tolist() == [0, 7, 2]


# ------------------------------------------------------------------------------ rewards


def test_reward_is_the_documented_formula():
    weights = Reward(error=2.0, effort=0.5, collision=3.0)
    env = gym_env("line-forward", reward=weights, integration__duration=0.5)
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.ones((5, 2)))
    b = env.batch
    f, tau = b.u[0, :, 2], b.u[0, :, 3]
    expected = -0.01 * (2.0 * b.err_sq[0] + 0.5 * (f**2 + tau**2) + 3.0 * b.contact[0])
    np.testing.assert_allclose(info["robot_rewards"], expected, rtol=1e-15)
    assert reward == pytest.approx(expected.mean(), rel=1e-15)


def test_a_blow_up_gives_the_penalty_and_finite_observations():
    env = gym_env("line-forward", reward={"divergence": 7.0})
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.full((5, 2), 1e300))
    assert not np.isfinite(info["formation_error"])  # the robots blew up within the tick
    assert terminated and not truncated and reward == -7.0
    assert np.isfinite(obs).all()


def test_collisions_are_penalised_and_may_terminate():
    states = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.4, 0.0, 0.0, 0.0, 0.0], [0.0, 6.0, 0.0, 0.0, 0.0]]
    over = {"robots": {"count": 3}, "initial": {"states": states}}
    env = parallel_env(over)
    env.reset()
    _, rewards, term, *_ = env.step({a: np.zeros(2) for a in env.agents})
    assert env.batch.contact[0].tolist() == [1.0, 1.0, 0.0]
    assert rewards["robot_0"] < -0.1 and not any(term.values())
    stop = parallel_env(over, terminate_on_collision=True)
    stop.reset()
    _, _, term, *_ = stop.step({a: np.zeros(2) for a in stop.agents})
    assert all(term.values()) and stop.agents == []


def test_world_contacts_count():
    env = gym_env("obstacle-avoidance", reward={"error": 0.0, "effort": 0.0})
    env.reset(seed=0)
    geometry = env.batch.compiled.geometry
    inside = geometry.polygons[0].mean(axis=0)  # the centre of the obstacle
    env.batch.state[0, 0, :2] = inside
    robot_rewards = env.step(np.zeros((5, 2)))[4]["robot_rewards"]
    assert env.batch.contact[0].tolist() == [1.0, 0.0, 0.0, 0.0, 0.0]  # the world's
    assert robot_rewards[0] == pytest.approx(-0.01 * 10.0) and robot_rewards[1] == 0.0


# ------------------------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"comms__order": "sequential"}, "comms.order"),
        ({"events": [{"at": 1.0, "set": {"law.kg": 2.0}}]}, "events"),
        ({"action": "force", "model__name": "double_integrator"}, "model.name"),
        ({"action": "torque"}, "action"),
        ({"reward": {"error": -1.0}}, "reward.error"),
        ({"reward": {"errors": 1.0}}, "reward.errors"),
        ({"nu_max": 0.0}, "nu_max"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_input_is_a_config_error(kwargs, field):
    with pytest.raises(ConfigError) as err:
        gym_env("line-forward", **kwargs).reset()
    assert err.value.field == field


def test_bad_batch_and_action_shapes():
    with pytest.raises(ConfigError, match="num_envs"):
        vector_env("line-forward", 0)
    envs = vector_env("line-forward", 2)
    with pytest.raises(ConfigError, match="reset"):
        envs.step(np.zeros((2, 5, 2)))
    envs.reset()
    with pytest.raises(ConfigError, match="shape"):
        envs.step(np.zeros((2, 4, 2)))
    env = parallel_env("line-forward")
    env.reset()
    with pytest.raises(ConfigError, match="live agent"):
        env.step({"robot_0": np.zeros(2)})

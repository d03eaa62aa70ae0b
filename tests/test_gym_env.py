"""The Gymnasium env: registration, the env checker, seeding, episodes, rendering."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlsnac
from rlsnac.sims import gym_env


def _walk(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        assert not terminated
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


def test_check_env_passes_with_rgb_array(sim):
    env = gymnasium.make(gym_env.ENV_ID, sim=sim, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures
        check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_render_mode_none_returns_nothing():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    env.reset(seed=0)
    assert env.unwrapped.render() is None


def test_reset_seed_reproducible_and_matches_make_env(sim):
    actions = np.random.default_rng(1).integers(0, 4, size=25)
    env = gymnasium.make(gym_env.ENV_ID, sim=sim)
    o1, r1 = _walk(env, actions, seed=7)
    o2, r2 = _walk(env, actions, seed=7)  # the same env, re-seeded
    o3, r3 = _walk(gymnasium.make(gym_env.ENV_ID, sim=sim), actions, seed=7)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(r1, r3)
    np.testing.assert_array_equal(o1, o3)
    _, r4 = _walk(env, actions, seed=8)
    assert not np.array_equal(r1, r4)
    # The same dynamics as the dm_env env of the same seed, action k = its directions.
    dm = rlsnac.make_env(sim, seed=7)
    dm.reset()
    ref = [dm.step(gym_env.directions_of(a)).reward for a in actions]
    np.testing.assert_array_equal(r1, ref)


def test_discrete_actions_are_the_four_direction_pairs():
    dirs = {tuple(gym_env.directions_of(k)) for k in range(4)}
    assert dirs == {(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)}
    for k in range(4):
        assert gym_env.discrete_of(gym_env.directions_of(k)) == k


def test_box_actions_use_the_sign():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic", actions="box")
    box = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    env.reset(seed=2), box.reset(seed=2)
    for a in ([0.3, -0.7], [0.0, 1.0], [-1.0, -0.01]):
        r = env.step(np.array(a))[1]
        assert r == box.step(gym_env.discrete_of(np.where(np.array(a) >= 0, 1, -1)))[1]


def test_continuing_never_terminates_and_time_limit_only_truncates():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    assert env.spec.max_episode_steps is None
    env.reset(seed=0)
    for _ in range(300):
        _, _, terminated, truncated, _ = env.step(3)
        assert not terminated and not truncated
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(1)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, [0.0, 0.0])  # back at the start, no reward


def test_bad_arguments_are_clear():
    with pytest.raises(ValueError, match="sim"):
        gym_env.CrawlerGymEnv(sim="pybullet")
    with pytest.raises(ValueError, match="actions"):
        gym_env.CrawlerGymEnv(actions="multi")
    env = gym_env.CrawlerGymEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="Discrete"):
        env.step(4)


def test_registration_imports_neither_torch_nor_mujoco():
    code = (
        "import sys, gymnasium, rlsnac\n"
        "assert 'rlsnac/Crawler-v0' in gymnasium.registry\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('torch', 'mujoco', 'dm_control',"
        " 'stable_baselines3')]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)

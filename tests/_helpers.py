"""Small helpers shared by the test files."""

import numpy as np


def rollout(env, actions, seed=None):
    """Reset (re-seeding if `seed`), apply `actions`; (observations incl. the first, rewards)."""
    ts = env.reset() if seed is None else env.reset(seed=seed)
    obs, rewards = [ts.observation["joint_angles"]], []
    for a in actions:
        ts = env.step(a)
        obs.append(ts.observation["joint_angles"])
        rewards.append(ts.reward)
    return np.array(obs), np.array(rewards)

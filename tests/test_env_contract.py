"""One contract, both simulators: specs, actions, determinism, dm_env conformance."""

import unittest

import dm_env
import numpy as np
import pytest
from _helpers import rollout
from dm_env import test_utils

import rlsnac

SIMS = ["kinematic", "mujoco"]


def _actions(n, seed=0):
    return np.random.default_rng(seed).choice([-1.0, 1.0], size=(n, 2))


@pytest.fixture(params=SIMS)
def sim(request):
    return request.param


def test_specs_and_first_observation(sim):
    env = rlsnac.make_env(sim, seed=0)
    obs_spec = env.observation_spec()
    assert set(obs_spec) == {"joint_angles"}
    assert obs_spec["joint_angles"].shape == (2,)
    assert env.action_spec().shape == (2,)
    ts = env.reset()
    assert ts.first()
    # Episodes start at mid-range: s_0 = [0, 0, 1].
    np.testing.assert_allclose(ts.observation["joint_angles"], [0.0, 0.0], atol=1e-2)


def test_observations_stay_in_range_and_rewards_finite(sim):
    env = rlsnac.make_env(sim, seed=1)
    obs, rewards = rollout(env, _actions(60, 1))
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= 1.0)
    assert np.all(np.isfinite(rewards))


def test_same_seed_bit_identical_different_seed_differs(sim):
    actions = _actions(40, 2)
    o1, r1 = rollout(rlsnac.make_env(sim, seed=3), actions)
    o2, r2 = rollout(rlsnac.make_env(sim, seed=3), actions)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, _ = rollout(rlsnac.make_env(sim, seed=4), actions)
    assert not np.array_equal(o1, o3)


def test_reset_with_seed_reseeds_noise(sim):
    actions = _actions(30, 3)
    env = rlsnac.make_env(sim, seed=0)
    fresh, _ = rollout(rlsnac.make_env(sim, seed=9), actions)
    rollout(env, actions)  # advance the seed-0 stream
    reseeded, _ = rollout(env, actions, seed=9)
    np.testing.assert_array_equal(reseeded, fresh)


@pytest.mark.parametrize(
    "bad", [[1.0, 1.0, 1.0], [0.5, 1.0], [np.nan, 1.0], [0.0, -1.0], [[1.0, -1.0]], [2, 1]]
)
def test_invalid_action_raises_value_error_naming_it(sim, bad):
    env = rlsnac.make_env(sim, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))


def test_unknown_sim_and_option():
    with pytest.raises(ValueError, match="'pybullet'"):
        rlsnac.make_env("pybullet", seed=0)
    with pytest.raises(ValueError, match="colour"):
        rlsnac.make_env("kinematic", seed=0, colour="red")
    with pytest.raises(ValueError, match="seed"):
        rlsnac.make_env("kinematic", seed=-1)


def test_noise_free_option(sim):
    env = rlsnac.make_env(sim, seed=0, noise=False)
    o1, _ = rollout(env, _actions(5, 4))
    o2, _ = rollout(rlsnac.make_env(sim, seed=1, noise=False), _actions(5, 4))
    np.testing.assert_array_equal(o1, o2)  # no noise: the seed does not matter


class _ContractMixin(test_utils.EnvironmentTestMixin):
    sim = None

    def make_object_under_test(self):
        return rlsnac.make_env(self.sim, seed=0)

    def make_action(self):
        # The spec's generate_value() gives zeros, which are not valid directions.
        return np.random.default_rng(len(self.id())).choice([-1.0, 1.0], size=2)

    def make_action_sequence(self):
        for _ in range(20):
            yield self.make_action()


class KinematicDmEnvTest(_ContractMixin, unittest.TestCase):
    sim = "kinematic"


class MujocoDmEnvTest(_ContractMixin, unittest.TestCase):
    sim = "mujoco"


def test_kinematic_time_limit_truncates():
    env = rlsnac.make_env("kinematic", seed=0, time_limit=3)
    env.reset()
    steps = [env.step(np.array([1.0, 1.0])) for _ in range(4)]
    assert [s.step_type for s in steps] == [
        dm_env.StepType.MID,
        dm_env.StepType.MID,
        dm_env.StepType.LAST,
        dm_env.StepType.FIRST,
    ]
    assert steps[2].discount == 1.0  # truncation, not termination

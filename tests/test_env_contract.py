"""One contract, both simulators: specs, actions, determinism, dm_env conformance."""

import unittest

import dm_env
import numpy as np
import pytest
from _helpers import SIMS, rollout
from dm_env import test_utils

import rlsnac


def _actions(n, seed=0):
    return np.random.default_rng(seed).choice([-1.0, 1.0], size=(n, 2))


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
    "bad",
    [[1.0, 1.0, 1.0], [1.5, 1.0], [np.nan, 1.0], [0.0, -1.0000001], [[1.0, -1.0]], [2, 1],
     [np.inf, 0.0], [True, False]],
)  # fmt: skip
def test_invalid_action_raises_value_error_naming_it(sim, bad):
    env = rlsnac.make_env(sim, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))


def test_specs_identical_in_both_sims():
    """Names, dtypes, shapes, bounds and container type: one contract for both."""
    envs = [rlsnac.make_env(s, seed=0) for s in SIMS]
    a_specs = [e.action_spec() for e in envs]
    o_specs = [e.observation_spec() for e in envs]
    assert a_specs[0] == a_specs[1] and a_specs[0].name == a_specs[1].name == "turn_directions"
    assert a_specs[0].dtype == np.float64
    assert type(o_specs[0]) is type(o_specs[1])
    assert list(o_specs[0]) == list(o_specs[1]) == ["joint_angles"]
    for a, b in zip(o_specs[0].values(), o_specs[1].values(), strict=True):
        assert a == b and a.name == b.name
    obs = [type(e.reset().observation) for e in envs]
    assert obs[0] is obs[1] is type(o_specs[0])


def _spec_sample(spec, rng):
    """Uniform over the spec: values of its dtype within its bounds, endpoints and 0 too."""
    x = rng.uniform(spec.minimum, spec.maximum, size=spec.shape).astype(spec.dtype)
    special = rng.random(spec.shape) < 0.3
    picks = rng.choice([spec.minimum, 0.0, spec.maximum], size=spec.shape).astype(spec.dtype)
    return np.where(special, picks, x)


def test_spec_only_random_agent_never_errs(sim):
    """An agent that knows only the action spec: every sample is accepted, and a value's
    sign is its direction (the same step as the +-1 action of that sign)."""
    env, ref = rlsnac.make_env(sim, seed=5), rlsnac.make_env(sim, seed=5)
    a_spec = env.action_spec()
    env.reset(), ref.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = _spec_sample(a_spec, rng)
        a_spec.validate(a)
        ts = env.step(a)
        ts_ref = ref.step(np.where(a >= 0, 1.0, -1.0))
        np.testing.assert_array_equal(
            ts.observation["joint_angles"], ts_ref.observation["joint_angles"]
        )
        assert ts.reward == ts_ref.reward
        env.observation_spec()["joint_angles"].validate(ts.observation["joint_angles"])


def test_values_just_outside_the_spec_are_refused(sim):
    env = rlsnac.make_env(sim, seed=0)
    env.reset()
    a_spec = env.action_spec()
    for bad in (np.nextafter(a_spec.maximum, 2.0), np.nextafter(a_spec.minimum, -2.0)):
        with pytest.raises(ValueError, match="outside"):
            env.step(np.array([0.0, bad]))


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

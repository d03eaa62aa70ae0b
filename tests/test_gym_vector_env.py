"""The batched vector env: make_vec, per-env seeds, next-step autoreset, failures, speed path.

Env k of a vector seeded with s must equal, bit for bit, a single env seeded with trial k's
env seed (`trial_seeds(s, N)[k][0]`) and the trainer's trial k; with a time limit, the single
env under Gymnasium's TimeLimit and reset as next-step autoreset does.
"""

import os

import gymnasium
import numpy as np
import pytest
from _reference import discrete_of
from gymnasium.vector import AutoresetMode, VectorEnv

import rlsnac  # noqa: F401  (registers the id)
from rlsnac.core import robot
from rlsnac.core.seeding import trial_seeds
from rlsnac.sims import gym_env, gym_vector_env
from rlsnac.sims.registry import make_batch

SIMS = ["kinematic", "mujoco"]
N = 3
KEYS = ("x_position", "x_velocity", "turn_deg", "reward_forward")


@pytest.fixture(params=SIMS)
def sim(request):
    return request.param


def _vec(sim, **kw):
    return gymnasium.make_vec(gym_env.ENV_ID, num_envs=kw.pop("num_envs", N), sim=sim,
                              vectorization_mode="vector_entry_point", **kw)  # fmt: skip


def _actions(steps: int, seed: int = 0) -> np.ndarray:
    """(steps, N) discrete actions: the crawl gait for each env (phase-shifted), with some
    random steps, so the rewards are not all zero and the envs differ."""
    from rlsnac.sims.mujoco_crawler import CRAWL_GAIT

    gait = [discrete_of(np.array(d)) for d in CRAWL_GAIT]
    out = np.array([[gait[(t + 2 * k) % len(gait)] for k in range(N)] for t in range(steps)])
    rng = np.random.default_rng(seed)
    noise = rng.random(out.shape) < 0.2
    out[noise] = rng.integers(0, 4, size=noise.sum())
    return out


def _single_walk(sim, seed_ss, actions, max_episode_steps=None):
    """A single env seeded with `seed_ss`, reset as Gymnasium's next-step autoreset does."""
    env = gym_env.CrawlerGymEnv(sim, dm_seed=seed_ss)
    if max_episode_steps is not None:
        env = gymnasium.wrappers.TimeLimit(env, max_episode_steps)
    obs, info = env.reset()
    out = {"obs": [obs], "reward": [], "truncated": [], "info": [info]}
    done = False
    for a in actions:
        if done:
            obs, info = env.reset()
            reward, truncated, done = 0.0, False, False
        else:
            obs, reward, terminated, truncated, info = env.step(a)
            assert not terminated
            done = truncated
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["truncated"].append(truncated)
        out["info"].append(info)
    return out


def _vector_walk(envs, actions, seed):
    obs, info = envs.reset(seed=seed)
    out = {"obs": [obs], "reward": [], "truncated": [], "info": [info]}
    for a in actions:
        obs, reward, terminated, truncated, info = envs.step(a)
        assert not terminated.any()
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["truncated"].append(truncated)
        out["info"].append(info)
    return out


def _assert_env_k_is_single(vec, single, k):
    np.testing.assert_array_equal(np.array(vec["obs"])[:, k], np.array(single["obs"]))
    np.testing.assert_array_equal(np.array(vec["reward"])[:, k], single["reward"])
    np.testing.assert_array_equal(np.array(vec["truncated"])[:, k], single["truncated"])
    for vi, si in zip(vec["info"], single["info"], strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(vi[key][k], si[key])
            assert vi["_" + key].all()


def test_make_vec_builds_the_batched_vector_env(sim):
    envs = _vec(sim)
    assert isinstance(envs, VectorEnv) and isinstance(envs, gym_vector_env.CrawlerVectorEnv)
    assert envs.num_envs == N
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.metadata["render_fps"] == pytest.approx(2.5)
    assert envs.single_action_space == gymnasium.spaces.Discrete(4)
    assert envs.action_space == gymnasium.spaces.MultiDiscrete([4] * N)
    assert envs.observation_space.shape == (N, 2)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (N, 2) and obs.dtype == np.float64 and obs in envs.observation_space
    assert set(info) == set(KEYS) | {"_" + k for k in KEYS}
    assert info["turn_deg"].shape == (N, 2)
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == terminated.shape == truncated.shape == (N,)
    # make_vec's default mode for an id with a vector entry point is that entry point.
    default = gymnasium.make_vec(gym_env.ENV_ID, num_envs=2, sim=sim)
    assert isinstance(default.unwrapped, gym_vector_env.CrawlerVectorEnv)
    envs.close()


def test_env_k_equals_a_single_env_seeded_with_trial_k_bit_for_bit(sim):
    actions = _actions(40)
    vec = _vector_walk(_vec(sim), actions, seed=11)
    assert np.abs(np.array(vec["reward"])).sum() > 1.0  # the gait moved the bodies
    assert not np.array_equal(np.array(vec["reward"])[:, 0], np.array(vec["reward"])[:, 1])
    seeds = [env_ss for env_ss, _ in trial_seeds(11, N)]
    for k in range(N):
        _assert_env_k_is_single(vec, _single_walk(sim, seeds[k], actions[:, k]), k)
    # ... and the trainer's trials (the batch simulator of the same seeds).
    batch = make_batch(sim, seeds)
    trainer = [batch.step(gym_env.DISCRETE_DIRECTIONS[a], t) for t, a in enumerate(actions)]
    np.testing.assert_array_equal(trainer, vec["reward"])


def test_reset_seed_repeats_and_plain_reset_continues_the_streams(sim):
    actions = _actions(12, seed=1)
    envs = _vec(sim)
    first = _vector_walk(envs, actions, seed=3)
    again = _vector_walk(envs, actions, seed=3)
    np.testing.assert_array_equal(first["reward"], again["reward"])
    envs.reset()  # no seed: the noise streams go on
    cont = [envs.step(a)[1] for a in actions]
    assert not np.array_equal(cont, first["reward"])
    seeds = [env_ss for env_ss, _ in trial_seeds(3, N)]
    for k in range(N):
        single = gym_env.CrawlerGymEnv(sim, dm_seed=seeds[k])
        single.reset()
        for a in actions[:, k]:
            single.step(a)
        single.reset()
        np.testing.assert_array_equal([single.step(a)[1] for a in actions[:, k]],
                                      np.array(cont)[:, k])  # fmt: skip


def test_next_step_autoreset_with_a_time_limit_equals_timelimit_single_envs(sim):
    limit, actions = 4, _actions(15, seed=2)
    envs = _vec(sim, max_episode_steps=limit)
    vec = _vector_walk(envs, actions, seed=7)
    truncated = np.array(vec["truncated"])
    # Truncated after steps 4 and 9 (step 5 is the reset, 6-9 the next episode), never ended.
    assert truncated[:, 0].tolist() == [t in (3, 8, 13) for t in range(15)]
    for t in (4, 9, 14):  # the autoreset steps: reward 0, flags False, the start observation
        np.testing.assert_array_equal(vec["reward"][t], np.zeros(N))
        np.testing.assert_array_equal(vec["obs"][t + 1], vec["obs"][0])
        np.testing.assert_array_equal(vec["info"][t + 1]["x_velocity"], np.zeros(N))
        np.testing.assert_array_equal(vec["info"][t + 1]["turn_deg"], np.zeros((N, 2)))
    seeds = [env_ss for env_ss, _ in trial_seeds(7, N)]
    for k in range(N):
        _assert_env_k_is_single(vec, _single_walk(sim, seeds[k], actions[:, k], limit), k)
    # The action of an autoreset step is ignored.
    other = actions.copy()
    other[4] = (other[4] + 1) % 4
    np.testing.assert_array_equal(_vector_walk(envs, other, seed=7)["reward"], vec["reward"])
    # Gymnasium's vector wrappers read this layout (episode statistics at each truncation).
    stats = gymnasium.wrappers.vector.RecordEpisodeStatistics(_vec(sim, max_episode_steps=limit))
    stats.reset(seed=7)
    for a in actions[:5]:
        *_, info = stats.step(a)
    assert len(stats.return_queue) == N and "episode" not in info


def test_box_actions_and_bad_actions():
    envs = _vec("kinematic", actions="box")
    assert envs.action_space.shape == (N, 2)
    disc = _vec("kinematic")
    envs.reset(seed=1), disc.reset(seed=1)
    box = np.array([[0.3, -0.7], [0.0, 1.0], [-1.0, -0.01]])
    r_box = envs.step(box)[1]
    np.testing.assert_array_equal(r_box, disc.step(np.array([1, 3, 0]))[1])
    for bad, match in ((np.zeros((N, 3)), "shape"), (np.full((N, 2), 1.5), "outside"),
                       (np.ones((N, 2), dtype=bool), "dtype")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            envs.step(bad)
    for bad in (np.array([0, 1]), np.array([0, 1, 4]), np.array([0.0, 1.0, 2.0])):
        with pytest.raises(ValueError, match="MultiDiscrete|outside"):
            disc.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        gym_vector_env.CrawlerVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        gym_vector_env.CrawlerVectorEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match="one view"):
        gym_vector_env.CrawlerVectorEnv(sim="kinematic", camera_name="fixed")
    with pytest.raises(RuntimeError, match="reset"):
        gym_vector_env.CrawlerVectorEnv(num_envs=2).step(np.array([0, 1]))


def test_a_mujoco_physics_failure_truncates_that_env_and_resets_it_next_step(monkeypatch):
    from rlsnac.sims.mujoco_crawler import PhysicsFailure

    actions = _actions(6, seed=3)
    envs = _vec("mujoco")
    reference = _vector_walk(_vec("mujoco"), actions, seed=4)
    envs.reset(seed=4)
    for a in actions[:2]:
        envs.step(a)
    bad = envs.unwrapped.batch.envs[1].physics

    def fail(*args, **kwargs):
        raise PhysicsFailure("planted failure")

    monkeypatch.setattr(bad, "step_segments", fail)
    obs, reward, terminated, truncated, info = envs.step(actions[2])
    monkeypatch.undo()
    assert truncated.tolist() == [False, True, False] and not terminated.any()
    assert reward[1] == 0.0 and info["_physics_failure"].tolist() == [False, True, False]
    assert "planted failure" in info["physics_failure"][1]
    np.testing.assert_array_equal(obs[1], reference["obs"][2][1])  # the last observation
    # The others go on undisturbed; env 1 restarts at the next step.
    np.testing.assert_array_equal(reward[[0, 2]], reference["reward"][2][[0, 2]])
    obs, reward, _, truncated, info = envs.step(actions[3])
    assert reward[1] == 0.0 and not truncated.any() and "physics_failure" not in info
    np.testing.assert_array_equal(obs[1], reference["obs"][0][1])
    np.testing.assert_array_equal(reward[[0, 2]], reference["reward"][3][[0, 2]])


def test_mujoco_turn_is_the_servo_targets_move():
    envs = _vec("mujoco")
    envs.reset(seed=0)
    physics = [env.physics for env in envs.unwrapped.batch.envs]
    for a in _actions(12):
        before = np.array([p.joint_targets_deg() for p in physics])
        info = envs.step(a)[4]
        after = np.array([p.joint_targets_deg() for p in physics])
        np.testing.assert_allclose(info["turn_deg"], after - before, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(info["x_position"], [p.body_x() * 100 for p in physics])


def test_render_returns_one_frame_per_env():
    envs = _vec("kinematic", render_mode="rgb_array", width=80, height=60)
    envs.reset(seed=0)
    for a in _actions(3):
        envs.step(a)
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == N
    assert all(f.shape == (60, 80, 3) and f.dtype == np.uint8 for f in frames)
    assert _vec("kinematic").render() is None


def test_mujoco_render_returns_one_camera_frame_per_env(gl):
    envs = _vec("mujoco", num_envs=2, render_mode="rgb_array", width=64, height=48,
                camera_name="fixed")  # fmt: skip
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].std() > 5
    envs.close()


def test_the_single_env_seeds_match_the_trainers_trials():
    """The vector's per-env seeds are the trainer's: trial_seeds(s, N)[k][0] is
    SeedSequence(s).spawn(N)[k].spawn(2)[0]."""
    root = np.random.SeedSequence(5).spawn(N)
    for k, (env_ss, _) in enumerate(trial_seeds(5, N)):
        assert env_ss.spawn_key == root[k].spawn(2)[0].spawn_key
        assert env_ss.entropy == root[k].entropy
    assert robot.NUM_JOINTS == 2


def test_mujoco_threads_give_the_one_thread_results_bit_for_bit():
    """num_threads splits the envs over threads (their physics on the cores at once): each
    env's own data and noise, so any thread count steps every env exactly as one thread
    does, through an autoreset too; the default is one thread per core."""
    actions = _actions(12, seed=5)
    walks = []
    for threads in (1, 2, 3):
        envs = _vec("mujoco", num_threads=threads, max_episode_steps=5)
        assert envs.unwrapped.num_threads == threads
        walks.append(_vector_walk(envs, actions, seed=4))
        envs.close()
    for other in walks[1:]:
        for key in ("obs", "reward", "truncated"):
            assert np.array(other[key]).tobytes() == np.array(walks[0][key]).tobytes(), key
        for a, b in zip(walks[0]["info"], other["info"], strict=True):
            assert all(a[k].tobytes() == b[k].tobytes() for k in KEYS)
    assert np.array(walks[0]["reward"]).any(axis=0).all()  # every env moved
    cores = min(os.cpu_count() or 1, N)
    assert _vec("mujoco").unwrapped.num_threads == cores


def test_num_threads_is_validated_and_refused_where_it_means_nothing():
    with pytest.raises(ValueError, match="num_threads=0; expected a positive integer"):
        _vec("mujoco", num_threads=0)
    with pytest.raises(ValueError, match="num_threads=2: the kinematic crawlers step in one"):
        _vec("kinematic", num_threads=2)
    assert _vec("kinematic", num_threads=1).unwrapped.num_threads == 1

"""The crawler from the tools RL users already run, through the registered ids and their
defaults (docs/howto-rl-tools.md): SB3's evaluation, Gymnasium's wrappers, TorchRL and shimmy.
RL Zoo's train, enjoy and record_video are in tests/test_zoo.py."""

import numpy as np
import pytest

from rlsnac.sims import gym_env

IDS = gym_env.SIM_ENV_IDS
LIMIT = gym_env.MAX_EPISODE_STEPS


@pytest.fixture(scope="module")
def sb3():
    from rlsnac.learners.sb3 import import_torch

    return import_torch()[1]  # torch first: then EGL MuJoCo envs are safe in this process


def _manual_return(model, env_id, seed):
    """The deterministic policy's return over one episode, stepped by hand."""
    import gymnasium

    env = gymnasium.make(env_id)
    obs, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, terminated, truncated, _ = env.step(int(action))
        total, steps = total + r, steps + 1
        if terminated or truncated:
            return total, steps


def test_sb3_evaluate_policy_returns_one_episodes_return(sim, sb3):
    import gymnasium
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = sb3.PPO("MlpPolicy", gymnasium.make(IDS[sim]), seed=0, device="cpu", n_steps=64)
    venv = DummyVecEnv([lambda: Monitor(gymnasium.make(IDS[sim]))])
    venv.seed(5)
    returns, lengths = evaluate_policy(
        model, venv, n_eval_episodes=1, deterministic=True, return_episode_rewards=True
    )
    assert lengths == [LIMIT]
    total, steps = _manual_return(model, IDS[sim], seed=5)
    assert steps == LIMIT
    assert returns[0] == pytest.approx(total, rel=1e-6)  # SB3 sums float32 rewards


def test_sb3_eval_callback_evaluates_and_training_logs_episodes(tmp_path, sb3):
    import gymnasium
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    env = make_vec_env(IDS["kinematic"], n_envs=1, seed=0)
    model = sb3.PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=128, batch_size=64)
    eval_env = Monitor(gymnasium.make(IDS["kinematic"]))
    callback = EvalCallback(eval_env, eval_freq=600, n_eval_episodes=1, log_path=str(tmp_path))
    model.learn(1100, callback=callback)
    assert callback.evaluations_length == [[LIMIT]]  # one evaluation, one whole episode
    assert len(callback.evaluations_results[0]) == 1
    with np.load(tmp_path / "evaluations.npz") as f:
        assert f["ep_lengths"].tolist() == [[LIMIT]]
    # A training episode ended at the limit: SB3's rollout/ep_rew_mean has data.
    assert [ep["l"] for ep in model.ep_info_buffer] == [LIMIT]


def test_sb3_bootstraps_at_the_time_limit_on_the_batched_vec_env(sb3):
    """CrawlerSB3VecEnv over a time-limited vector env (autoreset DISABLED): SB3 adds
    gamma * V(last observation) to the reward at a truncation, and only there."""
    from gymnasium.vector import AutoresetMode

    from rlsnac.learners.sb3_vec import CrawlerSB3VecEnv
    from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

    venv = CrawlerSB3VecEnv(CrawlerVectorEnv(2, "kinematic", max_episode_steps=5, dm_seed=0,
                                             autoreset_mode=AutoresetMode.DISABLED))  # fmt: skip
    raw, ends = [], []
    step_wait = venv.step_wait

    def recording():
        obs, rewards, dones, infos = step_wait()
        raw.append(rewards.copy())
        ends.append([i.get("TimeLimit.truncated", False) for i in infos])
        if dones.any():
            assert all("terminal_observation" in infos[k] for k in np.flatnonzero(dones))
            np.testing.assert_array_equal(obs[dones], 0.0)  # reset in the same step
        return obs, rewards, dones, infos

    venv.step_wait = recording
    model = sb3.PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=12, batch_size=24)
    model.learn(24)  # one rollout of 12 vector steps: truncations after steps 5 and 10
    ends = np.array(ends[:12])
    assert ends[:, 0].tolist() == [t in (4, 9) for t in range(12)]
    changed = model.rollout_buffer.rewards != np.array(raw[:12], dtype=np.float32)
    np.testing.assert_array_equal(changed, ends)
    with pytest.raises(ValueError, match="autoreset_mode=AutoresetMode.DISABLED"):
        CrawlerSB3VecEnv(CrawlerVectorEnv(2, "kinematic", max_episode_steps=5))


def test_record_episode_statistics_reports_each_episode(sim):
    import gymnasium
    from gymnasium.wrappers import RecordEpisodeStatistics

    env = RecordEpisodeStatistics(gymnasium.make(IDS[sim]))
    env.reset(seed=2)
    total = 0.0
    for t in range(LIMIT):
        _, r, _, truncated, info = env.step(t % 4)
        total += r
        assert ("episode" in info) == (t == LIMIT - 1) == truncated
    assert info["episode"]["l"] == LIMIT
    assert info["episode"]["r"] == pytest.approx(total)


def test_record_video_writes_each_episode_when_it_ends(sim, tmp_path, gl):
    """The video is on disk when its episode ends, before `close()`. A 10-step limit here:
    1,000 rendered frames take about a minute on this machine (the full-length case is
    `test_record_video_at_the_registered_limit`, marked slow)."""
    import gymnasium
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make(IDS[sim], render_mode="rgb_array", width=64, height=48,
                         max_episode_steps=10)  # fmt: skip
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for t in range(10):
        truncated = env.step(t % 4)[3]
    assert truncated
    env.reset()  # the next episode starts; the finished one is written
    assert [p.name for p in folder.glob("*.mp4")] == ["rl-video-episode-0.mp4"]
    env.close()


@pytest.mark.slow
def test_record_video_at_the_registered_limit(tmp_path):
    import gymnasium
    from gymnasium.wrappers import RecordVideo

    env = gymnasium.make(IDS["kinematic"], render_mode="rgb_array", width=64, height=48)
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    while not env.step(1)[3]:
        pass
    env.reset()
    assert [p.name for p in folder.glob("*.mp4")] == ["rl-video-episode-0.mp4"]


# --- TorchRL ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def torchrl(sb3):
    del sb3  # torch imported first (EGL)
    return pytest.importorskip("torchrl")


def test_torchrl_gym_env_on_each_id(sim, torchrl):
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(IDS[sim])
    check_env_specs(env, seed=0)
    data = env.rollout(LIMIT + 5, break_when_any_done=True)
    assert data.shape == (LIMIT,) and bool(data["next", "truncated"][-1])


def test_torchrl_gym_wrapper_over_the_native_vector_env(torchrl):
    import gymnasium
    from gymnasium.vector import AutoresetMode
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    envs = gymnasium.make_vec(IDS["kinematic"], num_envs=4, autoreset_mode=AutoresetMode.DISABLED)
    assert type(envs).__name__ == "CrawlerVectorEnv"
    env = GymWrapper(envs)
    check_env_specs(env, seed=0)
    data = env.rollout(LIMIT + 3, break_when_any_done=False)
    truncated = data["next", "truncated"].squeeze(-1)
    assert truncated[:, LIMIT - 1].all() and truncated.sum() == 4
    # TorchRL reset the ended envs (reset_mask): the start pose right after the limit.
    np.testing.assert_array_equal(data["observation"][:, LIMIT].numpy(), 0.0)
    assert not np.array_equal(data["observation"][:, LIMIT - 1].numpy(), 0.0)


def test_torchrl_dm_control_wrapper_over_load(torchrl):
    from torchrl.envs import DMControlWrapper
    from torchrl.envs.utils import check_env_specs

    from rlsnac.sims import mujoco_crawler

    limit = LIMIT * mujoco_crawler.robot.CONTROL_STEP_S  # seconds: the ids' 1,000 steps
    env = DMControlWrapper(mujoco_crawler.load(0, time_limit=limit))
    check_env_specs(env)
    data = env.rollout(20)
    assert data["next", "reward"].shape == (20, 1)


# --- shimmy -------------------------------------------------------------------------------


def test_shimmy_dm_control_converter_is_the_same_crawler(sb3):
    del sb3  # torch first (EGL)
    shimmy = pytest.importorskip("shimmy")
    from gymnasium.utils.env_checker import check_env

    import rlsnac
    from rlsnac.sims import mujoco_crawler

    env = shimmy.DmControlCompatibilityV0(mujoco_crawler.load(5, time_limit=4.0))
    check_env(env, skip_render_check=True)
    env = shimmy.DmControlCompatibilityV0(mujoco_crawler.load(5, time_limit=4.0))
    env.reset()
    ref = rlsnac.make_env("mujoco", seed=5)
    ref.reset()
    for t in range(10):
        a = np.array([1.0, -1.0]) if t % 2 else np.array([-1.0, 1.0])
        _, reward, terminated, truncated, _ = env.step(a)
        assert reward == ref.step(a).reward
        assert not terminated and truncated == (t == 9)  # time_limit 4 s = 10 control steps

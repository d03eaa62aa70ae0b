"""SB3 on the batch simulators (`--n-envs N`): one model learning from N crawlers stepped as
one SB3 VecEnv (`rlsnac.learners.sb3_vec`); n_envs 1 is the single-env trial unchanged."""

import dataclasses

import numpy as np
import pytest

from rlsnac.core.errors import UsageError
from rlsnac.core.seeding import trial_seeds
from rlsnac.learners import sb3
from rlsnac.learners.registry import learner_config
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train

SMALL = {
    "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 2},
    "a2c": {},
    "dqn": {"learning_starts": 50, "batch_size": 16},
}


def _cfg(algo, steps=400, trials=2, seed=3, sim="kinematic", **kw):
    return TrainConfig(sim=sim, algo=algo, trials=trials, steps=steps, seed=seed,
                       learner=learner_config(algo, **{**SMALL[algo], **kw}))  # fmt: skip


def _plain_sb3_trial(cfg, k):
    """Trial k as the package ran it before n_envs existed: SB3 on one CrawlerGymEnv, the
    online reward of every step recorded by a wrapper."""
    import gymnasium as gym

    torch, sb = sb3.import_torch()
    from rlsnac.sims.gym_env import CrawlerGymEnv

    env_seed, learner_seed = trial_seeds(cfg.seed, cfg.trials)[k]
    rewards = []

    class Record(gym.Wrapper):
        def step(self, action):
            out = self.env.step(action)
            rewards.append(out[1])
            return out

    env = CrawlerGymEnv(cfg.sim, noise=cfg.noise, dm_seed=env_seed)
    cls = {"ppo": sb.PPO, "a2c": sb.A2C, "dqn": sb.DQN}[cfg.algo]
    model = cls("MlpPolicy", Record(env), seed=int(learner_seed.generate_state(1, np.uint32)[0]),
                device="cpu", verbose=0, **sb3.sb3_kwargs(cfg.learner))  # fmt: skip
    model.learn(total_timesteps=cfg.steps)
    return np.array(rewards[: cfg.steps])


@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn"])
def test_n_envs_1_is_the_single_env_trial_bit_for_bit(algo):
    cfg = _cfg(algo, steps=200, trials=2, n_envs=1)
    res = train(cfg, workers=1)
    for k in range(2):
        np.testing.assert_array_equal(res.rewards[k], _plain_sb3_trial(cfg, k))


@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn"])
def test_n_envs_4_is_deterministic_from_the_seed(algo):
    cfg = _cfg(algo, steps=200, n_envs=4)
    a = train(cfg, workers=1)
    assert a.rewards.shape == (2, 200) and np.all(np.isfinite(a.rewards))
    if algo == "ppo":  # in pool workers too (one algo: each worker starts torch, ~3 s)
        np.testing.assert_array_equal(a.rewards, train(cfg, workers=2).rewards)
    one = train(TrainConfig(**{**cfg.__dict__, "trials": 1}), workers=1)
    np.testing.assert_array_equal(one.rewards[0], a.rewards[0])  # trial 0 alone: the same
    assert not np.array_equal(a.rewards[0], a.rewards[1])
    single = train(_cfg(algo, steps=200, n_envs=1), workers=1)
    assert not np.array_equal(single.rewards, a.rewards)  # the batch is used


def test_the_vec_env_adapter_speaks_sb3():
    """SB3's VecEnv conventions over the batch: obs (N, 2), float32 rewards, N info dicts."""
    from rlsnac.learners.sb3_vec import CrawlerSB3VecEnv
    from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

    cfg = _cfg("ppo", n_envs=4, steps=64, trials=1, n_steps=16, batch_size=16)
    res = train(cfg, workers=1)
    env_seed, _ = trial_seeds(cfg.seed, 1)[0]
    venv = CrawlerSB3VecEnv(CrawlerVectorEnv(4, "kinematic", dm_seed=env_seed))
    assert venv.reset().shape == (4, 2)
    assert np.all(np.isfinite(res.rewards)) and res.rewards.shape == (1, 64)
    venv.step_async(np.zeros(4, dtype=np.int64))
    obs, r, dones, infos = venv.step_wait()
    assert r.dtype == np.float32 and dones.tolist() == [False] * 4 and len(infos) == 4
    assert set(infos[0]) == {"x_position", "x_velocity", "turn_deg", "reward_forward"}
    assert venv.get_attr("num_envs") == [4] * 4 and venv.env_is_wrapped(object) == [False] * 4


def test_steps_not_a_multiple_of_n_envs_is_refused():
    with pytest.raises(UsageError, match="multiple of --n-envs 3") as err:
        _cfg("ppo", steps=100, n_envs=3)
    assert "use --steps 99 or 102, or another --n-envs" in str(err.value)  # the nearest two
    with pytest.raises(UsageError, match="use --steps 16, or another"):
        _cfg("ppo", steps=10)  # PPO's default 16 envs


def test_n_envs_is_validated():
    with pytest.raises(UsageError, match="n_envs"):
        learner_config("ppo", n_envs=0)


@pytest.mark.parametrize(
    ("algo", "sim", "n_envs"),
    [("ppo", "kinematic", 1), ("dqn", "kinematic", 4), ("a2c", "kinematic", 4),
     ("a2c", "mujoco", 1), ("dqn", "mujoco", 2)],
)  # fmt: skip
def test_sb3_resume_is_bit_identical(tmp_path, algo, sim, n_envs):
    """Checkpoints change nothing; a trial continued from an intermediate checkpoint (its
    final one removed, as if killed after the intermediate one) ends bit for bit as the
    uninterrupted trial: SB3's save/load (model zip, DQN's replay buffer) plus the RNGs
    and the simulator's state."""
    steps = 400 if sim == "kinematic" else 96
    cfg = _cfg(
        algo,
        steps=steps,
        sim=sim,
        n_envs=n_envs,
        **({"n_steps": 16, "batch_size": 16} if algo == "ppo" else {}),
    )
    plain = train(cfg, workers=1)
    res = train(cfg, workers=1, run_dir=tmp_path, checkpoint_every=steps // 3)
    np.testing.assert_array_equal(res.rewards, plain.rewards)
    for unit in sorted((tmp_path / "checkpoints").glob("unit-*")):
        newest = sorted(unit.glob("sb3-*.npz"))[-1]
        stem = newest.name[: -len(".npz")]
        for f in unit.glob(stem + "*"):
            f.unlink()
    again = train(cfg, workers=1, run_dir=tmp_path, resume=True)
    assert all(0 < t < steps for t in again.resumed_from_step), again.resumed_from_step
    np.testing.assert_array_equal(again.rewards, plain.rewards)
    assert again.events == plain.events
    # a finished trial's final checkpoint is its result: resuming it trains nothing
    done = train(cfg, workers=1, run_dir=tmp_path, resume=True)
    np.testing.assert_array_equal(done.rewards, plain.rewards)
    assert done.resumed_from_step == [steps] * 2


def test_ppo_minibatch_larger_than_the_rollout_warns_not_and_changes_nothing():
    """--n-envs 4 with PPO's defaults: a rollout of 32 x 4 = 128 samples, minibatch 256.
    sb3_kwargs clamps it to the rollout (SB3 yields one batch of the whole rollout either
    way), so SB3's truncated-minibatch UserWarning does not fire, and the trial's rewards
    equal SB3's with the unclamped 256, bit for bit."""
    import warnings

    cfg = TrainConfig(sim="kinematic", algo="ppo", trials=1, steps=384, seed=2,
                      learner=learner_config("ppo", n_envs=4))  # fmt: skip
    assert sb3.sb3_kwargs(cfg.learner)["batch_size"] == 128
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning, SB3's included, fails the test
        res = train(cfg, workers=1)
    torch, sb = sb3.import_torch()
    from rlsnac.learners.sb3_vec import CrawlerSB3VecEnv
    from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

    env_seed, learner_seed = trial_seeds(cfg.seed, 1)[0]
    venv = CrawlerSB3VecEnv(CrawlerVectorEnv(4, "kinematic", num_threads=1, dm_seed=env_seed))
    rewards = []
    step_wait = venv.step_wait

    def recording():
        out = step_wait()
        rewards.extend(venv.last_rewards)
        return out

    venv.step_wait = recording
    kw = {**sb3.sb3_kwargs(cfg.learner), "batch_size": 256}  # SB3 as given, unclamped
    with pytest.warns(UserWarning, match="mini-batch size of 256"):
        model = sb.PPO("MlpPolicy", venv, seed=int(learner_seed.generate_state(1, np.uint32)[0]),
                       device="cpu", verbose=0, **kw)  # fmt: skip
    model.learn(total_timesteps=cfg.steps + 1)
    np.testing.assert_array_equal(res.rewards[0], np.array(rewards[: cfg.steps]))


def test_the_committed_ppo_comparison_reruns_bit_for_bit():
    """Trial 0 of the committed kinematic comparison's PPO (renders/compare_kinematic.json:
    its config, seed 0, 16 crawlers of one batch), rerun for its first 5,000 steps, gives
    its committed velocity at 5,000 exactly: the trainer's SB3 trials are still the one
    continuing episode they were (no time limit, no reset)."""
    import json

    from _helpers import ROOT

    from rlsnac.experiments.comparison import WINDOW
    from rlsnac.experiments.plots import trailing_mean

    meta = json.loads((ROOT / "renders" / "compare_kinematic.json").read_text())["learners"]
    committed = meta["ppo"]
    learner = committed["config"]["config"]["learner"]
    assert learner == dataclasses.asdict(learner_config("ppo"))  # still the CLI's defaults
    cfg = TrainConfig(sim="kinematic", algo="ppo", trials=1, steps=5008, seed=0,
                      learner=learner_config("ppo"))  # fmt: skip
    rewards = train(cfg, workers=1).rewards[:, :5000]
    velocity = trailing_mean(rewards, WINDOW)[0, -1]
    assert velocity == committed["at"]["5000"]["per_trial"][0]

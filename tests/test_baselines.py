"""The learners users would pick instead: tabular Q-learning and Stable-Baselines3's
PPO, A2C and DQN, as learners of the same trainer, CLI, run directory and seeding."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from _helpers import run_main

from rlsnac.cli.render import render_main
from rlsnac.cli.train import train_main
from rlsnac.learners import qlearn
from rlsnac.learners.registry import LEARNERS, learner_config
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train

SB3 = ["ppo", "a2c", "dqn"]
#: Small settings so that every SB3 learner updates within a few hundred steps.
SMALL = {
    "ppo": ["--n-steps", "8", "--batch-size", "64", "--n-epochs", "2"],  # 8 x 16 envs
    "a2c": [],
    "dqn": ["--learning-starts", "50", "--batch-size", "16"],
}


def _cli(*argv):
    return run_main(train_main, *argv)


# --- Q-learning ----------------------------------------------------------------------------


def test_qlearn_update_is_the_textbook_rule():
    cfg = qlearn.QLearnConfig(alpha=0.25, gamma=0.5, epsilon=0.0, bins=2)
    ql = qlearn.QLearner(cfg, 1)
    s0 = np.array([[-0.5, -0.5, 1.0]])  # cell 0
    s1 = np.array([[0.5, 0.5, 1.0]])  # cell 3
    ql.q[0, 3] = [0.0, 4.0, 0.0, 0.0]
    a = np.array([[1.0, -1.0]])  # action 1
    ql.update(s0, a, np.array([2.0]), s1)
    assert ql.q[0, 0, 1] == pytest.approx(0.25 * (2.0 + 0.5 * 4.0))
    assert np.count_nonzero(ql.q[0, 0]) == 1
    # greedy: the best action of the cell; explore when u0 < epsilon
    np.testing.assert_array_equal(ql.act(s1, np.array([[0.9, 0.0]])), [[1.0, -1.0]])
    ql2 = qlearn.QLearner(qlearn.QLearnConfig(epsilon=1.0), 1)
    np.testing.assert_array_equal(ql2.act(s1, np.array([[0.0, 0.99]])), [[1.0, 1.0]])


def test_qlearn_learns_and_its_parameters_matter():
    base = TrainConfig(sim="kinematic", algo="qlearn", trials=3, steps=10_000, seed=0,
                       learner=learner_config("qlearn"))  # fmt: skip
    res = train(base, workers=1)
    assert np.nanmean(res.rewards[:, -1000:]) > 0.5  # it learns to crawl
    slow = train(
        TrainConfig(
            **{**base.__dict__, "steps": 2000, "learner": learner_config("qlearn", alpha=0.05)}
        ),
        workers=1,
    )
    assert not np.array_equal(slow.rewards, res.rewards[:, :2000])  # the learning rate is used
    assert set(res.policy) == {"q"} and res.policy["q"].shape == (3, 36, 4)


def test_qlearn_trials_independent_of_grouping():
    cfg = TrainConfig(sim="kinematic", algo="qlearn", trials=3, steps=500,
                      learner=learner_config("qlearn"))  # fmt: skip
    one = train(TrainConfig(**{**cfg.__dict__, "trials": 1}), workers=1)
    three = train(cfg, workers=1)
    np.testing.assert_array_equal(one.rewards[0], three.rewards[0])


# --- both sims, every new learner, through the CLI ----------------------------------------------


#: The same small settings as library overrides.
SMALL_CFG = {
    "qlearn": {},
    "ppo": {"n_steps": 8, "batch_size": 64, "n_epochs": 2},
    "a2c": {},
    "dqn": {"learning_starts": 50, "batch_size": 16},
}


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
@pytest.mark.parametrize("algo", ["qlearn", *SB3])
def test_every_new_algo_runs_on_both_sims(sim, algo):
    steps = 320 if sim == "kinematic" else 96  # multiples of PPO's 16 envs
    cfg = TrainConfig(sim=sim, algo=algo, trials=2, steps=steps,
                      learner=learner_config(algo, **SMALL_CFG[algo]))  # fmt: skip
    res = train(cfg, workers=1)
    assert res.rewards.shape == (2, steps) and np.all(np.isfinite(res.rewards))
    assert not np.array_equal(res.rewards[0], res.rewards[1])  # the trials have their own seeds
    assert res.events == []


# --- the run directory contract ------------------------------------------------------------------


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "run"
    proc = _cli("--sim", "kinematic", "--algo", "ppo", "--trials", "2", "--steps", "400",
                "--workers", "1", "--quiet", "--out", str(out), "--checkpoint-every", "128",
                *SMALL["ppo"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def test_sb3_run_dir_contract(ppo_run):
    cfg = json.loads((ppo_run / "config.json").read_text())
    learner = cfg["config"]["learner"]
    assert set(learner) == {f.name for f in LEARNERS["ppo"].fields()}  # every hyperparameter
    assert learner["n_steps"] == 8 and learner["n_envs"] == LEARNERS["ppo"].config().n_envs
    for pkg in ("torch", "stable-baselines3", "gymnasium", "numpy"):
        assert cfg["versions"][pkg], pkg
    summary = json.loads((ppo_run / "summary.json").read_text())
    assert summary["algo"] == "ppo" and summary["trials_ok"] == 2
    assert len(summary["final_velocity"]) == 2
    with np.load(ppo_run / "policy.npz") as f:
        assert {"sb3_zip_0", "sb3_zip_1", "algo", "sim"} <= set(f.files)
        zips = [f[f"sb3_zip_{k}"].tobytes() for k in range(2)]
    # policy-<k>.zip: the same model, as SB3 saves it, loadable by SB3 itself
    from stable_baselines3 import PPO

    for k in range(2):
        path = ppo_run / f"policy-{k}.zip"
        assert path.read_bytes() == zips[k]
        model = PPO.load(path, device="cpu")
        assert model.n_steps == 8 and model.num_timesteps >= 400


def test_sb3_same_seed_same_rewards_any_workers_or_trials(ppo_run, tmp_path):
    again = tmp_path / "again"
    proc = _cli("--sim", "kinematic", "--algo", "ppo", "--trials", "1", "--steps", "400",
                "--workers", "1", "--quiet", "--out", str(again), *SMALL["ppo"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(
        np.load(again / "rewards.npy")[0], np.load(ppo_run / "rewards.npy")[0]
    )


def test_sb3_max_restarts_is_refused_in_one_line(tmp_path):
    proc = _cli("--algo", "ppo", "--steps", "64", "--trials", "1", "--max-restarts", "2",
                "--out", str(tmp_path / "r"))  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--max-restarts does not apply" in proc.stderr


def test_sb3_run_keeps_checkpoints_and_resumes(ppo_run, tmp_path):
    """An SB3 run checkpoints each trial (tests/test_sb3_batch.py: bit-identical resume);
    a killed run's --resume continues them: here the finished trials' final generation is
    removed along with the summary, so both trials continue from an earlier one."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(ppo_run, run)
    for unit in sorted((run / "checkpoints").glob("unit-*")):
        gens = sorted(unit.glob("sb3-*.npz"))
        assert len(gens) == 2, gens
        gens[-1].unlink()
    (run / "summary.json").unlink()
    proc = _cli("--resume", str(run), "--quiet")
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(np.load(run / "rewards.npy"), np.load(ppo_run / "rewards.npy"))


@pytest.mark.parametrize("algo", ["ppo", "qlearn"])
def test_render_films_the_new_learners(ppo_run, tmp_path, algo):
    run = ppo_run
    if algo == "qlearn":
        run = tmp_path / "q"
        assert _cli("--algo", "qlearn", "--trials", "1", "--steps", "300", "--quiet",
                    "--out", str(run)).returncode == 0  # fmt: skip
    video = tmp_path / "v.gif"
    proc = run_main(render_main, "--policy", str(run), "--trial", "0", "--steps", "3",
                    "--frames-per-step", "1", "--width", "160", "--height", "120",
                    "--out", str(video), "--quiet")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert video.stat().st_size > 0 and "kinematic" in proc.stdout


# --- the GL/torch hazard ------------------------------------------------------------------


def test_ppo_on_mujoco_after_gl_is_loaded_exits_zero(tmp_path, gl):
    """The MuJoCo env is built and rendered (EGL: Mesa's llvmpipe and its LLVM are loaded)
    before torch is imported; then PPO trains on MuJoCo in the same process."""
    code = f"""
import sys
import numpy as np
import rlsnac
env = rlsnac.make_env("mujoco", seed=0)
env.reset()
assert env.physics.render(height=48, width=64).std() > 0
assert "torch" not in sys.modules
from rlsnac.training.run_config import TrainConfig
from rlsnac.learners.registry import learner_config
from rlsnac.training.run_dir import write_run
from rlsnac.training.trainer import train
cfg = TrainConfig(sim="mujoco", algo="ppo", trials=1, steps=160,
                  learner=learner_config("ppo", n_steps=8, batch_size=64, n_epochs=2))
res = train(cfg, workers=1)
assert "torch" in sys.modules and np.all(np.isfinite(res.rewards))
assert sys.modules.get("triton", "absent") is None  # made unimportable before the env
write_run(res, {str(tmp_path / "run")!r})
"""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("TORCHDYNAMO_DISABLE", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, env=env)  # fmt: skip
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert (tmp_path / "run" / "summary.json").is_file()

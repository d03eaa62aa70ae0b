"""RL Zoo 3 on rlsnac/Crawler-v0: the shipped hyperparameter files (rlsnac/data/zoo/) are
the CLI's defaults, and `rl_zoo3.train` / `rl_zoo3.enjoy` run with them."""

import dataclasses
import os
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from _helpers import ROOT

from rlsnac.learners import sb3
from rlsnac.sims.gym_env import ENV_ID, SIM_ENV_IDS
from rlsnac.sims.registry import SIMULATORS
from rlsnac.training import zoo
from rlsnac.training.run_config import TrainConfig

CASES = [(algo, sim) for algo in sb3.ALGOS for sim in SIMULATORS]
#: Our field -> (Zoo's key, how the value is written there); every other field keeps its name.
RENAMED = {"hidden": ("policy_kwargs", lambda h: f"dict(net_arch=[{h}, {h}])")}


def test_zoo_env_id_is_the_registered_one():
    assert sb3.ZOO_ENV_ID == ENV_ID


@pytest.mark.parametrize(("algo", "sim"), CASES)
def test_zoo_files_equal_the_cli_defaults(algo, sim):
    yaml = pytest.importorskip("yaml")
    path = Path(zoo.zoo_path(algo, sim))
    text = path.read_text()
    hp = yaml.safe_load(text)[ENV_ID]
    config = sb3.CONFIGS[algo]()
    defaults = TrainConfig(sim=sim, algo=algo, learner=config)
    # Every field of the config dataclass, at its default, under its Zoo name.
    for field in dataclasses.fields(config):
        key, write = RENAMED.get(field.name, (field.name, lambda v: v))
        assert hp[key] == write(getattr(config, field.name)), (field.name, hp.get(key))
    assert hp["n_timesteps"] == defaults.steps
    assert hp["env_kwargs"] == {"sim": sim, "noise": defaults.noise}
    assert hp["policy"] == "MlpPolicy"
    expected = {f.name for f in dataclasses.fields(config)} - set(RENAMED)
    expected |= {k for k, _ in RENAMED.values()} | {"n_timesteps", "env_kwargs", "policy"}
    assert set(hp) == expected  # nothing else
    # The simulator's own id: the same hyperparameters, the simulator named by the id.
    own = yaml.safe_load(text)[SIM_ENV_IDS[sim]]
    assert own["env_kwargs"] == {"noise": defaults.noise}
    assert {k: v for k, v in own.items() if k != "env_kwargs"} == {
        k: v for k, v in hp.items() if k != "env_kwargs"
    }
    assert text == zoo.zoo_yaml(algo, sim), (
        f"{path} is stale; regenerate it with: python -m rlsnac.training.zoo"
    )


def test_the_writer_remakes_the_shipped_files_and_refuses_a_sim_without_an_id(tmp_path):
    written = zoo.write_zoo_files(str(tmp_path))
    assert sorted(os.path.basename(p) for p in written) == sorted(os.listdir(zoo.ZOO_DIR))
    for path in written:
        shipped = Path(zoo.ZOO_DIR) / os.path.basename(path)
        assert Path(path).read_bytes() == shipped.read_bytes(), path
    with pytest.raises(ValueError, match=r"^sim='endpoint' has no Gymnasium id of its own.*"
                       "kinematic, mujoco$"):  # fmt: skip
        zoo.zoo_yaml("ppo", "endpoint")


def test_zoo_files_are_package_data():
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert '"data/zoo/*.yml"' in pyproject
    assert sorted(os.listdir(zoo.ZOO_DIR)) == sorted(f"{a}_{s}.yml" for a, s in CASES)


def test_rl_zoo_trains_with_evaluation_and_enjoys_with_returns(tmp_path, monkeypatch, capsys):
    """The commands of docs/howto-rl-tools.md on the kinematic id, shortened (-n 2000 training
    steps, an evaluation of one whole episode every 1,024, 1,001 enjoyed steps: one
    episode's return printed), through RL Zoo's own entry points in this process
    (`python -m rl_zoo3.train ARGS` is `rl_zoo3.train.train()` with those ARGS)."""
    pytest.importorskip("rl_zoo3")
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.train import train

    env_id = SIM_ENV_IDS["kinematic"]
    monkeypatch.chdir(tmp_path)
    common = ["--algo", "ppo", "--env", env_id, "--gym-packages", "rlsnac", "-f", "logs",
              "--num-threads", "1"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", [
        "train.py", *common, "--conf-file", zoo.zoo_path("ppo", "kinematic"), "-n", "2000",
        "--seed", "0", "--eval-freq", "1024", "--eval-episodes", "1", "--n-eval-envs", "1",
    ])  # fmt: skip
    train()
    out = capsys.readouterr().out
    run = tmp_path / "logs" / "ppo" / "rlsnac-CrawlerKinematic-v0_1"
    assert (run / "rlsnac-CrawlerKinematic-v0.zip").is_file(), out[-2000:]
    assert "total_timesteps      | 2048" in out  # PPO stops at its rollout's end
    assert "Eval num_timesteps=1024, episode_reward=" in out, out[-2000:]
    with np.load(run / "evaluations.npz") as f:
        assert f["ep_lengths"].tolist() == [[1000], [1000]]  # two evaluations, whole episodes
    monkeypatch.setattr(sys, "argv", ["enjoy.py", *common, "--exp-id", "1", "-n", "1001",
                                      "--no-render"])  # fmt: skip
    enjoy()
    out = capsys.readouterr().out
    assert "Loading logs/ppo/rlsnac-CrawlerKinematic-v0_1/rlsnac-CrawlerKinematic-v0.zip" in out
    assert "Episode Reward:" in out and "Episode Length 1000" in out, out[-2000:]


def test_rl_zoo_records_the_simulator_it_trained_on(tmp_path, monkeypatch, capsys, gl):
    """record_video has no --gym-packages: the documented route imports rlsnac first
    (docs/howto-rl-tools.md). Its first frame is the MuJoCo crawler's, not the stick figure."""
    pytest.importorskip("rl_zoo3")
    import subprocess

    import imageio.v3 as iio
    from rl_zoo3.train import train

    env_id = SIM_ENV_IDS["mujoco"]
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [
        "train.py", "--algo", "ppo", "--env", env_id, "--gym-packages", "rlsnac", "-f", "logs",
        "--num-threads", "1", "--conf-file", zoo.zoo_path("ppo", "mujoco"), "-n", "512",
        "--seed", "0", "--eval-freq", "-1",
    ])  # fmt: skip
    train()
    capsys.readouterr()
    route = "import rlsnac, runpy; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"
    out = subprocess.run(
        [sys.executable, "-c", route, "--algo", "ppo", "--env", env_id, "-f", "logs",
         "-o", "videos", "-n", "4", "--exp-id", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    (video,) = (tmp_path / "videos").glob("*.mp4")
    first = iio.imread(video, index=0).astype(float)
    frames = {}
    for sim, other in SIM_ENV_IDS.items():
        env = gymnasium.make(other, render_mode="rgb_array")
        env.reset(seed=0)
        frames[sim] = np.abs(env.render().astype(float) - first).mean()
    assert frames["mujoco"] < 10 < frames["kinematic"], frames

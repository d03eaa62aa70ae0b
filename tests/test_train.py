"""Training loop and the train.py CLI, run in-process."""

import json

import numpy as np
import pytest

from rlsnac.cli.train import train_main
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.sga import SGAConfig
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import load_policy
from rlsnac.training.run_stats import final_velocity
from rlsnac.training.trainer import train


def test_same_seed_identical_and_different_seed_different():
    cfg = TrainConfig(trials=3, steps=400, seed=5)
    a, b = train(cfg), train(cfg)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    np.testing.assert_array_equal(a.theta, b.theta)
    c = train(TrainConfig(trials=3, steps=400, seed=6))
    assert not np.array_equal(a.rewards, c.rewards)


def test_trial_results_do_not_depend_on_number_of_trials():
    few = train(TrainConfig(trials=2, steps=300, seed=1))
    many = train(TrainConfig(trials=5, steps=300, seed=1))
    np.testing.assert_array_equal(few.rewards, many.rewards[:2])


@pytest.mark.parametrize(
    "algo,learner", [("nac", NACConfig()), ("sga", SGAConfig())], ids=["nac", "sga"]
)
def test_short_learning_run_improves_velocity(algo, learner):
    res = train(TrainConfig(algo=algo, trials=5, steps=5000, seed=0, learner=learner))
    early = res.rewards[:, :500].mean()
    late = final_velocity(res.rewards, 1000).mean()
    assert late > early + 0.2, (early, late)


def test_cli_writes_result_files(tmp_path, capsys):
    out = tmp_path / "run"
    status = train_main(
        ["--trials", "3", "--steps", "1500", "--seed", "2", "--out", str(out), "--lam", "0.9"]
    )
    assert status == 0
    rewards = np.load(out / "rewards.npy")
    assert rewards.shape == (3, 1500) and rewards.dtype == np.float64
    summary = json.loads((out / "summary.json").read_text())
    for key in ("final_velocity", "final_velocity_mean", "final_velocity_std", "events"):
        assert key in summary
    np.testing.assert_allclose(summary["final_velocity"], rewards[:, -1000:].mean(axis=1))
    assert summary["final_velocity_mean"] == pytest.approx(rewards[:, -1000:].mean())
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["learner"]["lam"] == 0.9
    assert config["config"]["seed"] == 2
    assert config["versions"]["mujoco"] and config["versions"]["numpy"]
    with np.load(out / "policy.npz") as pol:
        assert pol["theta"].shape == (3, 2, 3)
        assert str(pol["algo"]) == "nac"
    np.testing.assert_array_equal(load_policy(out, 1), np.load(out / "policy.npz")["theta"][1])
    line = capsys.readouterr().out.strip()
    assert "final velocity" in line and f"{summary['final_velocity_mean']:.3f}" in line
    assert not list(out.glob(".*.tmp"))  # no temp files left behind


def test_cli_result_equals_library_result(tmp_path):
    out = tmp_path / "sga"
    assert train_main(["--algo", "sga", "--trials", "2", "--steps", "300", "--out", str(out)]) == 0
    lib = train(TrainConfig(algo="sga", trials=2, steps=300, learner=SGAConfig()))
    np.testing.assert_array_equal(np.load(out / "rewards.npy"), lib.rewards)


def test_cli_refuses_to_overwrite_a_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert train_main(["--trials", "1", "--steps", "50", "--out", str(out)]) == 0
    before = (out / "rewards.npy").read_bytes()
    assert train_main(["--trials", "1", "--steps", "60", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (out / "rewards.npy").read_bytes() == before
    assert train_main(["--trials", "1", "--steps", "60", "--out", str(out), "--overwrite"]) == 0
    assert np.load(out / "rewards.npy").shape == (1, 60)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--sim", "bullet"], "bullet"),
        (["--algo", "trpo"], "trpo"),
        (["--trials", "0"], "'0'"),
        (["--steps", "-5"], "'-5'"),
        (["--steps", "1.5"], "'1.5'"),
        (["--alpha", "-1"], "alpha=-1.0"),
        (["--beta", "1.5"], "beta=1.5"),
        (["--gamma", "1"], "gamma=1.0"),
        (["--lam", "nan"], "'nan'"),
        (["--delta", "0"], "delta=0.0"),
        (["--bound", "-3"], "bound=-3.0"),
        (["--algo", "sga", "--lam", "0.9"], "--lam"),
        (["--trace", "0.5"], "--trace"),
        (["--seed", "-1"], "'-1'"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(argv, needle, tmp_path, capsys):
    status = train_main([*argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x").exists()


def test_demo_preset_resolves_to_a_learning_config():
    """--preset demo is lambda = 0.9 on MuJoCo (the paper's 0.5 freezes there), filmed;
    an explicit flag wins over the preset; --preset paper is the paper's Section 3."""
    from rlsnac.cli.train import parse_command
    from rlsnac.learners.nac import NACConfig

    cmd = parse_command(["--preset", "demo"])
    cfg = cmd.config
    assert (cfg.sim, cfg.algo, cfg.trials, cfg.steps) == ("mujoco", "nac", 2, 12_000)
    assert cfg.learner == NACConfig(lam=0.9)
    assert cmd.video and cmd.video_trial == "best" and cmd.out.name.endswith("-demo")
    cfg = parse_command(["--preset", "demo", "--steps", "50", "--lam", "0.7"]).config
    assert cfg.steps == 50 and cfg.learner.lam == 0.7
    cfg = parse_command(["--preset", "paper", "--sim", "mujoco"]).config
    assert (cfg.sim, cfg.trials, cfg.steps, cfg.learner) == ("mujoco", 10, 20_000, NACConfig())


def test_demo_preset_films_the_best_trial(gl, tmp_path, capsys):
    from rlsnac.cli.train import train_main

    out = tmp_path / "demo"
    argv = ["--preset", "demo", "--steps", "100", "--video-steps", "2", "--out", str(out),
            "--quiet"]  # fmt: skip
    assert train_main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    best = int(np.argmax(summary["final_velocity"]))
    assert f"trial {best} (trained on mujoco)" in captured.out
    assert f"-> {out / 'video.mp4'}" in captured.out and (out / "video.mp4").stat().st_size > 0
    assert "preset demo:" in captured.err


def test_workers_beyond_trials_is_said(tmp_path, capsys):
    from rlsnac.cli.train import train_main

    argv = ["--sim", "mujoco", "--trials", "2", "--steps", "3", "--workers", "8", "--out",
            str(tmp_path / "r"), "--quiet"]  # fmt: skip
    assert train_main(argv) == 0
    assert "note: --workers 8 reduced to 2" in capsys.readouterr().err


def test_the_run_options_are_built_once_frozen_and_saved_resolved(tmp_path):
    """train.py resolves its options once into a frozen RunOptions (the 3 restarts and the
    20 s between checkpoints the flags left out, the --workers given) and config.json
    records them beside the config; the library resolves the same restarts."""
    import dataclasses

    from rlsnac.cli.train import parse_command

    out = tmp_path / "run"
    argv = ["--trials", "1", "--steps", "50", "--workers", "1", "--out", str(out), "--quiet"]
    cmd = parse_command(argv)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.options.max_restarts = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cmd.config = None
    assert train_main(argv) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["options"] == {
        "progress": False, "workers": 1, "run_dir": str(out), "checkpoint_every": 0,
        "checkpoint_seconds": 20.0, "resume": False, "compiled": True, "max_restarts": 3,
        "backend": "local", "address": None, "tensorboard": None, "watch": None,
    }  # fmt: skip
    assert TrainConfig.from_dict(saved["config"]) == cmd.config
    assert parse_command([*argv[:-3], "--max-restarts", "1"]).options.max_restarts == 1
    assert train(cmd.config, workers=1).options.max_restarts == 3

"""scripts/train.py --tensorboard DIR: a TensorBoard run per trial, for every learner."""

import json

import numpy as np
import pytest

pytest.importorskip("tensorboard", reason="pip install -e '.[tensorboard]'")

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

from rlsnac.cli.train import train_main  # noqa: E402
from rlsnac.training.tensorboard_logs import write_scalars  # noqa: E402


def _scalars(folder) -> dict[str, list[tuple[int, float]]]:
    ea = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    ea.Reload()
    return {tag: [(e.step, e.value) for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_every_trial_logs_its_velocity_and_reward_and_results_do_not_change(tmp_path, capsys):
    args = ["--trials", "2", "--steps", "2500", "--seed", "3", "--window", "700", "--quiet"]
    assert train_main([*args, "--out", str(tmp_path / "plain")]) == 0
    tb = tmp_path / "tb"
    assert train_main([*args, "--out", str(tmp_path / "run"), "--tensorboard", str(tb)]) == 0
    assert f"tensorboard: a run per trial in {tb}" in capsys.readouterr().out
    rewards = np.load(tmp_path / "run" / "rewards.npy")
    assert rewards.tobytes() == np.load(tmp_path / "plain" / "rewards.npy").tobytes()
    assert sorted(p.name for p in tb.iterdir()) == ["trial-0", "trial-1"]
    for k in range(2):
        got = _scalars(tb / f"trial-{k}")
        steps = list(range(100, 2501, 100))
        assert [s for s, _ in got["crawler/velocity"]] == steps
        for t, v in got["crawler/velocity"]:  # the trailing window's mean, as summaries say
            assert v == pytest.approx(rewards[k, max(0, t - 700) : t].mean(), rel=1e-6, abs=1e-6)
        for t, v in got["crawler/reward"]:
            assert v == pytest.approx(rewards[k, t - 100 : t].mean(), rel=1e-6, abs=1e-6)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert got["crawler/velocity"][-1][1] == pytest.approx(summary["final_velocity"][1], 1e-6)


def test_rewriting_replaces_the_log_and_a_stopped_trial_ends_at_its_last_finite_step(tmp_path):
    rewards = np.arange(1000, dtype=np.float64).reshape(2, 500) / 100
    rewards[1, 350:] = np.nan
    write_scalars(rewards, tmp_path, window=200, every=50)
    write_scalars(rewards, tmp_path, window=200, every=50)  # a resumed run's second write
    assert [p.name for p in (tmp_path / "trial-0").iterdir()] == ["events.out.tfevents.crawler"]
    first = _scalars(tmp_path / "trial-0")["crawler/velocity"]
    assert [s for s, _ in first] == list(range(50, 501, 50))  # once each, not twice
    stopped = _scalars(tmp_path / "trial-1")["crawler/velocity"]
    assert stopped[-1][0] == 350
    assert all(np.isfinite(v) for _, v in stopped)


def test_sb3_trials_log_sb3s_scalars_too_and_keep_their_rewards(tmp_path):
    pytest.importorskip("stable_baselines3")
    args = ["--algo", "ppo", "--trials", "1", "--steps", "256", "--n-steps", "4",
            "--batch-size", "32", "--n-epochs", "1", "--seed", "2", "--quiet"]  # fmt: skip
    assert train_main([*args, "--out", str(tmp_path / "plain")]) == 0
    tb = tmp_path / "tb"
    assert train_main([*args, "--out", str(tmp_path / "run"), "--tensorboard", str(tb)]) == 0
    plain = np.load(tmp_path / "plain" / "rewards.npy")
    assert np.load(tmp_path / "run" / "rewards.npy").tobytes() == plain.tobytes()
    got = _scalars(tb / "trial-0")
    assert {"crawler/velocity", "crawler/reward", "train/value_loss"} <= set(got), set(got)


def test_a_file_as_the_log_folder_is_refused_in_one_line(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("")
    out = tmp_path / "run"
    code = train_main(["--steps", "100", "--quiet", "--out", str(out), "--tensorboard", str(f)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"--tensorboard {f} is a file" in err
    assert not out.exists()  # refused before anything was written

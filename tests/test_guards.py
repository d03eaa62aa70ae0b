"""Numerical guards: a diverging learner or a failing physics step stops only its trial."""

import json

import numpy as np
import pytest

import rlsnac.training.trainer as train_mod
from rlsnac.cli.train import train_main
from rlsnac.learners.nac import NACConfig
from rlsnac.sims.batch import MujocoBatch
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import summarize, write_run
from rlsnac.training.trainer import train

# Strong forgetting (beta = 0.8) winds up P once the policy turns deterministic:
# P grows like beta^-t in the directions the data no longer excite, so some
# trials overflow within a few thousand steps and others do not.
WINDUP = TrainConfig(trials=6, steps=3000, seed=0, learner=NACConfig(alpha=0.01, beta=0.8))


def test_diverging_critic_stops_only_its_trial(tmp_path):
    res = train(WINDUP)
    stopped = {e["trial"]: e for e in res.events}
    assert 0 < len(stopped) < WINDUP.trials  # some, not all: the test needs both kinds
    for k in range(WINDUP.trials):
        row = res.rewards[k]
        if k in stopped:
            ev = stopped[k]
            assert ev["what"] == "learner" and f"step {ev['step']}" in ev["message"]
            assert (
                np.isfinite(row[: ev["step"] + 1]).all() and np.isnan(row[ev["step"] + 1 :]).all()
            )
        else:
            assert np.isfinite(row).all()
    # The surviving trials are exactly what they would be on their own.
    alone = train(TrainConfig(**{**WINDUP.__dict__, "max_abs_state": 1e308}))
    ok = [k for k in range(WINDUP.trials) if k not in stopped]
    np.testing.assert_array_equal(res.rewards[ok], alone.rewards[ok])
    summary = write_run(res, tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["trials_ok"] == len(ok) and len(saved["events"]) == len(stopped)
    assert "NaN" in saved["note"]
    assert [v is None for v in saved["final_velocity"]] == [k in stopped for k in range(6)]
    assert summary["final_velocity_mean"] == pytest.approx(np.mean(res.rewards[ok, -1000:]))


def test_guard_threshold_is_a_config_value():
    res = train(TrainConfig(trials=3, steps=2000, max_abs_state=1.0))  # |P_0| = 0.1, grows past 1
    assert len(res.events) == 3 and all("exceeded 1" in e["message"] for e in res.events)
    with pytest.raises(ValueError, match="max_abs_state"):
        TrainConfig(max_abs_state=float("nan"))


def test_cli_exits_nonzero_when_all_trials_fail(tmp_path, capsys):
    argv = ["--trials", "2", "--steps", "3000", "--alpha", "0.01", "--beta", "0.3",
            "--out", str(tmp_path / "r"), "--quiet"]  # fmt: skip
    assert train_main(argv) == 1
    err = capsys.readouterr().err
    assert "all 2 trials failed" in err and "stopped at step" in err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["trials_ok"] == 0


class _Sabotaged(MujocoBatch):
    """Trial 1's physics is given an absurd velocity at step 5: a real MuJoCo failure."""

    def step(self, actions, t):
        if t == 5:
            self.envs[1].physics.data.qvel[:] = 1e12
        return super().step(actions, t)


def test_physics_failure_stops_only_its_trial(monkeypatch):
    cfg = TrainConfig(sim="mujoco", trials=1, steps=12, seed=2)
    clean = train(TrainConfig(**{**cfg.__dict__, "trials": 3}), workers=1)
    monkeypatch.setattr(train_mod, "make_batch", lambda sim, seeds, noise: _Sabotaged(seeds, noise))
    # One unit of three trials, so the sabotage hits trial 1 of this batch.
    monkeypatch.setattr(train_mod, "units_for", lambda c, w: [[0, 1, 2]])
    res = train(TrainConfig(**{**cfg.__dict__, "trials": 3}), workers=1)
    assert len(res.events) == 1
    ev = res.events[0]
    assert ev["trial"] == 1 and ev["step"] == 5 and ev["what"] == "physics"
    assert "MuJoCo warning" in ev["message"] or "physics failure" in ev["message"]
    assert np.isnan(res.rewards[1, 5:]).all() and np.isfinite(res.rewards[1, :5]).all()
    np.testing.assert_array_equal(res.rewards[[0, 2]], clean.rewards[[0, 2]])
    np.testing.assert_array_equal(res.rewards[1, :5], clean.rewards[1, :5])
    assert summarize(res)["trials_ok"] == 2

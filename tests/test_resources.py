"""A run too big for the machine is refused in one line before anything is written."""

import json
import shutil
from collections import namedtuple

import pytest

from rlsnac.cli.train import train_main
from rlsnac.core.errors import UsageError
from rlsnac.training import resources
from rlsnac.training.checkpoints import chunk_steps


def test_the_estimate_grows_with_the_run():
    small = resources.run_needs(2, 1000, "kinematic")
    big = resources.run_needs(2, 2000, "kinematic")
    # with a run directory the rewards stream to disk: one buffer up to a chunk ...
    assert big.memory - small.memory == 8 * 2 * 1000
    assert big.disk - small.disk == 2 * 8 * 2 * 1000  # rewards.npy and the checkpoints
    # ... and past a chunk the memory stops growing (64 MB of rewards a unit), the disk not
    chunk = chunk_steps(10)
    at_chunk = resources.run_needs(10, chunk, "kinematic")
    for steps in (chunk + 1, 10**7, 10**9):
        far = resources.run_needs(10, steps, "kinematic")
        assert far.memory == at_chunk.memory < 70 * 2**20
        assert far.disk == 2 * 8 * 10 * steps + resources.FILES_BYTES
    # in memory (no run directory, or a learner that keeps its rewards): three copies
    mem_small = resources.run_needs(2, 1000, "kinematic", checkpoints=False)
    mem_big = resources.run_needs(2, 2000, "kinematic", checkpoints=False)
    assert mem_big.memory - mem_small.memory == 3 * 8 * 2 * 1000
    assert mem_big.disk - mem_small.disk == 8 * 2 * 1000  # rewards.npy only
    kept = resources.run_needs(2, 2000, "kinematic", streamed=False)
    assert kept.memory == mem_big.memory and kept.disk == big.disk
    # a simulator stepped one env per trial also holds the envs (and a buffer per trial)
    assert resources.run_needs(2, 1000, "mujoco").memory > small.memory
    mj = resources.run_needs(2, 10**8, "mujoco")
    assert mj.memory == 2 * (8 * chunk_steps(1) + resources.TRIAL_BYTES + resources.ENV_BYTES)


def test_too_much_memory_is_refused(monkeypatch):
    monkeypatch.setattr(resources, "memory_available", lambda: 10 * 2**20)
    with pytest.raises(UsageError, match=r"needs about 24\.0 MB of memory; 10\.5 MB is"):
        resources.check_fits(1, 1_000_000, "kinematic", None)
    resources.check_fits(1, 100_000, "kinematic", None)  # 2.4 MB fits


def test_a_full_disk_is_refused_and_no_run_directory_is_made(monkeypatch, tmp_path, capsys):
    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 600_000, 600_000))
    out = tmp_path / "run"
    argv = ["--trials", "10", "--steps", "200000", "--out", str(out), "--quiet"]
    assert train_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("of disk in " + str(out) + "; 600.0 kB is free there"), err
    assert len(err.splitlines()) == 1
    assert not out.exists()


def test_a_resumed_config_too_big_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_main(["--trials", "2", "--steps", "50", "--out", str(run), "--quiet"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    cfg["config"]["trials"] = 10**9
    (run / "config.json").write_text(json.dumps(cfg))
    before = sorted(p.name for p in run.rglob("*"))
    assert train_main(["--resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "1000000000 trials" in err and "of memory" in err, err
    assert sorted(p.name for p in run.rglob("*")) == before


def test_an_sb3_run_counts_its_rewards_in_memory(monkeypatch, tmp_path, capsys):
    """SB3 learners hold their trials' rewards in memory (the lock-step learners stream
    them): with 1 GB available a 4 x 2e7-step PPO run (three copies of 640 MB) is refused in
    one line before anything is written, while the same RLS-NAC run's memory check passes."""
    import rlsnac.training.trainer as trainer
    from rlsnac.learners.registry import LEARNERS

    assert not LEARNERS["ppo"].streams_rewards and LEARNERS["nac"].streams_rewards
    monkeypatch.setattr(resources, "memory_available", lambda: 2**30)

    def started(*args, **kwargs):  # the check let it through: fail now, not after hours
        raise AssertionError("the 4 x 2e7-step PPO run was started")

    monkeypatch.setattr(trainer, "train", started)
    out = tmp_path / "run"
    argv = ["--trials", "4", "--steps", "20000000", "--out", str(out), "--quiet"]
    assert train_main(["--algo", "ppo", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "GB of memory; 1.1 GB is available" in err, err
    assert not out.exists()
    resources.check_fits(4, 20_000_000, "kinematic", out, streamed=True)  # nac's: fits

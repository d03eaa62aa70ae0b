"""A run too big for the machine is refused in one line before anything is written."""

import json
import shutil
from collections import namedtuple

import pytest

from rlsnac.cli import train_main
from rlsnac.core.errors import UsageError
from rlsnac.training import resources


def test_the_estimate_grows_with_the_run():
    small = resources.run_needs(2, 1000, "kinematic")
    big = resources.run_needs(2, 2000, "kinematic")
    assert big.memory - small.memory == 3 * 8 * 2 * 1000  # the rewards, three copies
    assert big.disk - small.disk == 2 * 8 * 2 * 1000  # rewards.npy and the checkpoints
    # a simulator stepped one env per trial also holds the envs
    assert resources.run_needs(2, 1000, "mujoco").memory > small.memory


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

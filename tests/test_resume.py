"""Never lose a run: SIGKILL + resume and SIGINT + resume give bit-identical rewards."""

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _helpers import ScriptProcess, alive, processes, wait_until

from rlsnac.cli.train import train_main
from rlsnac.training.checkpoints import checkpoint_step, generations


def _wait_for_checkpoint(run: Path, proc: ScriptProcess, unit: int = 0, timeout=120.0):
    """Waits until unit `unit` of the run in `run` has written a checkpoint generation."""
    folder = run / "checkpoints" / f"unit-{unit:03d}"
    wait_until(lambda: generations(folder), f"checkpoint in {folder}", timeout, proc=proc)


def _checkpointed_steps(run: Path, trials: int) -> list[int]:
    """Per trial: the step its unit's checkpoint holds (0 where none was written yet)."""
    units = json.loads((run / "checkpoints" / "units.json").read_text())["units"]
    steps = [0] * trials
    for i, ids in enumerate(units):
        t = checkpoint_step(run / "checkpoints" / f"unit-{i:03d}")
        for k in ids:
            steps[k] = t
    return steps


def _start(args):
    return ScriptProcess("train", *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


# The compiled kinematic loop runs ~700k trial-steps/s: the kinematic case must be long
# enough (~1 s) that the signal, sent once the first checkpoint exists, lands mid-run.
# lambda = 0.9: with the paper's 0.5, P winds up and overflows after ~35k-60k steps.
CASES = {
    "kinematic": [
        "--sim", "kinematic", "--trials", "8", "--steps", "100000", "--checkpoint-every", "10000",
        "--lam", "0.9",
    ],
    "mujoco": [
        "--sim", "mujoco", "--trials", "2", "--steps", "600", "--workers", "2",
        "--checkpoint-every", "100",
    ],
}  # fmt: skip


@pytest.mark.parametrize("sim", list(CASES))
def test_sigkill_then_resume_is_bit_identical(sim, tmp_path):
    args = [*CASES[sim], "--quiet", "--seed", "3"]
    ref, run = tmp_path / "ref", tmp_path / "killed"
    assert train_main([*args, "--out", str(ref), "--workers", "1"]) == 0

    proc = _start([*args, "--out", str(run)])
    _wait_for_checkpoint(run, proc)
    workers = [p.pid for p in processes(parent=proc.pid)]
    if sim == "mujoco":
        assert len(workers) >= 2  # the pool's processes (and its resource tracker)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (run / "summary.json").exists()  # it really died mid-run
    # Worker processes die with it (they would otherwise write into the resumed run).
    wait_until(lambda: not any(alive(pid) for pid in workers), "workers' end", 10, fail=False)
    assert not [pid for pid in workers if alive(pid)]

    trials = int(args[args.index("--trials") + 1])
    done = _checkpointed_steps(run, trials)
    assert max(done) > 0
    # MuJoCo: the run started with 2 workers resumes with 1 (the saved grouping is kept).
    more = ["--workers", "1"] if sim == "mujoco" else []
    assert train_main(["--resume", str(run), "--quiet", *more]) == 0
    assert (ref / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    np.testing.assert_array_equal(
        np.load(ref / "policy.npz")["theta"], np.load(run / "policy.npz")["theta"]
    )
    # The resume continued from the checkpoints, not from step 0.
    summary = json.loads((run / "summary.json").read_text())
    assert summary["resumed_from_step"] == done
    assert json.loads((ref / "summary.json").read_text())["resumed_from_step"] == [0] * trials
    if sim == "mujoco":
        assert summary["workers"] == 1


@pytest.mark.parametrize("sim", list(CASES))
def test_sigint_checkpoints_and_resumes(sim, tmp_path):
    args = [*CASES[sim], "--quiet", "--seed", "4"]
    trials, steps = (int(args[args.index(f) + 1]) for f in ("--trials", "--steps"))
    ref, run = tmp_path / "ref", tmp_path / "int"
    assert train_main([*args, "--out", str(ref), "--workers", "1"]) == 0
    proc = _start([*args, "--out", str(run)])
    _wait_for_checkpoint(run, proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert f"--resume {run}" in err and "interrupted at step" in err
    assert not (run / "summary.json").exists()
    # Every unit wrote a checkpoint on the way out.
    done = _checkpointed_steps(run, trials)
    assert all(0 < t < steps for t in done), done
    assert train_main(["--resume", str(run), "--quiet"]) == 0
    assert (ref / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["resumed_from_step"] == done
    # The resumed call's speed counts only the steps it ran itself.
    ran = sum(steps - t for t in done)
    assert summary["steps_per_s"] == pytest.approx(ran / summary["wall_time_s"], rel=1e-9)


def test_resume_refuses_experiment_flags_and_completed_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_main(["--trials", "1", "--steps", "200", "--out", str(run), "--quiet"]) == 0
    before = (run / "rewards.npy").read_bytes()
    assert train_main(["--resume", str(run), "--steps", "500"]) == 2
    err = capsys.readouterr().err
    assert "--steps" in err and len(err.strip().splitlines()) == 1
    assert train_main(["--resume", str(run)]) == 0
    assert "already complete" in capsys.readouterr().out
    assert (run / "rewards.npy").read_bytes() == before
    assert train_main(["--resume", str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err


@pytest.mark.skipif(os.cpu_count() < 2, reason="needs 2 cores for a meaningful pool")
def test_workers_do_not_change_results(tmp_path):
    args = ["--sim", "mujoco", "--trials", "2", "--steps", "150", "--quiet"]
    one, two = tmp_path / "w1", tmp_path / "w2"
    assert train_main([*args, "--workers", "1", "--out", str(one)]) == 0
    assert train_main([*args, "--workers", "2", "--out", str(two)]) == 0
    assert (one / "rewards.npy").read_bytes() == (two / "rewards.npy").read_bytes()

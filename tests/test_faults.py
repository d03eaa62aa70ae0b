"""Faults survived without the user: real SIGKILLs of real pool workers, and run dirs
that concurrent runs never share."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from _helpers import ScriptProcess, env_with, mujoco_or_skip, processes, wait_until

from rlsnac.cli.train import train_main

ARGS = [
    "--sim", "mujoco", "--trials", "2", "--steps", "1500", "--checkpoint-every", "100",
    "--quiet", "--seed", "5",
]  # fmt: skip


def pool_workers(pid: int) -> list[int]:
    """The pool worker processes of process `pid` (a /proc scan): its children but the
    resource tracker and a fork server, and the fork server's children."""
    children = processes(parent=pid)
    servers = [p.pid for p in children if "forkserver" in p.cmdline]
    direct = [p.pid for p in children
              if p.pid not in servers and "resource_tracker" not in p.cmdline]  # fmt: skip
    forked = [p.pid for s in servers for p in processes(parent=s)]
    return sorted(direct + forked)


def _kill_a_worker(run: Path, extra=()) -> ScriptProcess:
    """Starts a 2-worker MuJoCo run, SIGKILLs one of its workers mid-run."""
    proc = ScriptProcess("train", *ARGS, "--workers", "2", "--out", str(run), *extra,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    wait_until(lambda: any((run / "checkpoints" / "unit-001").glob("state-*.npz")), "checkpoint",
               proc=proc)  # fmt: skip
    workers = pool_workers(proc.pid)
    assert len(workers) == 2, workers
    os.kill(workers[-1], signal.SIGKILL)
    return proc


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    mujoco_or_skip()
    ref = tmp_path_factory.mktemp("ref") / "run"
    assert train_main([*ARGS, "--workers", "1", "--out", str(ref)]) == 0
    return ref


def test_killed_worker_restarts_from_its_checkpoint_bit_identical(reference, tmp_path):
    run = tmp_path / "run"
    proc = _kill_a_worker(run)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert (reference / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    summary = json.loads((run / "summary.json").read_text())
    (restart,) = summary["worker_restarts"]
    assert "SIGKILL" in restart["died"] and restart["restart"] == 1
    assert json.loads((reference / "summary.json").read_text())["worker_restarts"] == []


def test_exhausted_restarts_is_one_line_and_the_run_resumes(reference, tmp_path):
    run = tmp_path / "run"
    proc = _kill_a_worker(run, ["--max-restarts", "0"])
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "SIGKILL" in lines[0] and "worker process" in lines[0]
    assert f"python scripts/train.py --resume {run}" in lines[0]
    assert not (run / "summary.json").exists()
    # Nothing saved is lost: the resume continues from the checkpoints, bit-identical.
    assert train_main(["--resume", str(run), "--quiet"]) == 0
    assert (reference / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    assert max(json.loads((run / "summary.json").read_text())["resumed_from_step"]) > 0


def test_concurrent_runs_never_share_a_directory(tmp_path):
    """4 runs started at once without --out (same second, same name): 4 directories."""
    argv = ["--sim", "kinematic", "--steps", "200", "--trials", "2", "--quiet"]
    procs = [
        ScriptProcess("train", *argv, cwd=tmp_path, stdout=subprocess.PIPE,
                      stderr=subprocess.PIPE)
        for _ in range(4)
    ]  # fmt: skip
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, [e for _, e in outs]
    dirs = sorted((tmp_path / "runs").iterdir())
    assert len(dirs) == 4
    said = sorted(Path(o.strip().rsplit("-> ", 1)[1]).name for o, _ in outs)
    assert said == [d.name for d in dirs]
    rewards = {(d / "rewards.npy").read_bytes() for d in dirs}
    assert len(rewards) == 1  # same config, each run's own complete results
    assert all((d / "summary.json").is_file() for d in dirs)


def test_local_backend_never_imports_ray(tmp_path):
    code = (
        "import sys; from rlsnac.cli.train import train_main; "
        f"assert train_main(['--steps', '100', '--trials', '1', '--quiet', '--out', "
        f"{str(tmp_path / 'r')!r}]) == 0; assert 'ray' not in sys.modules"
    )
    env = env_with()
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr

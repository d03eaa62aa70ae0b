"""Faults survived without the user: real SIGKILLs of real pool workers, and run dirs
that concurrent runs never share."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import mujoco_or_skip

from rlsnac.cli import train_main

ROOT = Path(__file__).resolve().parents[1]
TRAIN = [sys.executable, str(ROOT / "scripts" / "train.py")]
ARGS = [
    "--sim", "mujoco", "--trials", "2", "--steps", "1500", "--checkpoint-every", "100",
    "--quiet", "--seed", "5",
]  # fmt: skip


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _parents() -> dict[int, int]:
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                out[int(entry.name)] = int(
                    (entry / "stat").read_text().rsplit(")", 1)[1].split()[1]
                )
            except (OSError, IndexError, ValueError):
                continue
    return out


def pool_workers(pid: int) -> list[int]:
    """The pool worker processes of process `pid` (a /proc scan): its children but the
    resource tracker and a fork server, and the fork server's children."""
    parents = _parents()
    children = [p for p, pp in parents.items() if pp == pid]
    servers = [p for p in children if "forkserver" in _cmdline(p)]
    direct = [p for p in children if p not in servers and "resource_tracker" not in _cmdline(p)]
    forked = [p for p, pp in parents.items() if pp in servers]
    return sorted(direct + forked)


def _wait(cond, proc, what, timeout=120.0):
    t0 = time.time()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"run ended before {what}: {proc.stderr.read()}")
        if time.time() - t0 > timeout:
            proc.kill()
            raise AssertionError(f"no {what} after {timeout} s")
        time.sleep(0.05)


def _kill_a_worker(run: Path, extra=()) -> subprocess.Popen:
    """Starts a 2-worker MuJoCo run, SIGKILLs one of its workers mid-run."""
    proc = subprocess.Popen(
        [*TRAIN, *ARGS, "--workers", "2", "--out", str(run), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    _wait(lambda: any((run / "checkpoints" / "unit-001").glob("state-*.npz")), proc, "checkpoint")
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
    """8 runs started at once without --out (same second, same name): 8 directories."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    argv = [*TRAIN, "--sim", "kinematic", "--steps", "200", "--trials", "2", "--quiet"]
    procs = [
        subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
        for _ in range(8)
    ]  # fmt: skip
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * 8, [e for _, e in outs]
    dirs = sorted((tmp_path / "runs").iterdir())
    assert len(dirs) == 8
    said = sorted(Path(o.strip().rsplit("-> ", 1)[1]).name for o, _ in outs)
    assert said == [d.name for d in dirs]
    rewards = {(d / "rewards.npy").read_bytes() for d in dirs}
    assert len(rewards) == 1  # same config, each run's own complete results
    assert all((d / "summary.json").is_file() for d in dirs)


def test_local_backend_never_imports_ray(tmp_path):
    code = (
        "import sys; from rlsnac.cli import train_main; "
        f"assert train_main(['--steps', '100', '--trials', '1', '--quiet', '--out', "
        f"{str(tmp_path / 'r')!r}]) == 0; assert 'ray' not in sys.modules"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr

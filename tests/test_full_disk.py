"""A full disk loses nothing: the run stops with one line naming the file and the cause,
the previous checkpoint generation stays intact, and --resume after freeing space
continues bit-identical. The disk is a real one: a small tmpfs, filled while the run is
paused (SIGSTOP) after its first checkpoint, in this process's trainer (kinematic) and in
a pool worker (MuJoCo, --workers 2)."""

import os
import re
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _helpers import ScriptProcess, mujoco_or_skip, run_main, wait_until

from rlsnac.cli.train import train_main
from rlsnac.training.checkpoints import generations

RUNS = {
    "kinematic": ["--sim", "kinematic", "--algo", "sga", "--trials", "2", "--steps", "400000",
                  "--checkpoint-every", "20000"],
    "mujoco": ["--sim", "mujoco", "--trials", "2", "--steps", "300", "--workers", "2",
               "--checkpoint-every", "30"],
}  # fmt: skip


@pytest.fixture
def small_disk(tmp_path):
    """A 128 MB tmpfs (root only: skipped elsewhere)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=128m", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _fill(disk: Path) -> Path:
    """Writes a file until the device is full, to the last byte; returns it."""
    filler = disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 20, 1 << 12, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                continue
    finally:
        os.close(fd)
    return filler


@pytest.mark.parametrize("sim", list(RUNS))
def test_a_full_disk_stops_the_run_in_one_line_and_resume_is_bit_identical(
    sim, small_disk, tmp_path
):
    if sim == "mujoco":
        mujoco_or_skip()
    args = [*RUNS[sim], "--seed", "5", "--quiet"]
    ref = tmp_path / "ref"
    assert train_main([*args, "--out", str(ref)]) == 0
    run = small_disk / "run"
    proc = ScriptProcess("train", *args, "--out", str(run), stderr=subprocess.PIPE,
                         start_new_session=True)  # fmt: skip
    unit = run / "checkpoints" / "unit-000"
    wait_until(lambda: generations(unit), "a first checkpoint", proc=proc, interval=0.01)
    os.killpg(proc.pid, signal.SIGSTOP)  # the whole run, workers included
    try:
        newest = generations(unit)[0]
        kept = (unit / newest).read_bytes()
        filler = _fill(small_disk)
    finally:
        os.killpg(proc.pid, signal.SIGCONT)
    err = proc.communicate(timeout=300)[1].strip()
    assert proc.returncode == 1, err
    assert len(err.splitlines()) == 1, err
    # the file it was writing, inside the run directory, and the cause
    assert re.search(rf"cannot write {re.escape(str(run))}/\S+: No space left on device;", err), err
    assert f"--resume {run}" in err, err
    assert "Traceback" not in err
    # the generation written before the disk filled is intact
    assert (unit / newest).read_bytes() == kept
    filler.unlink()
    resumed = run_main(train_main, "--resume", str(run), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert np.load(run / "rewards.npy").tobytes() == np.load(ref / "rewards.npy").tobytes()


def test_a_failed_write_leaves_the_old_file_whole(tmp_path):
    """ENOSPC in the middle of a write: the file holds its old bytes, no temp file is left,
    and the error names the file."""
    import errno

    from rlsnac.core.atomic_files import write_bytes_atomic, write_stream_atomic

    path = tmp_path / "state.npz"
    write_bytes_atomic(path, b"old and whole")

    def half_then_full(f):
        f.write(b"new but ")
        f.flush()
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left") as err:
        write_stream_atomic(path, half_then_full)
    assert err.value.filename == str(path)
    assert path.read_bytes() == b"old and whole"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.npz"]

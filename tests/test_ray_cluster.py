"""A real two-node Ray cluster on this machine (`ray start --head`, then a second
`ray start --address`): `--backend ray --address` survives the loss of the second node
bit-identical to a local run, says in one line what it restarted and from which step,
and prints none of Ray's own log lines. Every Ray process started here is stopped here
(only those: they are found by the cluster's own temp folder)."""

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import mujoco_or_skip

from rlsnac.training.run_dir import generations

pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")

ROOT = Path(__file__).resolve().parents[1]
TRAIN = [sys.executable, str(ROOT / "scripts" / "train.py")]
RAY = [sys.executable, "-m", "ray.scripts.scripts"]
ARGS = ["--sim", "mujoco", "--trials", "2", "--steps", "3000", "--checkpoint-every", "200",
        "--seed", "11", "--quiet"]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _processes_with(needle: str) -> list[int]:
    """Processes whose command line holds `needle`."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if needle in cmd:
                found.append(int(entry.name))
    return found


@pytest.fixture
def two_nodes():
    """(address, temp dir) of a head node and a second node, one CPU each."""
    temp = tempfile.mkdtemp(prefix="rr", dir="/tmp")  # short: Ray's socket paths are bounded
    port = _free_port()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    try:
        subprocess.run([*RAY, "start", "--head", f"--port={port}", "--num-cpus=1",
                        f"--temp-dir={temp}", "--include-dashboard=false"],
                       check=True, capture_output=True, env=env, timeout=120)  # fmt: skip
        subprocess.run([*RAY, "start", f"--address=127.0.0.1:{port}", "--num-cpus=1"],
                       check=True, capture_output=True, env=env, timeout=120)  # fmt: skip
        yield f"127.0.0.1:{port}", temp
    finally:
        for pid in _processes_with(temp):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        deadline = time.time() + 30
        while _processes_with(temp) and time.time() < deadline:
            time.sleep(0.1)
        assert not _processes_with(temp), "Ray processes of the test cluster are still running"


def test_lost_ray_node_heals_bit_identical_with_one_line(two_nodes, tmp_path):
    mujoco_or_skip()
    address, temp = two_nodes
    local = tmp_path / "local"
    subprocess.run([*TRAIN, *ARGS, "--workers", "1", "--out", str(local)], check=True,
                   capture_output=True, timeout=600)  # fmt: skip
    run = tmp_path / "ray"
    proc = subprocess.Popen(
        [*TRAIN, *ARGS, "--backend", "ray", "--address", address, "--out", str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # Both units checkpointed: both nodes are busy, so the second node holds a unit.
    t0 = time.time()
    while not all(generations(run / "checkpoints" / f"unit-{u:03d}") for u in (0, 1)):
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < 300, "no checkpoints after 300 s"
        time.sleep(0.05)
    # The second node's raylet: the one whose sockets are not the head's (`raylet.1`).
    (raylet,) = [p for p in _processes_with(temp) if b"sockets/raylet.1 " in
                 (Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" "))
                 and Path(f"/proc/{p}/cmdline").read_bytes().startswith(b"/")]  # fmt: skip
    os.kill(raylet, signal.SIGKILL)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert np.load(run / "rewards.npy").tobytes() == np.load(local / "rewards.npy").tobytes()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("restart: the Ray node of unit"), err
    assert "continues from step" in lines[0]
    assert "(raylet)" not in out + err and "worker_pool.cc" not in out + err, out + err
    assert len(out.strip().splitlines()) == 1  # the run's own summary line

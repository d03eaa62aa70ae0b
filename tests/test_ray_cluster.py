"""A real two-node Ray cluster on this machine (`ray start --head`, then a second
`ray start --address`: the session's `ray_cluster`): `--backend ray --address` survives
the loss of the second node bit-identical to a local run, says in one line what it
restarted and from which step, and prints none of Ray's own log lines. The cluster's
processes are stopped by the fixture (only those: they are found by its own temp
folder)."""

import json
import os
import signal
import subprocess

import numpy as np
import pytest
from _helpers import mujoco_or_skip, processes, script, wait_until

from rlsnac.cli import train_main
from rlsnac.training.run_dir import generations

pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
pytestmark = pytest.mark.xdist_group("ray")

TRAIN = script("train")
ARGS = ["--sim", "mujoco", "--trials", "2", "--steps", "2000", "--checkpoint-every", "200",
        "--seed", "11", "--quiet"]  # fmt: skip


def test_lost_ray_node_heals_bit_identical_with_one_line(ray_cluster, tmp_path):
    """The second node (its raylet and every process it started) is killed while both
    nodes run a unit: the run finishes by itself, bit-identical to a local run, says in one
    line what it restarted, and summary.json records the restart. A node is then added
    back, for the tests after this one."""
    mujoco_or_skip()
    local = tmp_path / "local"
    assert train_main([*ARGS, "--workers", "1", "--out", str(local)]) == 0  # no start-up
    run = tmp_path / "ray"
    proc = subprocess.Popen(
        [*TRAIN, *ARGS, "--backend", "ray", "--address", ray_cluster.address, "--out", str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # Both units checkpointed: both nodes are busy, so the second node holds a unit.
        wait_until(
            lambda: all(generations(run / "checkpoints" / f"unit-{u:03d}") for u in (0, 1)),
            "a checkpoint of both units", 300, proc=proc,
        )  # fmt: skip
        (raylet,) = ray_cluster.worker_raylets()
        # The whole node: its raylet and every process it started (a unit's worker would
        # otherwise run on for a moment, and might hand in its result before it died).
        for pid in [p.pid for p in processes(parent=raylet)] + [raylet]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ray_cluster.add_node()
    assert proc.returncode == 0, err
    assert np.load(run / "rewards.npy").tobytes() == np.load(local / "rewards.npy").tobytes()
    lines = err.strip().splitlines()
    (restart,) = json.loads((run / "summary.json").read_text())["worker_restarts"]
    assert restart["restart"] == 1 and len(restart["units"]) == 1, restart
    assert "died" in restart["died"], restart
    assert len(lines) == 1 and lines[0].startswith("restart: the Ray node of unit"), err
    assert lines[0].startswith(f"restart: {restart['died']}; unit "), (lines[0], restart)
    assert "continues from step" in lines[0]
    assert "(raylet)" not in out + err and "worker_pool.cc" not in out + err, out + err
    assert len(out.strip().splitlines()) == 1  # the run's own summary line


def test_a_raylets_last_log_lines_stay_off_the_terminal(capsys):
    """What Ray's driver prints when a raylet dies (its last log lines, "pid" raylet) is
    dropped during a run; a worker's own lines still pass. (Whether a dying raylet's
    lines reach the driver at all depends on Ray's timing: the test above sees them only
    sometimes, so the filter is also tested on its own.)"""
    from ray._private import worker

    from rlsnac.training.backends import _quiet_ray_errors

    def batch(pid, text: str) -> dict:
        return {"pid": pid, "ip": "127.0.0.1", "is_err": True, "lines": [text],
                "task_name": None, "actor_name": None, "job": "01000000"}  # fmt: skip

    with _quiet_ray_errors():
        worker.print_to_stdstream(batch("raylet", "worker_pool.cc:612: a raylet's line"), False)
        worker.print_to_stdstream(batch(4242, "a worker's own line"), False)
    err = capsys.readouterr().err
    assert "worker_pool.cc" not in err and "a worker's own line" in err, err


def test_a_raylet_line_printed_while_ray_shuts_down_stays_off_the_terminal(monkeypatch, capsys):
    """Ray's error listener runs until `ray.shutdown()` joins it, and a lost node's message
    often arrives after the run's last result: the filter holds through the shutdown."""
    import ray
    from ray._private import worker

    from rlsnac.training import backends

    def shutdown() -> None:  # what the listener thread does on its way out
        worker.print_to_stdstream({"pid": "raylet", "is_err": False, "lines": [
            "The node with node id: f0c5 has been marked dead"]}, ignore_prefix=False)  # fmt: skip

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", lambda **kwargs: None)
    monkeypatch.setattr(ray, "shutdown", shutdown)
    monkeypatch.delenv(backends.RAY_LOGS_ENV, raising=False)
    with backends.ray_session():
        pass
    out, err = capsys.readouterr()
    assert "marked dead" not in out + err, out + err

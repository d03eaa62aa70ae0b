"""--backend ray on a real two-node Ray cluster on this machine (`ray start --head`, then
a second `ray start --address`): the same results as the local backend (runs, sweeps,
the MuJoCo limit search); a SIGKILLed Ray worker survived; restarts exhausted, then
--resume on Ray; Ctrl-C; the loss of the second node survived bit-identical, said in one
line, with none of Ray's own log lines. Every Ray process started here is stopped by the
suite's `ray_cluster` fixture (tests/conftest.py; only those: they are found by its temp
folder), or (Ctrl-C) by the run itself, which the test checks."""

import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest
from _helpers import (
    ROOT,
    ScriptProcess,
    env_with,
    mujoco_or_skip,
    processes,
    script,
    sigkill,
    wait_until,
)

ray = pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")

# Under xdist (-n), every test here runs on one worker, one after another: one test at a
# time uses the suite's cluster.
pytestmark = pytest.mark.xdist_group("ray")

from rlsnac.cli.sweep import sweep_main  # noqa: E402
from rlsnac.cli.train import train_main  # noqa: E402
from rlsnac.training.checkpoints import checkpoint_step, generations  # noqa: E402
from rlsnac.training.run_config import TrainConfig  # noqa: E402
from rlsnac.training.trainer import train  # noqa: E402


@pytest.fixture
def cluster(ray_cluster):
    """The suite's two-node `ray start` cluster (tests/conftest.py), this process connected."""
    return ray_cluster


#: The runs of the tests of a killed unit, node or driver below: long enough (a second or
#: more a unit) for a kill to land mid-run, and one local reference for them all.
KILL_STEPS, KILL_SEED = 3000, 6
KILL_ARGS = ["--sim", "mujoco", "--trials", "2", "--steps", str(KILL_STEPS),
             "--checkpoint-every", "100", "--seed", str(KILL_SEED), "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """`KILL_ARGS` run locally with one worker, uninterrupted (in this process)."""
    mujoco_or_skip()
    ref = tmp_path_factory.mktemp("reference") / "run"
    assert train_main([*KILL_ARGS, "--workers", "1", "--out", str(ref)]) == 0
    return ref


SIDES = ("local", "ray")
SIMS = {
    "kinematic": ["--sim", "kinematic", "--trials", "3", "--steps", "3000"],
    "mujoco": ["--sim", "mujoco", "--trials", "2", "--steps", "150"],
}


@pytest.mark.parametrize("sim", list(SIMS))
def test_ray_backend_is_bit_identical_to_local(sim, cluster, tmp_path):
    if sim == "mujoco":
        mujoco_or_skip()
    args = [*SIMS[sim], "--seed", "7", "--quiet"]
    assert train_main([*args, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert train_main([*args, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    local, remote = (
        json.loads((tmp_path / d / "summary.json").read_text()) for d in ("local", "ray")
    )
    assert (tmp_path / "local" / "rewards.npy").read_bytes() == (
        tmp_path / "ray" / "rewards.npy"
    ).read_bytes()
    assert remote["final_velocity"] == local["final_velocity"]
    if sim == "mujoco":  # one unit per CPU of the 2-node cluster
        assert remote["workers"] == 2


def test_sb3_trials_run_as_ray_tasks_bit_identical_to_local(cluster, tmp_path):
    """--backend ray --algo ppo runs each SB3 trial as a Ray task (not silently local)."""
    pytest.importorskip("stable_baselines3")
    args = ["--algo", "ppo", "--trials", "2", "--steps", "320", "--seed", "3", "--quiet"]
    assert train_main([*args, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert train_main([*args, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    rewards = [np.load(tmp_path / d / "rewards.npy") for d in ("local", "ray")]
    assert rewards[0].shape == (2, 320)
    assert rewards[0].tobytes() == rewards[1].tobytes()
    # one trial per CPU of the 2-node cluster: the trials really went to Ray
    assert json.loads((tmp_path / "ray" / "summary.json").read_text())["workers"] == 2


def _ray_unit_pids(cluster) -> list[int]:
    """The worker processes of `cluster` running a unit (Ray titles them `ray::_ray_unit`;
    a node's raylet starts its workers): not another Ray instance's on this machine."""
    return [p.pid for r in cluster.raylets()
            for p in processes(parent=r, cmdline_starts="ray::_ray_unit")]  # fmt: skip


def _sigkill_a_ray_unit_once_it_checkpointed(cluster, unit_dir: Path, thread, box) -> None:
    """While `thread` trains: once `unit_dir` holds a checkpoint and a Ray unit runs,
    SIGKILLs that unit's worker process."""
    pids = wait_until(
        lambda: generations(unit_dir) and _ray_unit_pids(cluster),
        "checkpoint and Ray unit", 180, alive=thread.is_alive, why=lambda: box,
    )  # fmt: skip
    os.kill(pids[0], signal.SIGKILL)


def test_sigkilled_ray_worker_restarts_from_its_checkpoint(cluster, reference, tmp_path):
    cfg = TrainConfig(sim="mujoco", trials=2, steps=KILL_STEPS, seed=KILL_SEED)  # KILL_ARGS
    box = {}

    def run():
        try:
            box["result"] = train(cfg, backend="ray", workers=2, run_dir=tmp_path,
                                  checkpoint_every=100)  # fmt: skip
        except BaseException as err:  # noqa: BLE001 - reported below
            box["error"] = err

    thread = threading.Thread(target=run)
    thread.start()
    _sigkill_a_ray_unit_once_it_checkpointed(
        cluster, tmp_path / "checkpoints" / "unit-001", thread, box
    )
    thread.join(timeout=300)
    assert "error" not in box, box
    result = box["result"]
    np.testing.assert_array_equal(result.rewards, np.load(reference / "rewards.npy"))
    (restart,) = result.worker_restarts
    assert "died" in restart["died"] and len(restart["units"]) == 1


def test_sweep_on_ray_equals_local(cluster, tmp_path):
    argv = ["--grid", "alpha=0.0003,0.001", "--trials", "2", "--steps", "2000", "--name", "s"]
    assert sweep_main([*argv, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert sweep_main([*argv, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    for ext in (".csv", ".md"):
        local = (tmp_path / "local" / f"s{ext}").read_bytes()
        assert local == (tmp_path / "ray" / f"s{ext}").read_bytes()


def test_exhausted_restarts_on_ray_then_resume_on_ray(cluster, reference, tmp_path, capsys):
    """A Ray worker SIGKILLed with --max-restarts 0: one line with the resume command, exit
    1; `--resume DIR --backend ray` then finishes it from its checkpoints, bit-identical."""
    run = tmp_path / "run"
    capsys.readouterr()
    box = {}

    def go():
        box["code"] = train_main([*KILL_ARGS, "--backend", "ray", "--max-restarts", "0",
                                  "--out", str(run)])  # fmt: skip

    thread = threading.Thread(target=go)
    thread.start()
    _sigkill_a_ray_unit_once_it_checkpointed(cluster, run / "checkpoints" / "unit-001", thread, box)
    thread.join(timeout=300)
    assert box == {"code": 1}
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    assert "the Ray worker of unit" in lines[0] and "died" in lines[0]
    assert f"python scripts/train.py --resume {run} --backend ray" in lines[0]
    assert not (run / "summary.json").exists()

    assert train_main(["--resume", str(run), "--backend", "ray", "--quiet"]) == 0
    assert (reference / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    summary = json.loads((run / "summary.json").read_text())
    assert max(summary["resumed_from_step"]) > 0 and summary["worker_restarts"] == []


def _tagged(tag: str) -> list[str]:
    """Processes whose environment holds RLSNAC_TEST_TAG=`tag` (a driver's Ray instance:
    its GCS, raylet and workers inherit the driver's environment)."""
    return [p.argv[0] if p.argv else "" for p in processes(environ=f"RLSNAC_TEST_TAG={tag}")]


def test_ctrl_c_on_ray_checkpoints_every_unit_and_leaves_no_ray_process(reference, tmp_path):
    """SIGINT to `train.py --backend ray` (its own local Ray instance): as on the local
    backend, exit 130, one line with the resume command, every unit checkpointed on the
    way out; and no process of its Ray instance outlives it."""
    run = tmp_path / "run"
    tag = f"ctrl-c-{os.getpid()}"
    # Its own Ray instance: not the suite's cluster (RAY_ADDRESS, /tmp/ray's last cluster).
    ray_tmp = tempfile.mkdtemp(prefix="rl-ray-", dir="/tmp")  # short: Ray's socket paths
    env = env_with(RLSNAC_TEST_TAG=tag, RAY_TMPDIR=ray_tmp)
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen(
        [*script("train"), *KILL_ARGS, "--backend", "ray", "--out", str(run)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        ck = run / "checkpoints"
        wait_until(lambda: generations(ck / "unit-000") and generations(ck / "unit-001"),
                   "checkpoint", 180, proc=proc)  # fmt: skip
        started = _tagged(tag)
        assert any("raylet" in c for c in started), started  # the check below can see them
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()

        # Ray's agents do not inherit the environment: they are found by their open logs.
        def left_over() -> list[str]:
            held = processes(open_under=ray_tmp)
            return _tagged(tag) + [p.argv[0] if p.argv else "" for p in held]

        wait_until(lambda: not left_over(), "its Ray's end", 20, interval=0.2, fail=False)
        left = left_over()
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert left == [], left
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "interrupted at step" in lines[0]
    assert f"python scripts/train.py --resume {run} --backend ray" in lines[0]
    assert not (run / "summary.json").exists()
    # Every unit wrote a checkpoint on its way out, and the run resumes from them.
    steps = [checkpoint_step(ck / f"unit-{i:03d}") for i in (0, 1)]
    assert all(0 < t < KILL_STEPS for t in steps), steps
    assert f"interrupted at step {min(steps)} of {KILL_STEPS}" in lines[0]
    assert train_main(["--resume", str(run), "--quiet"]) == 0
    assert (reference / "rewards.npy").read_bytes() == (run / "rewards.npy").read_bytes()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["resumed_from_step"] == steps


def test_mujoco_limit_search_on_ray_equals_local(cluster, monkeypatch):
    """`scripts/limit.py --sim mujoco --backend ray`: the same search, every episode a job
    of a Ray task; the result is identical to the local pool's."""
    mujoco_or_skip()
    import dataclasses

    from rlsnac.training import backend_ray
    from tools.limit.mujoco import QUICK_MUJOCO, mujoco_limits

    on_ray = []
    imap = backend_ray.ray_imap

    def counted(fn, items, chunksize=1):
        on_ray.extend(items)
        return imap(fn, items, chunksize)

    monkeypatch.setattr(backend_ray, "ray_imap", counted)

    tiny = dataclasses.replace(
        QUICK_MUJOCO, replay_steps=10, replay_warmup=2, vi_resolution_deg=3.0,
        cem_iterations=1, cem_population=4, cem_elite=2, cem_trials=2, cem_steps=20,
    )  # fmt: skip
    local = mujoco_limits(tiny, seed=2)
    assert on_ray == []
    remote = mujoco_limits(dataclasses.replace(tiny, backend="ray"), seed=2)
    assert len(on_ray) > 20  # every episode of the search went to Ray
    for r in (local, remote):
        r.pop("wall_time_s")
        r["settings"].pop("backend")
    assert json.dumps(local, sort_keys=True) == json.dumps(remote, sort_keys=True)


# --- a lost node, and Ray's own messages -------------------------------------------------
# Last: the lost-node test kills the second node (the `ray_cluster` fixture replaces it for
# a later test).


def _kill_window(run: Path) -> str | None:
    """ "open" once both units have a checkpoint and neither is in its last third (a kill
    then lands mid-run), "missed" once one is past that before the other's first, else
    None."""
    steps = [checkpoint_step(run / "checkpoints" / f"unit-{u:03d}") for u in (0, 1)]
    if max(steps) > 2 * KILL_STEPS // 3:
        return "missed"
    return "open" if min(steps) > 0 else None


def test_lost_ray_node_heals_bit_identical_with_one_line(cluster, reference, tmp_path):
    """The second node (its raylet and every process it started) is killed while both
    nodes run a unit: the run finishes by itself, bit-identical to a local run, says in one
    line what it restarted, and summary.json records the restart."""
    # The kill must land while both units run, so that the second node holds one. A unit
    # whose worker started a second late can find the other unit finished before its own
    # first checkpoint (a unit takes about a second): then that run ends unkilled and the
    # next attempt starts afresh.
    for attempt in range(3):
        run = tmp_path / f"ray-{attempt}"
        args = [*KILL_ARGS, "--backend", "ray", "--address", cluster.address, "--out", str(run)]
        proc = ScriptProcess("train", *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            window = wait_until(lambda run=run: _kill_window(run), "a checkpoint of both units",
                                300, proc=proc)  # fmt: skip
            if window == "missed":
                proc.communicate(timeout=600)
                continue
            (raylet,) = cluster.raylets(head=False)
            # The whole node: its raylet and every process it started (a unit's worker would
            # otherwise run on for a moment, and might hand in its result before it died).
            sigkill([p.pid for p in processes(parent=raylet)] + [raylet])
            out, err = proc.communicate(timeout=600)
            break
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    else:
        raise AssertionError(
            "in 3 runs one unit always finished before the other's first checkpoint"
        )
    assert proc.returncode == 0, err
    assert np.load(run / "rewards.npy").tobytes() == np.load(reference / "rewards.npy").tobytes()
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

    from rlsnac.training.backend_ray import quiet_ray_errors

    def batch(pid, text: str) -> dict:
        return {"pid": pid, "ip": "127.0.0.1", "is_err": True, "lines": [text],
                "task_name": None, "actor_name": None, "job": "01000000"}  # fmt: skip

    with quiet_ray_errors():
        worker.print_to_stdstream(batch("raylet", "worker_pool.cc:612: a raylet's line"), False)
        worker.print_to_stdstream(batch(4242, "a worker's own line"), False)
    err = capsys.readouterr().err
    assert "worker_pool.cc" not in err and "a worker's own line" in err, err


def test_a_raylet_line_printed_while_ray_shuts_down_stays_off_the_terminal(monkeypatch, capsys):
    """Ray's error listener runs until `ray.shutdown()` joins it, and a lost node's message
    often arrives after the run's last result: the filter holds through the shutdown."""
    import ray
    from ray._private import worker

    from rlsnac.training import backend_ray

    def shutdown() -> None:  # what the listener thread does on its way out
        worker.print_to_stdstream({"pid": "raylet", "is_err": False, "lines": [
            "The node with node id: f0c5 has been marked dead"]}, ignore_prefix=False)  # fmt: skip

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", lambda **kwargs: None)
    monkeypatch.setattr(ray, "shutdown", shutdown)
    monkeypatch.delenv(backend_ray.RAY_LOGS_ENV, raising=False)
    with backend_ray.ray_session():
        pass
    out, err = capsys.readouterr()
    assert "marked dead" not in out + err, out + err

"""Soak test of kills: a run SIGKILLed at 30+ moments drawn from a seed, resumed after
each, ends with exactly the rewards of an uninterrupted run, in both simulators, with
the process pool and on a Ray cluster.

Half of the moments are inside a checkpoint write: every atomic rename is delayed (a
`sitecustomize` on the run's PYTHONPATH, so pool and Ray workers have it too) and the
kill lands while the written file is still a `.tmp`. The other half are at a random time
after the run's next checkpoint (training, checkpoints, the final files).

Slow (minutes): `python -m pytest -m slow tests/test_soak.py`.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from _helpers import mujoco_or_skip, pids_holding, ray_start_cluster, script, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]

TRAIN = script("train")
KILLS = 30
PAUSE = 0.03  # seconds each atomic rename waits, so that kills can land inside writes
SLOW_RENAMES = f"""import os, time
_replace = os.replace
def _slow_replace(src, dst, *args, **kwargs):
    if str(src).endswith(".tmp"):
        time.sleep({PAUSE})
    return _replace(src, dst, *args, **kwargs)
os.replace = _slow_replace
"""
RUNS = {
    "kinematic": ["--sim", "kinematic", "--algo", "sga", "--trials", "3", "--steps", "120000",
                  "--checkpoint-every", "1000"],
    "mujoco": ["--sim", "mujoco", "--trials", "2", "--steps", "3000", "--workers", "2",
               "--checkpoint-every", "50"],
}  # fmt: skip


def _env(hooks: Path) -> dict:
    path = os.pathsep.join(p for p in (str(hooks), os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path}


def _newest(run: Path) -> tuple:
    """The newest checkpoint generation of every unit (a new one = progress)."""
    return tuple(sorted(p.name for p in run.glob("checkpoints/unit-*/state-*.npz")))[-4:]


def _temp_files(run: Path) -> bool:
    return any(run.glob("**/.*.tmp"))


def _soak(args: list[str], run: Path, seed: int, env: dict, after_kill=None) -> int:
    """Kills and resumes the run in `run` KILLS times, then lets it finish; the kills."""
    rng = np.random.default_rng(seed)
    kills = 0
    while True:
        if not (run / "config.json").is_file():  # killed before the run directory was made
            cmd = [*TRAIN, *args, "--out", str(run), "--overwrite"]
        else:
            backend = args[args.index("--backend") :] if "--backend" in args else []
            every = args[args.index("--checkpoint-every") :][:2]  # not part of config.json
            cmd = [*TRAIN, "--resume", str(run), "--quiet", *every, *backend]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)  # fmt: skip
        if kills < KILLS:
            # Each kill comes after at most the segment's first new checkpoint, so 30 kills
            # cannot finish the run (it has many more checkpoints than that).
            inside_write = bool(rng.integers(2))
            before = _newest(run)
            t0 = time.monotonic()
            while proc.poll() is None and time.monotonic() - t0 < 120:
                if inside_write and _temp_files(run):
                    time.sleep(rng.uniform(0, PAUSE / 2))
                    break
                if not inside_write and _newest(run) != before:
                    time.sleep(rng.uniform(0, 0.2))  # training, a checkpoint or the end
                    break
                time.sleep(0.002)
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                kills += 1
                if after_kill is not None:
                    after_kill()
                continue
        out, err = proc.communicate(timeout=900)
        if proc.returncode == 0 and (run / "summary.json").is_file():
            return kills
        # a kill in the middle of a previous write can leave nothing to resume from yet
        assert proc.returncode == 0 or kills < KILLS, err.decode()


@pytest.fixture
def hooks(tmp_path):
    folder = tmp_path / "hooks"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(SLOW_RENAMES)
    return folder


@pytest.mark.parametrize("sim", list(RUNS))
def test_thirty_kills_with_the_pool(sim, hooks, tmp_path):
    if sim == "mujoco":
        mujoco_or_skip()
    args = [*RUNS[sim], "--seed", "2", "--quiet"]
    ref = tmp_path / "ref"
    subprocess.run([*TRAIN, *args, "--out", str(ref)], check=True, capture_output=True)
    run = tmp_path / "run"
    kills = _soak(args, run, seed=100 + len(sim), env=_env(hooks))
    assert kills == KILLS
    assert np.load(run / "rewards.npy").tobytes() == np.load(ref / "rewards.npy").tobytes()


@pytest.mark.parametrize("sim", list(RUNS))
def test_thirty_kills_on_ray(sim, hooks, tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[ray]')")
    if sim == "mujoco":
        mujoco_or_skip()
    with ray_start_cluster(nodes=1, cpus=2, env=_env(hooks)) as (address, temp):
        args = [*RUNS[sim], "--seed", "2", "--quiet", "--backend", "ray", "--address", address]
        ref = tmp_path / "ref"
        local = args[: args.index("--backend")]
        subprocess.run([*TRAIN, *local, "--out", str(ref)], check=True, capture_output=True)

        def drained() -> None:
            """Ray ends a dead driver's tasks: wait for them, so two writers never meet."""
            wait_until(
                lambda: not pids_holding("ray::_ray_unit"),
                "the killed driver's Ray units to end", 60,
            )  # fmt: skip

        run = tmp_path / "run"
        kills = _soak(args, run, seed=200 + len(sim), env={**_env(hooks)}, after_kill=drained)
        assert kills == KILLS
        assert np.load(run / "rewards.npy").tobytes() == np.load(ref / "rewards.npy").tobytes()
        del temp

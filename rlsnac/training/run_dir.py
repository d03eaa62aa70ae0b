"""The run directory: its result files, and what a run's summary says.

    <run>/config.json     the resolved config, library versions, git commit (written first)
    <run>/rewards.npy     float64 (trials, steps), cm per step; NaN after a trial stopped
    <run>/policy.npz      final theta per trial and what is needed to reload it
    <run>/policy-<k>.zip  SB3 learners: trial k's model as SB3 saves it (`PPO.load`-able)
    <run>/summary.json    final velocities, events, speed (written last: marks a complete run)
    <run>/checkpoints/    the units' checkpoints (`rlsnac.training.checkpoints`)

Every file is written atomically (temp file + rename). rewards.npy is streamed together
from the checkpoints' reward chunks (`rlsnac.training.checkpoints.assemble_rewards`) when
the run has a run directory; `write_run` then leaves it in place.

Layer: training.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shutil
import subprocess
from pathlib import Path

import numpy as np

from rlsnac.core import robot
from rlsnac.core.atomic_files import (
    write_bytes_atomic,
    write_json_atomic,
    write_npy_atomic,
    write_npz_atomic,
    write_stream_atomic,
)
from rlsnac.core.limits_file import known_limit
from rlsnac.learners.registry import learner_entry
from rlsnac.training.checkpoints import PIECE, npy_header
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_options import RunOptions
from rlsnac.training.run_stats import velocity_stats

RESULT_FILES = ("config.json", "rewards.npy", "summary.json", "policy.npz")


@dataclasses.dataclass
class TrainResult:
    config: TrainConfig
    rewards: np.ndarray
    """(trials, steps) float64, cm per step; NaN after a trial stopped. With a run
    directory: `<run>/rewards.npy` opened read-only as a memory map (`assemble_rewards`)."""
    theta: np.ndarray
    """(trials, 2, F) final logistic-policy parameters (F = 3 for the paper's policy over s,
    3 + policy_rbf^2 for nac-robust's RBF policy; None for a learner without them)."""
    learner_state: dict
    """Final learner state per unit, keyed by the unit's first trial."""
    events: list[dict]
    wall_time_s: float
    workers: int = 1
    trial_steps_run: int | None = None
    """Trial-steps computed by this call (fewer than trials x steps after a resume)."""
    jit: dict | None = None
    """`fused.warm_up`'s {"seconds", "compiled"}: kernel compile/load time, not in wall_time_s."""
    resumed_from_step: list[int] | None = None
    """Per trial: the step this call started from (0, or its unit's checkpoint on a resume)."""
    worker_restarts: list[dict] | None = None
    """Pool restarts after a worker died: {"restart", "died", "units"} each."""
    policy: dict | None = None
    """The arrays policy.npz holds for the learner ({"theta": theta} for RLS-NAC and SGA,
    {"q": ...} for Q-learning, SB3's zip bytes per trial); None = {"theta": theta}."""
    options: RunOptions | None = None
    """The resolved options the call ran with (`rlsnac.training.run_options`)."""


def _is_file(rewards: np.ndarray, path: Path) -> bool:
    """Whether `rewards` is the whole of the .npy `path`, memory-mapped."""
    if not isinstance(rewards, np.memmap) or rewards.filename is None or not path.is_file():
        return False
    try:
        if not os.path.samefile(rewards.filename, path):
            return False
        size = path.stat().st_size
    except OSError:
        return False
    header = len(npy_header(rewards.shape))
    return (
        rewards.offset == header and rewards.flags.c_contiguous and size == header + rewards.nbytes
    )


def summarize(result: TrainResult) -> dict:
    st = velocity_stats(result.rewards, result.config.window)
    summary = {
        "sim": result.config.sim,
        "algo": result.config.algo,
        "trials": result.config.trials,
        "steps": result.config.steps,
        "window": st["window"],
        "final_velocity": st["per_trial"],
        "final_velocity_mean": st["mean"],
        "final_velocity_std": st["std"],
        "trials_ok": st["trials_ok"],
        "events": result.events,
        "wall_time_s": result.wall_time_s,
        "workers": result.workers,
        # This call's own work over its own time: a resumed run counts only what it ran.
        "steps_per_s": (
            result.config.trials * result.config.steps
            if result.trial_steps_run is None
            else result.trial_steps_run
        )
        / max(result.wall_time_s, 1e-9),
        "units": {"final_velocity": "cm per control step"},
    }
    if result.resumed_from_step is not None:
        summary["resumed_from_step"] = result.resumed_from_step
    if result.worker_restarts is not None:
        summary["worker_restarts"] = result.worker_restarts
    if result.jit is not None:
        summary["kernel_warmup_s"] = result.jit["seconds"]
        summary["kernels_compiled"] = result.jit["compiled"]
    if result.events:
        summary["note"] = (
            "rewards.npy holds NaN for a stopped trial from the step after its event on; "
            "final_velocity is null for such trials and the mean/std are over the others"
        )
    limit = known_limit(result.config.sim, noise=result.config.noise)
    if limit is not None:
        summary["velocity_limit"] = limit
        if summary["final_velocity_mean"] is not None:
            summary["final_velocity_fraction_of_limit"] = summary["final_velocity_mean"] / limit
    return summary


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def versions(*extra: str) -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("numpy", "numba", "mujoco", "dm-control", "dm-env", "gymnasium", *extra):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def resolved_config(config: TrainConfig) -> dict:
    # The libraries a whole-trial learner (Stable-Baselines3) runs on, too.
    sb3 = learner_entry(config.algo).trial_trainer is not None
    extra = ("torch", "stable-baselines3") if sb3 else ()
    return {
        "config": config.to_dict(),
        "learner_class": type(config.learner).__name__,
        "versions": versions(*extra),
        "git_commit": _git_commit(),
    }


def holds_run(out_dir: Path) -> bool:
    return any((out_dir / name).exists() for name in RESULT_FILES)


def create_unique(base: str | Path) -> Path:
    """Creates and returns a new, empty directory `base`, else `base-2`, `base-3`, ...

    Exclusive (mkdir fails if the name exists), so runs started at the same moment
    never share a directory.
    """
    base = Path(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        path = base if k == 1 else base.with_name(f"{base.name}-{k}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{base}: 10,000 run directories of this name exist")


def start_run(config: TrainConfig, out_dir: str | Path, options: RunOptions | None = None) -> None:
    """Writes config.json before training, so that a killed run can be resumed; with
    `options`, it also records (under "options") how the run was started."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    saved = resolved_config(config)
    if options is not None:
        saved["options"] = options.to_dict()
    write_json_atomic(out / "config.json", saved)


def write_run(result: TrainResult, out_dir: str | Path) -> dict:
    """Writes config.json (if missing), rewards.npy (unless it is already there: see
    `assemble_rewards`), policy.npz, (SB3) policy-<k>.zip per trial and summary.json
    atomically.

    Returns the summary. summary.json is written last: it marks a complete run.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(result)
    if not (out / "config.json").exists():
        write_json_atomic(out / "config.json", resolved_config(result.config))
    rewards = out / "rewards.npy"
    if _is_file(result.rewards, rewards):
        pass  # assembled there by `train` (with this run directory): already in place
    elif isinstance(result.rewards, np.memmap) and _is_file(
        result.rewards, Path(result.rewards.filename)
    ):  # another run directory's rewards.npy: copied by file reads, not through the map
        with open(result.rewards.filename, "rb") as src:
            write_stream_atomic(rewards, lambda f: shutil.copyfileobj(src, f, PIECE))
    else:
        write_npy_atomic(rewards, result.rewards)
    policy = result.policy if result.policy is not None else {"theta": result.theta}
    write_npz_atomic(
        out / "policy.npz",
        **policy,
        sim=np.array(result.config.sim),
        algo=np.array(result.config.algo),
        seed=np.array(result.config.seed),
        features=np.array("s = [x1, x2, 1], x_i = 2 (j_i - lo_i) / (hi_i - lo_i) - 1"),
        joint_lower_deg=robot.JOINT_LOWER_DEG,
        joint_upper_deg=robot.JOINT_UPPER_DEG,
    )
    for key, data in policy.items():  # SB3: each trial's model, as SB3 saves it
        if key.startswith(SB3_ZIP_KEY):
            trial = int(key[len(SB3_ZIP_KEY) :])
            write_bytes_atomic(out / sb3_policy_name(trial), np.asarray(data).tobytes())
    write_json_atomic(out / "summary.json", summary)
    return summary


#: policy.npz's key of SB3 trial k's model zip (bytes): f"{SB3_ZIP_KEY}{k}".
SB3_ZIP_KEY = "sb3_zip_"


def sb3_policy_name(trial: int) -> str:
    """The file of SB3 trial `trial`'s model in a run directory, `PPO.load`-able (or A2C's,
    DQN's): the same bytes as policy.npz's sb3_zip_<trial>."""
    return f"policy-{trial}.zip"


def load_policy(run_dir: str | Path, trial: int = 0) -> np.ndarray:
    """theta (2, F) of `trial` from a run's policy.npz (F = 3: the paper's policy over s;
    a nac-robust run's policy.npz also holds the features, see its `policy_actions`)."""
    path = Path(run_dir) / "policy.npz"
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist; expected the policy.npz of a scripts/train.py run"
        )
    with np.load(path) as f:
        if "theta" not in f:
            raise ValueError(
                f"{path} holds the policy of --algo {f['algo']}, which has no theta; "
                "load it through rlsnac.learners.registry.LEARNERS[algo].policy_actions"
            )
        theta = f["theta"]
    if not 0 <= trial < theta.shape[0]:
        raise ValueError(f"trial={trial} is outside 0..{theta.shape[0] - 1} for {path}")
    return theta[trial]


def load_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig saved in a run directory's config.json."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise ValueError(f"{path} does not exist; expected a run directory of scripts/train.py")
    try:
        with open(path) as f:
            return TrainConfig.from_dict(json.load(f)["config"])
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{path} is not a valid run config: {err}") from None

"""The run directory: result files, checkpoints, and what a run's summary says.

    <run>/config.json     the resolved config, library versions, git commit (written first)
    <run>/rewards.npy     float64 (trials, steps), cm per step; NaN after a trial stopped
    <run>/policy.npz      final theta per trial and what is needed to reload it
    <run>/summary.json    final velocities, events, speed (written last: marks a complete run)
    <run>/checkpoints/    one file per unit, plus units.json (the trial grouping)

Every file is written atomically (temp file + rename).

Layer: training.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import platform
import subprocess
from pathlib import Path

import numpy as np

from rlsnac import spec
from rlsnac.config import TrainConfig
from rlsnac.io import write_bytes_atomic, write_json_atomic, write_npy_atomic, write_npz_atomic
from rlsnac.limit.store import known_limit
from rlsnac.registry import learner_entry

RESULT_FILES = ("config.json", "rewards.npy", "summary.json", "policy.npz")
CHECKPOINT_DIR = "checkpoints"
_CKPT_VERSION = 1


@dataclasses.dataclass
class TrainResult:
    config: TrainConfig
    rewards: np.ndarray
    """(trials, steps) float64, cm per step; NaN after a trial stopped."""
    theta: np.ndarray
    """(trials, 2, 3) final logistic-policy parameters (None for a learner without them)."""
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
    policy: dict | None = None
    """The arrays policy.npz holds for the learner ({"theta": theta} for RLS-NAC and SGA,
    {"q": ...} for Q-learning, SB3's zip bytes per trial); None = {"theta": theta}."""


def save_checkpoint(path: str, state: dict) -> None:
    write_bytes_atomic(path, pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL), fsync=False)


def load_checkpoint(path: str | Path) -> dict:
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError) as err:
        raise ValueError(f"checkpoint {path} cannot be read: {err}") from None
    if not isinstance(state, dict) or state.get("version") != _CKPT_VERSION:
        raise ValueError(f"checkpoint {path} is not a version-{_CKPT_VERSION} rlsnac checkpoint")
    return state


def checkpoint_path(run_dir: Path | None, unit_index: int) -> str | None:
    if run_dir is None:
        return None
    return str(Path(run_dir) / CHECKPOINT_DIR / f"unit-{unit_index:03d}.pkl")


def final_velocity(rewards: np.ndarray, window: int) -> np.ndarray:
    """Per trial: mean reward over the last `window` steps (NaN if the trial stopped)."""
    return rewards[:, -min(window, rewards.shape[1]) :].mean(axis=1)


def velocity_stats(rewards: np.ndarray, window: int) -> dict:
    """Final velocity per trial and over the trials that did not stop (None where undefined)."""
    v = final_velocity(rewards, window)
    ok = v[np.isfinite(v)]
    std = float(ok.std(ddof=1)) if ok.size > 1 else None
    return {
        "per_trial": [float(x) if np.isfinite(x) else None for x in v],
        "mean": float(ok.mean()) if ok.size else None,
        "std": std,
        "sem": None if std is None else std / float(np.sqrt(ok.size)),
        "trials_ok": int(ok.size),
        "window": min(window, rewards.shape[1]),
    }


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


def start_run(config: TrainConfig, out_dir: str | Path) -> None:
    """Writes config.json before training, so that a killed run can be resumed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "config.json", resolved_config(config))


def write_run(result: TrainResult, out_dir: str | Path) -> dict:
    """Writes config.json (if missing), rewards.npy, policy.npz, summary.json atomically.

    Returns the summary. summary.json is written last: it marks a complete run.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(result)
    if not (out / "config.json").exists():
        write_json_atomic(out / "config.json", resolved_config(result.config))
    write_npy_atomic(out / "rewards.npy", result.rewards)
    policy = result.policy if result.policy is not None else {"theta": result.theta}
    write_npz_atomic(
        out / "policy.npz",
        **policy,
        sim=np.array(result.config.sim),
        algo=np.array(result.config.algo),
        seed=np.array(result.config.seed),
        features=np.array("s = [x1, x2, 1], x_i = 2 (j_i - lo_i) / (hi_i - lo_i) - 1"),
        joint_lower_deg=spec.JOINT_LOWER_DEG,
        joint_upper_deg=spec.JOINT_UPPER_DEG,
    )
    write_json_atomic(out / "summary.json", summary)
    return summary


def load_policy(run_dir: str | Path, trial: int = 0) -> np.ndarray:
    """theta (2, 3) of `trial` from a run's policy.npz."""
    path = Path(run_dir) / "policy.npz"
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist; expected the policy.npz of a scripts/train.py run"
        )
    with np.load(path) as f:
        if "theta" not in f:
            raise ValueError(
                f"{path} holds the policy of --algo {f['algo']}, which has no theta; "
                "load it through rlsnac.registry.LEARNERS[algo].policy_actions"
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

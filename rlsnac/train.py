"""Training: T steps of N independent trials of a learner on a simulator.

    result = train(TrainConfig(sim="kinematic", algo="nac", trials=10, steps=20_000))
    write_run(result, "runs/nac")

Each step t, for all trials at once:

    a_t ~ pi_theta_t(. | s_t)
    r_t, s_{t+1} = sim.step(a_t)
    learner.update(s_t, a_t, r_t, s_{t+1})

A trial whose simulator fails (MuJoCo warning or PhysicsError) or whose
learner state turns non-finite stops there: its rewards are NaN from that step
on, the event (trial, step, what, message) goes into `summary.json`, and the
other trials go on.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rlsnac import spec
from rlsnac.config import NACConfig, TrainConfig
from rlsnac.envs import make_batch
from rlsnac.io import write_json_atomic, write_npy_atomic, write_npz_atomic
from rlsnac.nac import RLSNAC
from rlsnac.rng import BlockUniform, trial_seeds
from rlsnac.sga import SGA

RESULT_FILES = ("config.json", "rewards.npy", "summary.json", "policy.npz")


@dataclasses.dataclass
class TrainResult:
    config: TrainConfig
    rewards: np.ndarray
    """(trials, steps) float64, cm per step; NaN after a trial stopped."""
    theta: np.ndarray
    """(trials, 2, 3) final policy parameters."""
    learner_state: dict
    events: list[dict]
    wall_time_s: float


def make_learner(config: TrainConfig) -> RLSNAC | SGA:
    if config.algo == "nac":
        return RLSNAC(config.learner, config.trials)
    return SGA(config.learner, config.trials)


def train(config: TrainConfig, progress: bool = False) -> TrainResult:
    """Runs the experiment `config` and returns its rewards and final state."""
    seeds = trial_seeds(config.seed, config.trials)
    sim = make_batch(config.sim, [env for env, _ in seeds], noise=config.noise)
    learner = make_learner(config)
    uniforms = BlockUniform([pol for _, pol in seeds], (spec.NUM_JOINTS,))
    n, steps = config.trials, config.steps
    rewards = np.full((n, steps), np.nan)
    events = sim.events  # the simulator appends its own failures here
    active = np.ones(n, dtype=bool)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"{config.algo}/{config.sim}", unit="step", file=sys.stderr)
    start = time.perf_counter()
    s_t = spec.features(sim.observe())
    for t in range(steps):
        a_t = learner.act(s_t, uniforms.next())
        r_t = sim.step(a_t, t)
        s_tp1 = spec.features(sim.observe())
        active &= sim.alive
        learner.update(s_t, a_t, np.where(active, r_t, 0.0), s_tp1, active=active)
        broken = active & ~learner.finite()
        if broken.any():
            for k in np.flatnonzero(broken):
                events.append(
                    {
                        "trial": int(k),
                        "step": t,
                        "what": "learner",
                        "message": f"learner state of trial {k} became non-finite at step {t}",
                    }
                )
            active &= ~broken
        rewards[:, t] = np.where(active | broken, r_t, np.nan)
        s_t = s_tp1
        if bar is not None and (t % 100 == 99 or t == steps - 1):
            bar.update(t + 1 - bar.n)
    if bar is not None:
        bar.close()
    return TrainResult(
        config=config,
        rewards=rewards,
        theta=learner.theta.copy(),
        learner_state=learner.get_state(),
        events=list(events),
        wall_time_s=time.perf_counter() - start,
    )


def final_velocity(rewards: np.ndarray, window: int) -> np.ndarray:
    """Per trial: mean reward over the last `window` steps (NaN if the trial stopped)."""
    return rewards[:, -min(window, rewards.shape[1]) :].mean(axis=1)


def summarize(result: TrainResult) -> dict:
    v = final_velocity(result.rewards, result.config.window)
    ok = np.isfinite(v)
    summary = {
        "sim": result.config.sim,
        "algo": result.config.algo,
        "trials": result.config.trials,
        "steps": result.config.steps,
        "window": min(result.config.window, result.config.steps),
        "final_velocity": [float(x) if np.isfinite(x) else None for x in v],
        "final_velocity_mean": float(v[ok].mean()) if ok.any() else None,
        "final_velocity_std": float(v[ok].std(ddof=1)) if ok.sum() > 1 else None,
        "trials_ok": int(ok.sum()),
        "events": result.events,
        "wall_time_s": result.wall_time_s,
        "steps_per_s": result.config.trials * result.config.steps / max(result.wall_time_s, 1e-9),
        "units": {"final_velocity": "cm per control step"},
    }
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


def versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("numpy", "mujoco", "dm-control", "dm-env"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def resolved_config(config: TrainConfig) -> dict:
    return {
        "config": config.to_dict(),
        "learner_class": type(config.learner).__name__,
        "versions": versions(),
        "git_commit": _git_commit(),
    }


def holds_run(out_dir: Path) -> bool:
    return any((out_dir / name).exists() for name in RESULT_FILES)


def write_run(result: TrainResult, out_dir: str | Path) -> dict:
    """Writes config.json, rewards.npy, summary.json, policy.npz atomically; returns the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(result)
    write_json_atomic(out / "config.json", resolved_config(result.config))
    write_npy_atomic(out / "rewards.npy", result.rewards)
    write_npz_atomic(
        out / "policy.npz",
        theta=result.theta,
        sim=np.array(result.config.sim),
        algo=np.array(result.config.algo),
        seed=np.array(result.config.seed),
        features=np.array("s = [x1, x2, 1], x_i = 2 (j_i - lo_i) / (hi_i - lo_i) - 1"),
        joint_lower_deg=spec.JOINT_LOWER_DEG,
        joint_upper_deg=spec.JOINT_UPPER_DEG,
    )
    # summary.json last: its presence marks a complete run.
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
        theta = f["theta"]
    if not 0 <= trial < theta.shape[0]:
        raise ValueError(f"trial={trial} is outside 0..{theta.shape[0] - 1} for {path}")
    return theta[trial]


def load_config(run_dir: str | Path) -> TrainConfig:
    with open(Path(run_dir) / "config.json") as f:
        return TrainConfig.from_dict(json.load(f)["config"])


__all__ = [
    "NACConfig",
    "TrainConfig",
    "TrainResult",
    "train",
    "summarize",
    "write_run",
    "load_policy",
    "load_config",
]

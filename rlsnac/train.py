"""Training: T steps of N independent trials of a learner on a simulator.

    result = train(TrainConfig(sim="kinematic", algo="nac", trials=10, steps=20_000))
    write_run(result, "runs/nac")

Each step t, for all trials of a *unit* at once:

    a_t ~ pi_theta_t(. | s_t)
    r_t, s_{t+1} = sim.step(a_t)
    learner.update(s_t, a_t, r_t, s_{t+1})

Units. Trials are independent, and each trial's numbers do not depend on
which other trials share its arrays (tested), so the trainer may group them
freely: the kinematic simulator runs all trials as one vectorized unit in one
process; MuJoCo runs one unit per trial, spread over `workers` processes.
Results are bit-identical whatever the number of workers.

Checkpoints. Every `checkpoint_every` steps, each unit atomically writes
everything needed to continue exactly (learner, simulator and RNG states, the
rewards so far) to `<run>/checkpoints/unit-XXX.pkl`; `train(..., resume=True)`
continues each unit from its own checkpoint, so a run killed at any moment
and resumed gives the same rewards as an uninterrupted one. A stop request
(SIGINT) is honoured at a step boundary: each unit checkpoints and returns.

Guards. A trial whose simulator fails (MuJoCo warning or PhysicsError) or
whose learner state turns non-finite or larger than `max_abs_state` stops at
that step: its rewards are NaN from then on, the event (trial, step, what,
message) goes into `summary.json`, and the other trials go on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing as mp
import os
import pickle
import platform
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from rlsnac import fused, spec
from rlsnac.config import NACConfig, TrainConfig
from rlsnac.envs import KinematicBatch, make_batch
from rlsnac.io import write_bytes_atomic, write_json_atomic, write_npy_atomic, write_npz_atomic
from rlsnac.limit.store import known_limit
from rlsnac.nac import RLSNAC
from rlsnac.rng import BlockUniform, trial_seeds
from rlsnac.sga import SGA

RESULT_FILES = ("config.json", "rewards.npy", "summary.json", "policy.npz")
CHECKPOINT_DIR = "checkpoints"
_CKPT_VERSION = 1
#: How often (steps) a unit looks at the stop flag and reports progress.
_POLL = 64


class Interrupted(Exception):
    """Training stopped on request (SIGINT) after writing checkpoints."""

    def __init__(self, step: int):
        super().__init__(f"interrupted at step {step}")
        self.step = step


@dataclasses.dataclass
class TrainResult:
    config: TrainConfig
    rewards: np.ndarray
    """(trials, steps) float64, cm per step; NaN after a trial stopped."""
    theta: np.ndarray
    """(trials, 2, 3) final policy parameters."""
    learner_state: dict
    """Final learner state per unit, keyed by the unit's first trial."""
    events: list[dict]
    wall_time_s: float
    workers: int = 1
    trial_steps_run: int | None = None
    """Trial-steps computed by this call (fewer than trials x steps after a resume)."""
    jit: dict | None = None
    """`fused.warm_up`'s {"seconds", "compiled"}: kernel compile/load time, not in wall_time_s."""


def make_learner(config: TrainConfig, num_trials: int | None = None) -> RLSNAC | SGA:
    n = config.trials if num_trials is None else num_trials
    if config.algo == "nac":
        return RLSNAC(config.learner, n)
    return SGA(config.learner, n)


def units_for(config: TrainConfig, workers: int) -> list[list[int]]:
    """How trials are grouped into units that step in lock-step.

    Kinematic: one vectorized unit. MuJoCo: `workers` balanced groups of
    consecutive trials, so that each process batches its learners (one RLS-NAC
    update for 5 trials costs about what one for 1 trial costs). Results do not
    depend on the grouping; a resumed run keeps the grouping it started with.
    """
    if config.sim == "kinematic":
        return [list(range(config.trials))]
    groups = np.array_split(np.arange(config.trials), min(workers, config.trials))
    return [[int(k) for k in g] for g in groups]


def _saved_units(run_dir: Path | None, config: TrainConfig) -> list[list[int]] | None:
    path = None if run_dir is None else run_dir / CHECKPOINT_DIR / "units.json"
    if path is None or not path.is_file():
        return None
    units = json.loads(path.read_text())["units"]
    if sorted(k for u in units for k in u) != list(range(config.trials)):
        raise ValueError(f"{path} does not cover trials 0..{config.trials - 1}")
    return units


@dataclasses.dataclass
class _Job:
    config: TrainConfig
    trial_ids: list[int]
    checkpoint: str | None
    checkpoint_every: int
    resume: bool
    compiled: bool = True


# Per-process plumbing for units run in a pool: a shared progress counter per
# unit and a shared stop flag set by the parent on SIGINT.
_progress = None
_stop = None


def _init_worker(progress, stop) -> None:
    global _progress, _stop
    # The parent turns Ctrl-C into the stop flag; a worker must not die half-way
    # through a step (its last checkpoint would still be fine, but this is cleaner).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    _progress, _stop = progress, stop


def _die_with_parent() -> None:
    """A worker whose parent was killed (SIGKILL) must not live on: it would keep
    writing checkpoints into a run that is being resumed. Linux: PR_SET_PDEATHSIG;
    elsewhere `_run_unit` notices the new parent pid within a few steps."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


@contextlib.contextmanager
def _sigint_sets(stop) -> Iterator[None]:
    """While inside, Ctrl-C sets `stop` (honoured at a step boundary) instead of raising.

    Only the main thread of the main process may install a handler; elsewhere (a train()
    run inside a pool worker) the parent's flag is the way to stop.
    """
    if mp.current_process().name != "MainProcess" or (
        threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _save_unit(path: str, state: dict) -> None:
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


def _run_unit(job: _Job, unit_index: int = 0, stop=None, on_progress=None) -> dict:
    """Runs (or continues) one unit to the end, or until `stop` is set.

    Progress (steps done) goes to `on_progress(unit_index, t)` when given, else
    to the pool's shared counters.
    """
    config, ids = job.config, job.trial_ids
    stop = stop if stop is not None else _stop
    seeds = trial_seeds(config.seed, config.trials)
    sim = make_batch(config.sim, [seeds[k][0] for k in ids], noise=config.noise)
    learner = make_learner(config, len(ids))
    uniforms = BlockUniform([seeds[k][1] for k in ids], (spec.NUM_JOINTS,))
    n, steps = len(ids), config.steps
    rewards = np.full((n, steps), np.nan)
    active = np.ones(n, dtype=bool)
    events: list[dict] = []
    t0 = 0

    def state_at(t: int) -> dict:
        return {
            "version": _CKPT_VERSION,
            "config": config.to_dict(),
            "trial_ids": list(ids),
            "t": t,
            "rewards": rewards[:, :t].copy(),
            "active": active.copy(),
            "events": list(events),
            "learner": learner.get_state(),
            "sim": sim.get_state(),
            "uniforms": uniforms.get_state(),
        }

    if job.resume and job.checkpoint and os.path.exists(job.checkpoint):
        ck = load_checkpoint(job.checkpoint)
        if ck["config"] != config.to_dict() or ck["trial_ids"] != list(ids):
            raise ValueError(
                f"checkpoint {job.checkpoint} belongs to another experiment or trial grouping"
            )
        t0 = int(ck["t"])
        rewards[:, :t0] = ck["rewards"]
        active[:] = ck["active"]
        events = list(ck["events"])
        learner.set_state(ck["learner"])
        sim.set_state(ck["sim"])
        uniforms.set_state(ck["uniforms"])
    sim.alive &= active

    parent = os.getppid()

    def report(t: int) -> None:
        if _progress is not None and os.getppid() != parent:
            raise SystemExit(f"worker for trials {ids}: the training process died; stopping")
        if on_progress is not None:
            on_progress(unit_index, t)
        elif _progress is not None:
            _progress[unit_index] = t

    def stop_trials(broken: dict[int, int]) -> None:
        for k, step in broken.items():
            events.append(
                {
                    "trial": ids[k],
                    "step": step,
                    "what": "learner",
                    "message": (
                        f"learner state of trial {ids[k]} became non-finite or exceeded "
                        f"{config.max_abs_state:g} in magnitude at step {step}; trial stopped"
                    ),
                }
            )

    compiled = job.compiled and isinstance(sim, KinematicBatch)
    s_t = spec.features(sim.observe())

    def advance(t_a: int, t_b: int) -> None:
        """Steps t_a <= t < t_b of this unit; rewards, events and `active` are updated."""
        nonlocal s_t, active
        if compiled:
            stop_trials(
                fused.advance(
                    learner,
                    sim.sim,
                    uniforms,
                    t_a,
                    t_b,
                    config.max_abs_state,
                    active,
                    rewards[:, t_a:t_b],
                )
            )
            return
        for t in range(t_a, t_b):
            a_t = learner.act(s_t, uniforms.next())
            r_t = sim.step(a_t, t)
            s_tp1 = spec.features(sim.observe())
            for ev in sim.events:
                events.append({**ev, "trial": ids[ev["trial"]]})
            sim.events.clear()
            active &= sim.alive
            learner.update(s_t, a_t, np.where(active, r_t, 0.0), s_tp1, active=active)
            broken = active & ~learner.healthy(config.max_abs_state)
            stop_trials({int(k): t for k in np.flatnonzero(broken)})
            rewards[:, t] = np.where(active, r_t, np.nan)
            active &= ~broken
            sim.alive &= active
            s_t = s_tp1

    # Steps run in chunks that end at every multiple of _POLL and of checkpoint_every,
    # so the stop flag and the checkpoints are seen at the same steps on either path.
    every = job.checkpoint_every if job.checkpoint else 0
    interrupted = False
    t = t0
    while t < steps:
        if t % _POLL == 0:
            report(t)
            if stop is not None and stop.is_set() and t > t0:
                interrupted = True
                break
        if every and t > t0 and t % every == 0:
            _save_unit(job.checkpoint, state_at(t))
        t_next = min(steps, (t // _POLL + 1) * _POLL)
        if every:
            t_next = min(t_next, (t // every + 1) * every)
        advance(t, t_next)
        t = t_next
    report(t)
    if job.checkpoint:
        _save_unit(job.checkpoint, state_at(t))
    return {
        "trial_ids": list(ids),
        "t": t,
        "t_start": t0,
        "interrupted": interrupted,
        "rewards": rewards,
        "theta": learner.theta.copy(),
        "learner": learner.get_state(),
        "events": events,
    }


def _checkpoint_path(run_dir: Path | None, unit_index: int) -> str | None:
    if run_dir is None:
        return None
    return str(Path(run_dir) / CHECKPOINT_DIR / f"unit-{unit_index:03d}.pkl")


def train(
    config: TrainConfig,
    progress: bool = False,
    workers: int | None = None,
    run_dir: str | Path | None = None,
    checkpoint_every: int = 0,
    resume: bool = False,
    compiled: bool = True,
) -> TrainResult:
    """Runs the experiment `config` and returns its rewards and final state.

    Args:
      progress: show a tqdm bar on stderr.
      workers: processes for MuJoCo units (default: all cores; 1 = in this process).
      run_dir: where checkpoints go (`<run_dir>/checkpoints/`); None = no checkpoints.
      checkpoint_every: steps between checkpoints (0 = only at the end or on a stop).
      resume: continue each unit from its checkpoint in `run_dir`, if there is one.
      compiled: run kinematic units through the compiled loop of `rlsnac.fused`
        (False: the step-by-step loop MuJoCo units use; same rewards bit for bit).

    Raises:
      Interrupted: on SIGINT, after every unit wrote a checkpoint (needs `run_dir`
        to be resumable).
    """
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise ValueError(f"workers={workers!r} is not a positive integer")
    if isinstance(checkpoint_every, bool) or int(checkpoint_every) < 0:
        raise ValueError(f"checkpoint_every={checkpoint_every!r} is not an integer >= 0")
    workers = int(workers or os.cpu_count() or 1)
    run_dir = Path(run_dir) if run_dir is not None else None
    units = (_saved_units(run_dir, config) if resume else None) or units_for(config, workers)
    if run_dir is not None:
        write_json_atomic(run_dir / CHECKPOINT_DIR / "units.json", {"units": units})
        for stale in (run_dir / CHECKPOINT_DIR).glob(".*.tmp"):  # from a killed writer
            stale.unlink(missing_ok=True)
    workers = min(workers, len(units))
    jobs = [
        _Job(config, ids, _checkpoint_path(run_dir, i), int(checkpoint_every), resume, compiled)
        for i, ids in enumerate(units)
    ]
    # Compile or load the kernels before the clock starts (see `fused.warm_up`).
    jit = fused.warm_up(config.sim, config.algo, config.learner)
    bar = None
    if progress:
        from tqdm import tqdm

        total = config.trials * config.steps
        bar = tqdm(total=total, desc=f"{config.algo}/{config.sim}", unit="step", file=sys.stderr)
    start = time.perf_counter()
    if workers == 1:
        outs = _run_inline(jobs, bar, config)
    else:
        outs = _run_pool(jobs, workers, bar, config)
    if bar is not None:
        bar.close()
    stopped = [o["t"] for o in outs if o["interrupted"]]
    if stopped:
        raise Interrupted(min(stopped))
    rewards = np.full((config.trials, config.steps), np.nan)
    theta = np.zeros((config.trials, spec.NUM_JOINTS, spec.STATE_DIM))
    events: list[dict] = []
    for o in outs:
        rewards[o["trial_ids"]] = o["rewards"]
        theta[o["trial_ids"]] = o["theta"]
        events.extend(o["events"])
    events.sort(key=lambda e: (e["step"], e["trial"]))
    return TrainResult(
        config=config,
        rewards=rewards,
        theta=theta,
        learner_state={str(o["trial_ids"][0]): o["learner"] for o in outs},
        events=events,
        wall_time_s=time.perf_counter() - start,
        workers=workers,
        trial_steps_run=sum((o["t"] - o["t_start"]) * len(o["trial_ids"]) for o in outs),
        jit=jit,
    )


def _run_inline(jobs: list[_Job], bar, config: TrainConfig) -> list[dict]:
    stop = threading.Event()
    done_trials = 0

    def on_progress(i: int, t: int) -> None:
        if bar is not None and (t % 1024 == 0 or t == config.steps):
            bar.update(done_trials * config.steps + t * len(jobs[i].trial_ids) - bar.n)

    outs = []
    with _sigint_sets(stop):
        for i, job in enumerate(jobs):
            out = _run_unit(job, unit_index=i, stop=stop, on_progress=on_progress)
            outs.append(out)
            done_trials += len(job.trial_ids)
            if out["interrupted"]:
                break
    return outs


def _run_pool(jobs: list[_Job], workers: int, bar, config: TrainConfig) -> list[dict]:
    # spawn, not fork: a forked MuJoCo/GL state or a tqdm thread is a known source
    # of hangs, and start-up cost (~1 s) is small next to a training run.
    ctx = mp.get_context("spawn")
    progress = ctx.Array("q", len(jobs), lock=False)
    stop = ctx.Event()
    sizes = [len(j.trial_ids) for j in jobs]

    with _sigint_sets(stop):
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(progress, stop)
        ) as pool:
            futures = {pool.submit(_run_unit, job, i): i for i, job in enumerate(jobs)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                if bar is not None:
                    bar.update(sum(p * s for p, s in zip(progress, sizes, strict=True)) - bar.n)
            outs = [f.result() for f in futures]
    return outs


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


def versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("numpy", "numba", "mujoco", "dm-control", "dm-env"):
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
    """The TrainConfig saved in a run directory's config.json."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise ValueError(f"{path} does not exist; expected a run directory of scripts/train.py")
    try:
        with open(path) as f:
            return TrainConfig.from_dict(json.load(f)["config"])
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{path} is not a valid run config: {err}") from None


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

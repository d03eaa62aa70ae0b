"""Training learners that own their env loop (Stable-Baselines3): one whole trial per unit.

`rlsnac.training.trainer.train` hands a run here when its learner's registry entry has a
`trial_trainer` (`rlsnac.learners.sb3.train_trial`). Each trial is one unit, run inline
or in the trainer's worker processes (`rlsnac.training.backends`, `--workers` as for MuJoCo),
seeded from `rlsnac.core.seeding.trial_seeds` like every other learner; the result is the
same `TrainResult` (online rewards (trials, steps), events, the policy arrays for
policy.npz). There are no checkpoints: `resume` is refused (a UsageError). A stop
request (Ctrl-C) ends the trials at a step boundary; the run then cannot be resumed.

Layer: training.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

import numpy as np

from rlsnac.core.errors import UsageError
from rlsnac.core.seeding import trial_seeds
from rlsnac.training import backends
from rlsnac.training.run_dir import TrainResult


@dataclasses.dataclass
class TrialJob:
    config: object
    """The run's TrainConfig."""
    trial_ids: list[int]
    """One trial: [k]."""
    trainer: object
    """The registry's trial_trainer, resolved in the parent."""


def _run_trial(job: TrialJob, unit_index: int = 0, stop=None, on_progress=None) -> dict:
    (k,) = job.trial_ids
    stop = stop if stop is not None else backends.pool_stop()
    env_seed, learner_seed = trial_seeds(job.config.seed, job.config.trials)[k]
    report = backends.progress_reporter(unit_index, on_progress)

    out = job.trainer(job.config, env_seed, learner_seed, stop=stop, report=report)
    events = [{**ev, "trial": k} for ev in out["events"]]
    return {**out, "trial_ids": [k], "events": events}


def train(
    config, progress: bool, workers: int | None, resume: bool, trainer, backend: str = "local"
):
    """(TrainResult, None) or (None, step) when stopped on request at `step`.

    `backend` "ray" (inside `backends.ray_session`): each trial is a Ray task; the same
    rewards bit for bit (each trial is seeded alone and SB3 runs single-threaded)."""
    if resume:
        raise UsageError(
            f"--resume is not supported for --algo {config.algo}: it keeps no checkpoints "
            "(Stable-Baselines3 owns its loop); start the run again"
        )
    n_envs = int(getattr(config.learner, "n_envs", 1))
    if config.steps % n_envs:
        raise UsageError(
            f"--steps {config.steps} is not a multiple of --n-envs {n_envs} (steps counts a "
            "trial's env steps over all its envs)"
        )
    workers = min(int(workers or os.cpu_count() or 1), config.trials)
    jobs = [TrialJob(config, [k], trainer) for k in range(config.trials)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.trials * config.steps, desc=f"{config.algo}/{config.sim}",
                   unit="step", file=sys.stderr)  # fmt: skip
    start = time.perf_counter()
    outs = backends.run_units(_run_trial, jobs, workers, bar, config.steps, backend=backend)
    if bar is not None:
        bar.close()
    stopped = [o["t"] for o in outs if o["interrupted"]]
    if stopped:
        return None, min(stopped)
    rewards = np.full((config.trials, config.steps), np.nan)
    policy = {}
    events = []
    for o in outs:
        (k,) = o["trial_ids"]
        rewards[k] = o["rewards"]
        policy[f"sb3_zip_{k}"] = o["policy"]
        events.extend(o["events"])
    events.sort(key=lambda e: (e["step"], e["trial"]))
    result = TrainResult(
        config=config,
        rewards=rewards,
        theta=None,
        learner_state={},
        events=events,
        wall_time_s=time.perf_counter() - start,
        workers=workers,
        trial_steps_run=sum(int(o["t"]) for o in outs),
        resumed_from_step=[0] * config.trials,
        policy=policy,
    )
    return result, None

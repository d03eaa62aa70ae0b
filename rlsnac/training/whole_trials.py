"""Training learners that own their env loop (Stable-Baselines3): one whole trial per unit.

`rlsnac.training.trainer.train` hands a run here when its learner's registry entry has a
`trial_trainer` (`rlsnac.learners.sb3.train_trial`). Each trial is one unit, run inline
or in the trainer's worker processes (`rlsnac.training.backends`, `--workers` as for MuJoCo),
seeded from `rlsnac.core.seeding.trial_seeds` like every other learner; the result is the
same `TrainResult` (online rewards (trials, steps), events, the policy arrays for
policy.npz). Checkpoints (with a run directory): each trial's own, SB3's save/load plus
the RNGs and the simulator's state (`rlsnac.learners.sb3`, "Checkpoints and resume"),
bit-identical on resume. A stop request (Ctrl-C) ends each trial at its next rollout
start, after a checkpoint; `--resume` continues from there.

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
from rlsnac.training import backend_pool, backends, watch
from rlsnac.training.checkpoints import unit_dir
from rlsnac.training.run_dir import SB3_ZIP_KEY, TrainResult
from rlsnac.training.run_options import RunOptions
from rlsnac.training.tensorboard_logs import trial_log_dir


@dataclasses.dataclass
class TrialJob:
    config: object
    """The run's TrainConfig."""
    trial_ids: list[int]
    """One trial: [k]."""
    trainer: object
    """The registry's trial_trainer, resolved in the parent."""
    checkpoint: str | None = None
    """The trial's checkpoint folder, `<run>/checkpoints/unit-<k>/` (None: none)."""
    checkpoint_every: int = 0
    checkpoint_seconds: float = 0.0
    resume: bool = False
    tensorboard: str | None = None
    """The trial's TensorBoard folder, `<DIR>/trial-<k>/` (None: no live log)."""
    watch: object = None
    """The live view's `rlsnac.training.watch.WatchSpec`, on the watched trial's job only."""


def _run_trial(job: TrialJob, unit_index: int = 0, stop=None, on_progress=None) -> dict:
    (k,) = job.trial_ids
    stop = stop if stop is not None else backend_pool.pool_stop()
    env_seed, learner_seed = trial_seeds(job.config.seed, job.config.trials)[k]
    report = backend_pool.progress_reporter(unit_index, on_progress)
    feed = watch.feed_for(job.watch, [k])
    kw = {} if feed is None else {"on_step": _on_step(feed)}

    out = job.trainer(job.config, env_seed, learner_seed, stop=stop, report=report,
                      checkpoint=job.checkpoint, checkpoint_every=job.checkpoint_every,
                      checkpoint_seconds=job.checkpoint_seconds, resume=job.resume,
                      tensorboard=job.tensorboard, **kw)  # fmt: skip
    events = [{**ev, "trial": k} for ev in out["events"]]
    return {**out, "trial_ids": [k], "events": events}


def _on_step(feed):
    """The trial's per-step hook for the live view: `on_step(t, reward, sim)` after each
    step (`t` env steps done, `reward` and the pose those of env 0 of `sim`)."""
    from rlsnac.sims.live_view import pose_of

    return lambda t, reward, sim: feed.step(t, reward, lambda: pose_of(sim, 0))


def train(config, options: RunOptions, trainer):
    """(TrainResult, None) or (None, step) when stopped on request at `step`.

    `options.run_dir`: checkpoints go to `<run_dir>/checkpoints/unit-<k>/` (trial k), by the
    trainer's own save/load (`rlsnac.learners.sb3`, "Checkpoints and resume"); `resume`
    continues each trial from its newest one (a trial without one starts afresh).
    `backend` "ray" (inside `backend_ray.ray_session`): each trial is a Ray task; the same
    rewards bit for bit (each trial is seeded alone and SB3 runs single-threaded)."""
    run_dir, tensorboard = options.run_dir, options.tensorboard
    if options.resume and run_dir is None:
        raise UsageError("resume needs the run directory that holds the checkpoints")
    workers = min(int(options.workers or os.cpu_count() or 1), config.trials)
    jobs = [
        TrialJob(config, [k], trainer, unit_dir(run_dir, k), int(options.checkpoint_every),
                 float(options.checkpoint_seconds), bool(options.resume),
                 None if tensorboard is None else str(trial_log_dir(tensorboard, k)),
                 options.watch)
        for k in range(config.trials)
    ]  # fmt: skip
    bar = None
    if options.progress:
        from tqdm import tqdm

        bar = tqdm(total=config.trials * config.steps, desc=f"{config.algo}/{config.sim}",
                   unit="step", file=sys.stderr)  # fmt: skip
    start = time.perf_counter()
    outs = backends.run_units(
        _run_trial, jobs, workers=workers, steps=config.steps, backend=options.backend, bar=bar
    )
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
        policy[f"{SB3_ZIP_KEY}{k}"] = o["policy"]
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
        trial_steps_run=sum(int(o["t"]) - int(o.get("resumed_from", 0)) for o in outs),
        resumed_from_step=[int(o.get("resumed_from", 0)) for o in outs],
        policy=policy,
    )
    return result, None

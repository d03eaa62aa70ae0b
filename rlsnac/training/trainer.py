"""Training: T steps of N independent trials of a learner on a simulator.

    result = train(TrainConfig(sim="kinematic", algo="nac", trials=10, steps=20_000))
    write_run(result, "runs/nac")            # rlsnac.training.run_dir

Each step t, for all trials of a *unit* at once:

    a_t ~ pi_theta_t(. | s_t)
    r_t, s_{t+1} = sim.step(a_t)
    learner.update(s_t, a_t, r_t, s_{t+1})

Units. Trials are independent, and each trial's numbers do not depend on
which other trials share its arrays (tested), so the trainer may group them
freely: the kinematic simulator runs all trials as one vectorized unit in one
process; MuJoCo runs one unit per trial, spread over `workers` processes.
Results are bit-identical whatever the number of workers.

Checkpoints. Every `checkpoint_every` steps, or (when that is 0) every
`checkpoint_seconds` of wall time at a multiple of 64 steps, each unit atomically writes
everything needed to continue exactly (learner, simulator and RNG states, no pickle)
and the rewards since its last checkpoint to `<run>/checkpoints/unit-XXX/`
(`rlsnac.training.checkpoints`); `train(..., resume=True)` continues each unit from its newest
generation that reads back whole, so a run killed at any moment and resumed gives the
same rewards as an uninterrupted one. With a run directory a unit holds only the rewards
since its last checkpoint (at most `checkpoints.chunk_steps` steps; a full buffer forces a
checkpoint), and the result's rewards are `<run>/rewards.npy`, streamed together from the
chunks and memory-mapped: memory is bounded by a chunk, not by the run. A stop request
(SIGINT) is honoured at a step boundary: each unit checkpoints and returns. Where the
steps are cut into chunks never changes the rewards (tested), so wall-time and forced
checkpoints keep results bit-identical.

Faults. A pool worker that dies (SIGKILL, OOM) is noticed by `rlsnac.training.backend_pool`; its
unit (and any unit the broken pool took with it) restarts from its last checkpoint, at
most `max_restarts` times; `summary.json` lists the restarts. Past that, `WorkerFailed`.

Guards. A trial whose simulator fails (MuJoCo warning or PhysicsError) or
whose learner state turns non-finite or larger than `max_abs_state` stops at
that step: its rewards are NaN from then on, the event (trial, step, what,
message) goes into `summary.json`, and the other trials go on.

Where things are: this module is the loop; `rlsnac.training.run_options` how a run is
executed; `rlsnac.training.checkpoints` the checkpoint format; `rlsnac.training.run_dir`
the run directory's files; `rlsnac.training.run_stats` the statistics;
`rlsnac.training.backends` runs units inline, in worker processes or as Ray tasks (one
module each); `rlsnac.training.kinematic_loop` is the compiled kinematic loop.
Layer: training.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from rlsnac.core import robot
from rlsnac.core.atomic_files import write_json_atomic
from rlsnac.core.errors import UsageError
from rlsnac.core.seeding import BlockUniform, trial_seeds
from rlsnac.learners.base import Learner, policy_arrays
from rlsnac.learners.registry import learner_entry
from rlsnac.sims.live_view import pose_of
from rlsnac.sims.registry import make_batch, simulator_entry
from rlsnac.training import backend_pool, backend_ray, backends, kinematic_loop, watch
from rlsnac.training.checkpoints import (
    CHECKPOINT_DIR,
    CKPT_VERSION,
    assemble_rewards,
    chunk_steps,
    generation_step,
    load_checkpoint,
    refuse_pickles,
    save_checkpoint,
    select_checkpoint,
    unit_dir,
)
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import TrainResult
from rlsnac.training.run_options import RunOptions
from rlsnac.training.watch import WatchSpec

#: How often (steps) a unit looks at the stop flag and reports progress.
_POLL = 64


class Interrupted(Exception):
    """Training stopped on request (SIGINT) after writing checkpoints."""

    def __init__(self, step: int):
        super().__init__(f"interrupted at step {step}")
        self.step = step


def make_learner(config: TrainConfig, num_trials: int | None = None) -> Learner:
    """The learner of `config.algo` (from the registry) for `num_trials` trials."""
    n = config.trials if num_trials is None else num_trials
    return learner_entry(config.algo).learner(config.learner, n)


def units_for(config: TrainConfig, workers: int) -> list[list[int]]:
    """How trials are grouped into units that step in lock-step.

    A simulator run by the compiled loop: one vectorized unit. Otherwise (MuJoCo):
    `workers` balanced groups of consecutive trials, so that each process batches its
    learners (one RLS-NAC update for 5 trials costs about what one for 1 trial costs).
    Results do not depend on the grouping; a resumed run keeps the grouping it started
    with.
    """
    if (
        simulator_entry(config.sim).compiled_loop
        and learner_entry(config.algo).trial_trainer is None
    ):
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
class Job:
    """What one unit needs to run (picklable: it goes to a worker process or a Ray task)."""

    config: TrainConfig
    trial_ids: list[int]
    checkpoint: str | None
    """The unit's checkpoint folder (None: no checkpoints)."""
    checkpoint_every: int
    restore_from: str | None
    """The generation to continue from (chosen by the parent), or None: from step 0."""
    compiled: bool = True
    checkpoint_seconds: float = 0.0
    """With checkpoint_every = 0: wall time between checkpoints (0 = only at the end)."""
    chunk: int = 0
    """With a checkpoint folder: the most steps of rewards the unit holds in memory (a full
    buffer forces a checkpoint; 0 = all steps). Where the checkpoints fall never changes
    the rewards."""
    watch: WatchSpec | None = None
    """The live view's spec (`rlsnac.training.watch`): the unit holding its trial feeds it."""


class _Unit:
    """One unit's simulator, learner, random streams and results, stepped from t0.

    `rewards` (n, width) holds the rewards of steps offset <= t < offset + width: all steps
    without a checkpoint folder, else those since the last checkpoint (`offset` = the end
    of its last reward chunk on disk; width = `job.chunk`).
    """

    def __init__(self, job: Job):
        config, ids = job.config, job.trial_ids
        self.job, self.config, self.ids = job, config, list(ids)
        seeds = trial_seeds(config.seed, config.trials)
        self.sim = make_batch(config.sim, [seeds[k][0] for k in ids], noise=config.noise)
        n = len(ids)
        self.learner = make_learner(config, n)
        self.uniforms = BlockUniform([seeds[k][1] for k in ids], (robot.NUM_JOINTS,))
        width = config.steps
        if job.checkpoint and job.chunk:
            width = min(width, int(job.chunk))
        self.rewards = np.full((n, width), np.nan)
        self.offset = 0
        self.active = np.ones(n, dtype=bool)
        self.events: list[dict] = []
        self.t0 = 0
        self.chunks: list = []
        self.compiled = (
            job.compiled
            and simulator_entry(config.sim).compiled_loop
            and kinematic_loop.supports(self.learner)
        )
        self.feed = watch.feed_for(job.watch, self.ids)

    def _pose(self):
        return pose_of(self.sim, self.feed.index)

    def state_at(self, t: int) -> dict:
        return {
            "version": CKPT_VERSION,
            "config": self.config.to_dict(),
            "trial_ids": self.ids,
            "t": t,
            "active": self.active.copy(),
            "events": list(self.events),
            "learner": self.learner.get_state(),
            "sim": self.sim.get_state(),
            "uniforms": self.uniforms.get_state(),
        }

    def restore(self, path: str) -> None:
        # Its chunks' CRCs were checked by `select_checkpoint`, and are again when
        # rewards.npy is assembled: not read here (the rewards stay on disk).
        ck = load_checkpoint(path, verify=False)
        if ck["config"] != self.config.to_dict() or ck["trial_ids"] != self.ids:
            raise ValueError(f"checkpoint {path} belongs to another experiment or trial grouping")
        self.t0 = int(ck["t"])
        self.chunks = [list(c) for c in ck["chunks"]]
        if not self.job.checkpoint:  # (never from `train`: a restore has a folder)
            raise ValueError(f"restoring {path} needs the unit's checkpoint folder")
        self.offset = self.t0
        self.active[:] = ck["active"]
        self.events = list(ck["events"])
        self.learner.set_state(ck["learner"])
        self.sim.set_state(ck["sim"])
        self.uniforms.set_state(ck["uniforms"])

    def stop_trials(self, broken: dict[int, int]) -> None:
        for k, step in broken.items():
            trial = self.ids[k]
            self.events.append(
                {
                    "trial": trial,
                    "step": step,
                    "what": "learner",
                    "message": (
                        f"learner state of trial {trial} became non-finite or exceeded "
                        f"{self.config.max_abs_state:g} in magnitude at step {step}; "
                        "trial stopped"
                    ),
                }
            )

    def advance(self, t_a: int, t_b: int) -> None:
        """Steps t_a <= t < t_b (within the buffer); rewards, events and `active` are
        updated."""
        limit = self.config.max_abs_state
        off = self.offset
        if not off <= t_a <= t_b <= off + self.rewards.shape[1]:
            raise ValueError(f"steps {t_a}..{t_b} are outside the buffer from step {off}")
        if self.compiled:
            broken = kinematic_loop.advance(
                self.learner, self.sim.crawler, self.uniforms, t_a, t_b, limit, self.active,
                self.rewards[:, t_a - off : t_b - off],
            )  # fmt: skip
            self.stop_trials(broken)
            if self.feed is not None:  # reads the state only: the rewards do not change
                self.feed.chunk(t_b, self.rewards[self.feed.index, t_a - off : t_b - off],
                                self._pose)  # fmt: skip
            return
        sim, learner, active = self.sim, self.learner, self.active
        s_t = robot.features(sim.observe())
        for t in range(t_a, t_b):
            a_t = learner.act(s_t, self.uniforms.next())
            r_t = sim.step(a_t, t)
            s_tp1 = robot.features(sim.observe())
            self.events.extend({**ev, "trial": self.ids[ev["trial"]]} for ev in sim.events)
            sim.events.clear()
            active &= sim.alive
            learner.update(s_t, a_t, np.where(active, r_t, 0.0), s_tp1, active=active)
            broken = active & ~learner.healthy(limit)
            self.stop_trials({int(k): t for k in np.flatnonzero(broken)})
            self.rewards[:, t - off] = np.where(active, r_t, np.nan)
            active &= ~broken
            sim.alive &= active
            s_t = s_tp1
            if self.feed is not None:
                self.feed.step(t + 1, self.rewards[self.feed.index, t - off], self._pose)


def run_unit(job: Job, unit_index: int = 0, stop=None, on_progress=None) -> dict:
    """Runs (or continues) one unit to the end, or until `stop` is set.

    Progress (steps done) goes to `on_progress(unit_index, t)` when given, else
    (inside a pool worker) to the pool's shared counters.
    """
    unit = _Unit(job)
    stop = stop if stop is not None else backend_pool.pool_stop()
    if job.restore_from is not None:
        unit.restore(job.restore_from)
    unit.sim.alive &= unit.active
    report = backend_pool.progress_reporter(unit_index, on_progress)

    # Steps run in chunks that end at every multiple of _POLL and of checkpoint_every,
    # so the stop flag and the checkpoints are seen at the same steps on either path, and
    # where the rewards buffer fills (a checkpoint then empties it).
    every = job.checkpoint_every if job.checkpoint else 0
    seconds = job.checkpoint_seconds if job.checkpoint and not every else 0.0
    interrupted = False
    t, t0, steps = unit.t0, unit.t0, job.config.steps
    width = unit.rewards.shape[1]
    last_save = time.monotonic()

    def save(t: int) -> None:
        """A generation at step t; the buffer's steps go to disk and it starts again."""
        nonlocal last_save
        new = unit.rewards[:, : t - unit.offset]
        save_checkpoint(job.checkpoint, unit.state_at(t), new, unit.chunks)
        unit.offset = t
        last_save = time.monotonic()

    while t < steps:
        if t % _POLL == 0:
            report(t)
            if stop is not None and stop.is_set() and t > t0:
                interrupted = True
                break
            if seconds and t > t0 and time.monotonic() - last_save >= seconds:
                save(t)
        if every and t > t0 and t % every == 0:
            save(t)
        if t - unit.offset == width:  # the buffer is full: its rewards go to disk
            save(t)
        t_next = min(steps, (t // _POLL + 1) * _POLL, unit.offset + width)
        if every:
            t_next = min(t_next, (t // every + 1) * every)
        if unit.feed is not None and unit.feed.delay:  # a slowed view: one step a call
            t_next = t + 1
        unit.advance(t, t_next)
        t = t_next
    report(t)
    out = {
        "trial_ids": unit.ids,
        "t": t,
        "t_start": t0,
        "interrupted": interrupted,
        "policy": policy_arrays(unit.learner),
        "learner": unit.learner.get_state(),
        "events": unit.events,
    }
    if job.checkpoint:  # the rewards are on disk: the chunks say where (no array sent back)
        save(t)
        out["chunks"] = [list(c) for c in unit.chunks]
    else:
        out["rewards"] = unit.rewards
    return out


def _refuse_checkpoint_args(algo, max_restarts, compiled) -> None:
    """A learner that owns its env loop checkpoints its own way (`whole_trials`) but is not
    restarted after a worker failure, and has no row kernels: those settings would be
    ignored, so they are refused (one line each)."""
    if max_restarts:
        raise UsageError(
            f"max_restarts does not apply to --algo {algo}: a failed trial is not restarted "
            "(resume the run from its checkpoints instead); pass 0"
        )
    if not compiled:
        raise UsageError(f"compiled=False does not apply to --algo {algo}: it has no row kernels")


def _warn(line: str) -> None:
    print(line, file=sys.stderr)


def train(config: TrainConfig, options: RunOptions | None = None, **fields) -> TrainResult:
    """Runs the experiment `config` and returns its rewards and final state.

    `options` (`rlsnac.training.run_options.RunOptions`) say how: processes, backend,
    checkpoints, logs, live view; `fields` are RunOptions fields given by name instead
    (`train(config, workers=1)`), applied over `options`. The rewards never depend on them.

    Raises:
      Interrupted: on SIGINT, after every unit wrote a checkpoint (needs `run_dir`
        to be resumable).
      CheckpointError: `resume` and a unit's checkpoints are all unusable (or pickles).
      WorkerFailed: a worker died after `max_restarts` restarts (checkpoints are kept).
    """
    options = options if options is not None else RunOptions()
    if fields:
        options = dataclasses.replace(options, **fields)
    trainer = learner_entry(config.algo).trial_trainer
    options = options.resolved(restartable=trainer is None)
    watch = options.watch
    if watch is not None and (options.backend != "local" or not 0 <= watch.trial < config.trials):
        raise ValueError(f"watch.trial={watch.trial} must be in 0..{config.trials - 1}, "
                         f"with backend 'local' (got {options.backend!r})")  # fmt: skip
    if options.tensorboard is not None:
        from rlsnac.training.tensorboard_logs import check_log_dir

        check_log_dir(options.tensorboard)
    if trainer is not None:
        _refuse_checkpoint_args(config.algo, options.max_restarts, options.compiled)
    ray = options.backend == "ray"
    with backend_ray.ray_session(options.address) if ray else contextlib.nullcontext():
        if ray and options.workers is None:
            options = dataclasses.replace(options, workers=backend_ray.ray_cpus())
        if trainer is not None:  # owns its env loop (Stable-Baselines3): one trial per unit
            from rlsnac.training import whole_trials

            result, stopped_at = whole_trials.train(config, options, trainer)
            if result is None:
                raise Interrupted(stopped_at)
        else:
            result = _train(config, options)
    if options.tensorboard is not None:
        from rlsnac.training.tensorboard_logs import write_scalars

        write_scalars(result.rewards, options.tensorboard, window=config.window)
    result.options = options
    return result


def _train(config: TrainConfig, options: RunOptions) -> TrainResult:
    """`train` of a lock-step learner, its `options` resolved (inside a Ray session for
    backend "ray")."""
    workers = int(options.workers or os.cpu_count() or 1)
    run_dir = Path(options.run_dir) if options.run_dir is not None else None
    resume, backend = options.resume, options.backend
    if resume and run_dir is not None:
        refuse_pickles(run_dir)
    units = (_saved_units(run_dir, config) if resume else None) or units_for(config, workers)
    if run_dir is not None:
        write_json_atomic(run_dir / CHECKPOINT_DIR / "units.json", {"units": units})
        for stale in (run_dir / CHECKPOINT_DIR).glob("**/.*.tmp"):  # from a killed writer
            stale.unlink(missing_ok=True)
    workers = min(workers, len(units))
    jobs = []
    for i, ids in enumerate(units):
        folder = unit_dir(run_dir, i)
        jobs.append(
            Job(config, ids, folder, int(options.checkpoint_every),
                select_checkpoint(folder, _warn) if resume else None, options.compiled,
                float(options.checkpoint_seconds), chunk_steps(len(ids)) if folder else 0,
                watch=options.watch)
        )  # fmt: skip

    def retry(i: int, job: Job, dead: str) -> Job:
        """A unit whose worker died continues from its newest usable generation; one line
        says what died and from which step the unit goes on."""
        job = dataclasses.replace(job, restore_from=select_checkpoint(job.checkpoint, _warn))
        _warn(f"restart: {dead}; unit {i} continues from step {_start_step(job):,}")
        return job

    if backend == "local" and workers > 1:
        backend_pool.prestart_pool()  # its imports overlap the warm-up below
    # Compile or load the kernels before the clock starts (see `kinematic_loop.warm_up`).
    jit = kinematic_loop.warm_up(
        lambda n: make_learner(config, n), kinematic=simulator_entry(config.sim).compiled_loop
    )
    bar = None
    if options.progress:
        from tqdm import tqdm

        total = config.trials * config.steps
        bar = tqdm(total=total, desc=f"{config.algo}/{config.sim}", unit="step", file=sys.stderr)
    start = time.perf_counter()
    restarts: list[dict] = []
    t_start = [_start_step(j) for j in jobs]
    try:
        outs = backends.run_units(
            run_unit, jobs, workers=workers, steps=config.steps, backend=backend,
            bar=bar, retry=retry, max_restarts=int(options.max_restarts), restarts=restarts,
        )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    for i, o in enumerate(outs):  # a Ray unit stopped before it began: still at its start
        if o["t"] is None:
            o["t"] = t_start[i]
    restarted = {i for r in restarts for i in r["units"]}
    for i in restarted:  # a restarted unit: where this call began, not where it restarted
        outs[i]["t_start"] = t_start[i]
    stopped = [o["t"] for o in outs if o["interrupted"]]
    if stopped:
        raise Interrupted(min(stopped))
    wall = time.perf_counter() - start
    if run_dir is not None:  # streamed from the chunks on disk, then memory-mapped
        rewards = assemble_rewards(
            run_dir / "rewards.npy", config.trials, config.steps,
            [(j.checkpoint, o["trial_ids"], o["chunks"]) for j, o in zip(jobs, outs, strict=True)],
        )  # fmt: skip
    else:
        rewards = np.full((config.trials, config.steps), np.nan)
        for o in outs:
            rewards[o["trial_ids"]] = o["rewards"]
    result = _collect(config, outs, rewards, wall, workers, jit)
    result.worker_restarts = restarts
    return result


def _start_step(job: Job) -> int:
    if job.restore_from is None:
        return 0
    return generation_step(job.restore_from)


def _collect(config: TrainConfig, outs: list[dict], rewards: np.ndarray, wall: float,
             workers: int, jit) -> TrainResult:  # fmt: skip
    policy: dict[str, np.ndarray] = {}
    events: list[dict] = []
    resumed_from = [0] * config.trials
    for o in outs:
        for k in o["trial_ids"]:
            resumed_from[k] = int(o["t_start"])
        for name, value in o["policy"].items():
            if name not in policy:
                policy[name] = np.zeros((config.trials, *value.shape[1:]), value.dtype)
            policy[name][o["trial_ids"]] = value
        events.extend(o["events"])
    events.sort(key=lambda e: (e["step"], e["trial"]))
    return TrainResult(
        config=config,
        rewards=rewards,
        theta=policy.get("theta"),
        learner_state={str(o["trial_ids"][0]): o["learner"] for o in outs},
        events=events,
        wall_time_s=wall,
        workers=workers,
        trial_steps_run=sum((o["t"] - o["t_start"]) * len(o["trial_ids"]) for o in outs),
        jit=jit,
        resumed_from_step=resumed_from,
        policy=policy,
    )

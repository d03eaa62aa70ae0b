"""MuJoCo evaluations run in a process pool or on Ray: one `MujocoJob` per episode.

The MuJoCo env (`rlsnac.sims.mujoco_crawler`) advances the joint targets inside `env.step`, so
everything here steps envs, one per worker of a process pool.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from rlsnac.core import robot
from rlsnac.core.seeding import BlockUniform, trial_seeds
from rlsnac.experiments.limit.common import ACTIONS, action_index
from rlsnac.learners import logistic_policy
from tools.limit.grid import interp_grid
from tools.limit.progress import Progress

__all__ = ["Gait", "MujocoJob", "run_mujoco_job", "run_mujoco_jobs"]

#: An open-loop gait: (prefix, cycle), as action indices; the prefix is run once from the
#: home pose, then the cycle repeats.
Gait = tuple[tuple[int, ...], tuple[int, ...]]

_KINDS = ("cycle", "grid", "logistic", "threshold")


@dataclasses.dataclass(frozen=True)
class MujocoJob:
    """One evaluation in MuJoCo, run by a pool worker.

    kind: "cycle" (open loop: `prefix` once, then `actions` repeated), "grid" (the
    greedy policy of a `GridSolution`, given as g1, g2, q), "logistic" (theta,
    stochastic, policy uniforms from the job's seed) or "threshold" (theta's
    deterministic limit: a_i = +1 iff theta_i^T s > 0). The job returns the mean
    reward of steps warmup .. warmup + steps - 1 and, with `record`, every action
    taken (as indices into `ACTIONS`) and every step's reward.
    """

    kind: str
    seed: int
    noise: bool
    warmup: int
    steps: int
    actions: tuple[int, ...] = ()
    prefix: tuple[int, ...] = ()
    theta: tuple[float, ...] = ()
    grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    record: bool = False


_WORKER_ENVS: dict = {}


def _worker_env(noise: bool):
    if noise not in _WORKER_ENVS:
        import warnings

        warnings.filterwarnings("ignore", message=".*DISPLAY.*")
        from rlsnac.sims import mujoco_crawler

        _WORKER_ENVS[noise] = mujoco_crawler.load(0, noise=noise)
    return _WORKER_ENVS[noise]


def _angles_from_obs(x: np.ndarray) -> np.ndarray:
    return robot.JOINT_LOWER_DEG + 0.5 * (np.asarray(x) + 1.0) * (
        robot.JOINT_UPPER_DEG - robot.JOINT_LOWER_DEG
    )


def _job_action(
    job: MujocoJob, t: int, obs: np.ndarray, theta: np.ndarray, uniforms: BlockUniform
) -> np.ndarray:
    """The joint action of `job` at step t, given the observed joint angles."""
    if job.kind == "cycle":
        if t < len(job.prefix):
            return ACTIONS[job.prefix[t]]
        return ACTIONS[job.actions[(t - len(job.prefix)) % len(job.actions)]]
    if job.kind == "grid":
        assert job.grid is not None
        g1, g2, q = job.grid
        qa = interp_grid(g1, g2, q, _angles_from_obs(obs)[None, :])
        return ACTIONS[int(np.argmax(qa[0]))]
    s = robot.features(obs[None, :])
    if job.kind == "logistic":
        return logistic_policy.sample(theta, s, uniforms.next())[0]
    return np.where((theta * s[:, None, :]).sum(axis=-1)[0] > 0, 1.0, -1.0)


def run_mujoco_job(job: MujocoJob) -> dict:
    """Runs one `MujocoJob`; {"mean", "error" (None or the failure message), "actions",
    "rewards"} (the last two empty unless `job.record`)."""
    if job.kind not in _KINDS:
        raise ValueError(f"job kind {job.kind!r} is not cycle, grid, logistic or threshold")
    env = _worker_env(job.noise)
    env_ss, pol_ss = trial_seeds(job.seed, 1)[0]
    obs = env.reset(seed=env_ss).observation["joint_angles"]
    total = 0.0
    uniforms = BlockUniform([pol_ss], (robot.NUM_JOINTS,))
    theta = np.asarray(job.theta, dtype=np.float64).reshape(1, robot.NUM_JOINTS, -1)
    taken: list[int] = []
    rewards: list[float] = []
    try:
        for t in range(job.warmup + job.steps):
            a = _job_action(job, t, obs, theta, uniforms)
            if job.record:
                taken.append(action_index(a))
            ts = env.step(a)
            obs = ts.observation["joint_angles"]
            if job.record:
                rewards.append(float(ts.reward))
            if t >= job.warmup:
                total += float(ts.reward)
    except RuntimeError as err:  # mujoco_crawler.PhysicsFailure is a RuntimeError
        error = str(err).splitlines()[0]
        return {"mean": float("nan"), "error": error, "actions": taken, "rewards": rewards}
    return {"mean": total / job.steps, "error": None, "actions": taken, "rewards": rewards}


def run_mujoco_jobs(
    jobs: Sequence[MujocoJob],
    workers: int = 2,
    chunksize: int = 8,
    progress: Progress | None = None,
    desc: str = "MuJoCo episodes",
    backend: str = "local",
) -> list[dict]:
    """`run_mujoco_job` over a process pool (in order), or with `backend="ray"` (inside
    `backend_ray.ray_session`) as Ray tasks of `chunksize` jobs; `progress` tracks the
    jobs done. A job's result depends on the job alone, so never on the backend."""
    track = Progress.of(progress).track
    if backend == "ray":
        from rlsnac.training.backend_ray import ray_imap

        return list(track(ray_imap(run_mujoco_job, list(jobs), chunksize), len(jobs), desc))
    if backend != "local":
        raise ValueError(f"backend={backend!r}; expected 'local' or 'ray'")
    if workers <= 1 or len(jobs) <= 1:
        return [run_mujoco_job(j) for j in track(jobs, len(jobs), desc)]
    from rlsnac.training.backend_pool import pool_context

    # fork, unless this process has other threads (or Ray's): then the fork server
    with pool_context().Pool(workers) as pool:
        results = pool.imap(run_mujoco_job, jobs, chunksize=chunksize)
        return list(track(results, len(jobs), desc))

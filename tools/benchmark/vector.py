"""The Gymnasium vector env's speed against bare `mj_step` loops (a row of the table in
`tools.benchmark.table`)."""

from __future__ import annotations

import time

import numpy as np


def mujoco_vector_vs_raw(num_envs: int, steps: int, seed: int = 0) -> tuple[float, float]:
    """(vector env, raw) env-steps/s of N MuJoCo crawlers, measured in alternation.

    Each vector step (`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`,
    N crawlers per call, info and all) is followed by the bare `mj_step` calls of one
    control step for each of the same N physics (same phases and substeps; the ctrl
    schedules of the same actions prepared untimed), as `mujoco_env_vs_raw` does for one.
    """
    import gymnasium
    import mujoco  # the id is registered: this module's package imported rlsnac

    envs = gymnasium.make_vec("rlsnac/Crawler-v0", num_envs=num_envs, sim="mujoco",
                              vectorization_mode="vector_entry_point")  # fmt: skip
    envs.reset(seed=seed)
    dm_envs = envs.unwrapped.batch.envs
    raw = [(env.task, env.physics, env.physics.model.ptr, env.physics.data.ptr) for env in dm_envs]
    counts = dm_envs[0].task.phase_steps
    acts = np.random.default_rng(seed).integers(0, 4, size=(steps, num_envs))
    from rlsnac.sims.gym_env import DISCRETE_DIRECTIONS

    clock = time.perf_counter_ns
    t_vec = t_raw = 0
    for a in acts:
        t0 = clock()
        envs.step(a)
        t_vec += clock() - t0
        schedules = []
        for (task, physics, _, _), k in zip(raw, a, strict=True):
            task.before_step(DISCRETE_DIRECTIONS[k], physics)  # untimed
            schedules.append(task.phase_ctrls.copy())
        t0 = clock()
        for (_, _, m, d), ctrls in zip(raw, schedules, strict=True):
            for ctrl, n in zip(ctrls, counts, strict=True):
                d.ctrl[:] = ctrl
                mujoco.mj_step(m, d, n)
        t_raw += clock() - t0
    envs.close()
    return steps * num_envs / t_vec * 1e9, steps * num_envs / t_raw * 1e9

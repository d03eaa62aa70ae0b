"""The kinematic trainer's inner loop, compiled: many steps of one unit in one call.

Why: with numpy on (N, .) arrays one lock-step of the kinematic simulator and a
learner is some 70 small numpy calls, and their fixed cost, not the arithmetic, was
almost all of a run's time (profiled with cProfile; docs/history.md has the
numbers). Here, for each trial of the unit and each step t0 <= t < t1:

    s_t   = [x(angles), 1]                          (robot.normalize_angles)
    a_t   ~ pi_theta(. | s_t)                       (the learner's `act_kernel`, uniforms u_pol;
                                                     the paper's `logistic_policy.act_row` inlined)
    eps_t = 4 deg (2 u_env - 1)  (0 without noise)  (KinematicCrawler.draw_eps)
    angles, r_t = move_row, displacement_row        (the kinematic motor and contact)
    learner row update                              (the learner's `step_kernel`)
    stop the trial if its `healthy_kernel` says no (non-finite or beyond `limit`)

These are the very row kernels the step-by-step trainer calls through the
learner classes and `KinematicCrawler.step`, with the same arithmetic in the
same order, so both paths give identical rewards bit for bit (tested). Trials
are independent, so looping trial-outer and step-inner changes nothing.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np
from numba import njit

from rlsnac.core import robot
from rlsnac.core.seeding import BlockUniform
from rlsnac.learners.base import Learner, RowKernel, RowLearner, logistic_act
from rlsnac.learners.logistic_policy import act_row
from rlsnac.sims.kinematic import Geometry, KinematicCrawler, displacement_row, move_row

_normalized = njit(robot.normalized_angle, cache=True, error_model="numpy")


@njit(cache=True, error_model="numpy")
def _features(g: Geometry, angles: np.ndarray, s: np.ndarray) -> None:
    """s = [x1, x2, 1] (`robot.features(robot.normalize_angles(angles))`)."""
    s[0] = _normalized(angles[0], g.lo1, g.hi1 - g.lo1)
    s[1] = _normalized(angles[1], g.lo2, g.hi2 - g.lo2)
    s[2] = 1.0


@njit(cache=True, error_model="numpy")
def _move(g: Geometry, noise: bool, angles, u_env, a_t):
    """One kinematic step of one trial with actions a_t, in place on angles (2,); returns
    the reward r_t."""
    e1 = g.noise_deg * (2.0 * u_env[0] - 1.0) if noise else 0.0
    e2 = g.noise_deg * (2.0 * u_env[1] - 1.0) if noise else 0.0
    n1, n2 = move_row(g, angles[0], angles[1], a_t[0], a_t[1], e1, e2)
    r_t = displacement_row(g, angles[0], angles[1], n1, n2)
    angles[0], angles[1] = n1, n2
    return r_t


@njit(cache=True, error_model="numpy")
def _chunk(g, noise, t0, angles, body_x, u_env, u_pol, paper, act, step, healthy, state, cfg,
           limit, active, rewards, broken_at):  # fmt: skip
    """Steps t0 + j, 0 <= j < m, of every active trial; `act` / `step` / `healthy` are the
    learner's row kernels (first-class functions, so this one loop serves every learner).
    `paper`: the learner's `act` is `rlsnac.learners.base.logistic_act`, which is inlined here as
    `logistic_policy.act_row` on the row's theta (2, 3) (the same arithmetic, faster)."""
    s_t, s_tp1, a_t, prob_t = np.empty(3), np.empty(3), np.empty(2), np.empty(2)
    for k in range(angles.shape[0]):
        if not active[k]:
            continue
        row = state[k]
        _features(g, angles[k], s_t)
        for j in range(u_env.shape[1]):
            if paper:
                act_row(row[:6].reshape((2, 3)), s_t, u_pol[k, j], a_t, prob_t)
            else:
                act(row, cfg, s_t, u_pol[k, j], a_t, prob_t)
            r_t = _move(g, noise, angles[k], u_env[k, j], a_t)
            body_x[k] += r_t
            rewards[k, j] = r_t
            _features(g, angles[k], s_tp1)
            step(row, cfg, s_t, a_t, prob_t, r_t, s_tp1, t0 + j == 0)
            if not healthy(row, cfg, limit):
                active[k] = False
                broken_at[k] = t0 + j
                break
            for i in range(s_t.shape[0]):  # not s_t[:] = s_tp1 (`nac.nac_row` says why)
                s_t[i] = s_tp1[i]


def supports(learner: object) -> bool:
    """Whether `advance` can run this learner (it is a `RowLearner` with row kernels)."""
    return isinstance(learner, RowLearner)


def advance(
    learner: RowLearner,
    sim: KinematicCrawler,
    uniforms: BlockUniform,
    t0: int,
    t1: int,
    limit: float,
    active: np.ndarray,
    rewards: np.ndarray,
) -> dict[int, int]:
    """Runs steps t0 <= t < t1 of one kinematic unit in place.

    `rewards` (N, t1 - t0) receives the rewards (NaN for trials not active);
    `active` (N,) bool is cleared for trials whose learner state broke. Returns
    {trial index: step} for those trials. The simulator's and the policy's
    uniform streams advance by t1 - t0 draws for every trial, as step by step.
    """
    m = t1 - t0
    if m <= 0:
        return {}
    if not supports(learner):
        raise ValueError(f"no compiled loop for learner {type(learner).__name__}")
    if rewards.shape != (sim.num_trials, m) or active.shape != (sim.num_trials,):
        raise ValueError(f"rewards {rewards.shape} / active {active.shape} do not fit the unit")
    if learner.t != t0:
        raise ValueError(f"learner is at step {learner.t}, not {t0}")
    u_env = sim.take_uniforms(m)  # fresh C-contiguous arrays
    u_pol = uniforms.take(m)
    rewards[:] = np.nan
    broken_at = np.full(sim.num_trials, -1, dtype=np.int64)
    angles = np.ascontiguousarray(sim.angles_deg, dtype=np.float64)
    body_x = np.ascontiguousarray(sim.body_x_cm, dtype=np.float64)
    _chunk(
        sim.geometry, sim.noise, t0, angles, body_x, u_env, u_pol,
        learner.act_kernel is logistic_act, *learner.compiled_kernels(), learner.state,
        learner.cfg, float(limit),
        active, rewards, broken_at,
    )  # fmt: skip
    sim.angles_deg, sim.body_x_cm = angles, body_x
    learner.stepped(t1)
    return {int(k): int(broken_at[k]) for k in np.flatnonzero(broken_at >= 0)}


def _dispatchers() -> list:
    """Every compiled kernel of the package's loaded modules (for the cache statistics).

    Read from `sys.modules`, so the learners in `LEARNERS` (imported by the registry) and
    any module added later are counted without a list to keep; the scan is redone only
    when another module of the package has been imported since.
    """
    import rlsnac.learners.registry  # noqa: F401 - imports every registered learner

    modules = tuple(
        mod for name, mod in list(sys.modules.items())
        if (name == "rlsnac" or name.startswith("rlsnac.")) and mod is not None
    )  # fmt: skip
    if _SCANNED.get("modules") != modules:
        from numba.core.registry import CPUDispatcher

        found = {id(obj): obj for mod in modules for obj in vars(mod).values()
                 if isinstance(obj, CPUDispatcher)}  # fmt: skip
        # (a kernel imported by name into other modules is counted once)
        _SCANNED.update(modules=modules, found=list(found.values()))
    return _SCANNED["found"]


#: The modules `_dispatchers` last scanned, and what it found in them.
_SCANNED: dict[str, tuple | list] = {}


def warm_up(make_learner: Callable[[int], Learner], kinematic: bool) -> dict:
    """Compiles, or loads from numba's on-disk cache, every kernel a run calls (the
    learner's row kernels included), with the argument types the run will use; returns
    {"seconds", "compiled"}.

    `make_learner(n)` builds the run's learner for n trials; `kinematic` says whether
    the run goes through the compiled kinematic loop (`advance`) or step by step.
    The trainer calls this before it starts its clock, so a run's speed does not include
    the one-time compile of a new machine (or the cache load of each process),
    and MuJoCo workers, spawned afterwards, find the kernels in the cache instead of
    compiling them twice at once. "compiled" counts the kernels that missed the cache.
    """
    t0 = time.perf_counter()
    # Two trials, and the rewards as a column slice of a (trials, steps) array, as in a
    # run: numba compiles by layout, and a one-row slice would be C-contiguous.
    n = 2
    seeds = [np.random.SeedSequence(0, spawn_key=(k,)) for k in range(n)]
    learner = make_learner(n)
    misses = _misses(learner)
    uniforms = BlockUniform(seeds, (2,))
    if kinematic and supports(learner):
        rewards = np.full((n, 4), np.nan)
        advance(learner, KinematicCrawler(seeds), uniforms, 0, 1, 1e100, np.ones(n, bool),
                rewards[:, 0:1])  # fmt: skip
    else:
        s = np.tile([0.0, 0.0, 1.0], (n, 1))
        a = learner.act(s, uniforms.next())
        learner.update(s, a, np.where(np.ones(n, bool), np.zeros(n), 0.0), s,
                       active=np.ones(n, bool))  # fmt: skip
        learner.healthy(1e100)
    return {"seconds": time.perf_counter() - t0, "compiled": _misses(learner) - misses}


def _misses(learner: Learner) -> int:
    """Kernels compiled in this process so far (numba cache misses): the package's njit
    kernels, and the learner's row kernels (compiled when first used)."""
    kernels = {id(k): k for k in (getattr(learner, f"{name}_kernel", None)
                                  for name in ("act", "step", "healthy"))
               if isinstance(k, RowKernel)}  # fmt: skip
    return sum(len(d.stats.cache_misses) for d in _dispatchers()) + sum(
        k.compiled_here for k in kernels.values()
    )

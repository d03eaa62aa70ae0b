"""The best logistic policy: the cross-entropy method over the paper's policy class.

``limit_logistic``: the best velocity of the paper's policy class,
pi(a_i = +1 | s) = sigmoid(theta_i^T [x1, x2, 1]), theta in [-100, 100]^6, by
the cross-entropy method: each candidate is run as the stochastic policy (with
motor noise) in the vectorized `KinematicCrawler`, with common random numbers
(every candidate sees the same env and policy streams). The objective is very
multimodal, so many independent CEM runs with a cheap evaluation come first,
then one run polishes the best with a longer evaluation; each generation also
tries its mean scaled out to the box (the near-deterministic policies, which
do best, lie on its boundary). The best theta is re-run with fresh seeds
(mean +- s.e. over trials).

`cem` is the search itself, for any scoring function (the MuJoCo refinement in
`tools.limit.mujoco` scores candidates in MuJoCo).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import numpy as np

from rlsnac.core import robot
from rlsnac.core.seeding import BlockUniform, trial_seeds
from rlsnac.experiments.limit.common import child_seeds_of, mean_se
from rlsnac.learners import logistic_policy
from rlsnac.sims.kinematic import KinematicCrawler
from tools.limit.progress import Progress, time_left

__all__ = ["THETA_BOUND", "cem", "evaluate_thetas", "logistic_cem"]

#: The paper's bound on each policy parameter.
THETA_BOUND = 100.0


def evaluate_thetas(
    thetas: np.ndarray,
    *,
    seed: int | np.random.SeedSequence,
    trials: int,
    steps: int,
    noise: bool = True,
    warmup: int = 0,
) -> np.ndarray:
    """Mean reward per step of each logistic policy in each trial, (P, trials).

    Candidate c, trial k uses the env and policy streams of trial k of `seed`
    (common random numbers across candidates). The first `warmup` steps are not
    counted. All P * trials crawlers are stepped as one vectorized batch.
    """
    thetas = np.asarray(thetas, dtype=np.float64).reshape(-1, robot.NUM_JOINTS, robot.STATE_DIM)
    n_cand = thetas.shape[0]
    seeds = trial_seeds(seed, trials)
    env_seeds = [env for _ in range(n_cand) for env, _ in seeds]
    pol_seeds = [pol for _ in range(n_cand) for _, pol in seeds]
    sim = KinematicCrawler(env_seeds, noise=noise)
    uniforms = BlockUniform(pol_seeds, (robot.NUM_JOINTS,))
    theta_rep = np.repeat(thetas, trials, axis=0)
    total = np.zeros(n_cand * trials)
    for t in range(warmup + steps):
        s = robot.features(sim.observe())
        a = logistic_policy.sample(theta_rep, s, uniforms.next())
        r = sim.step(a)
        if t >= warmup:
            total += r
    return (total / steps).reshape(n_cand, trials)


def _evaluate_parallel(thetas: np.ndarray, workers: int, **kwargs) -> np.ndarray:
    """`evaluate_thetas` with the candidates split over `workers` processes."""
    if workers <= 1 or len(thetas) < 2:
        return evaluate_thetas(thetas, **kwargs)
    import concurrent.futures
    import functools
    import multiprocessing

    chunks = np.array_split(np.asarray(thetas), min(workers, len(thetas)))
    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with concurrent.futures.ProcessPoolExecutor(len(chunks), mp_context=ctx) as pool:
        parts = list(pool.map(functools.partial(evaluate_thetas, **kwargs), chunks))
    return np.concatenate(parts, axis=0)


def _scorer(workers: int, **kwargs) -> Callable[[np.ndarray], np.ndarray]:
    """candidates (P, 6) -> their mean reward over the trials of `evaluate_thetas(**kwargs)`."""

    def score(cand: np.ndarray) -> np.ndarray:
        return _evaluate_parallel(cand, workers, **kwargs).mean(axis=1)

    return score


def _scale_to_box(theta: np.ndarray) -> np.ndarray:
    """theta (..., 6) with each joint's three parameters scaled so the largest is +-100."""
    t = np.asarray(theta, dtype=np.float64).reshape(*np.shape(theta)[:-1], robot.NUM_JOINTS, -1)
    peak = np.abs(t).max(axis=-1, keepdims=True)
    scaled = np.where(peak > 0, t * (THETA_BOUND / np.where(peak > 0, peak, 1.0)), t)
    return scaled.reshape(np.shape(theta))


def cem(
    means: np.ndarray,
    stds: np.ndarray,
    score: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    *,
    iterations: int,
    population: int,
    elite: int,
    min_std: float,
    stage: str,
    history: list[dict],
    log: Progress | Callable[[str], None] | None,
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """`len(means)` independent CEM runs over the box [-THETA_BOUND, THETA_BOUND]^6, scored
    together; returns the best candidate seen, its score, and the final means and stds."""
    progress = Progress.of(log)
    runs, dim = means.shape
    best_theta, best_score = means[0].copy(), -np.inf
    t0 = time.perf_counter()
    for it in range(iterations):
        noise = rng.standard_normal((runs, population, dim))
        cand = np.clip(means[:, None, :] + stds[:, None, :] * noise, -THETA_BOUND, THETA_BOUND)
        # Each run's mean, and the mean with each joint's unit scaled out to the box (the
        # deterministic limit, where the best policies of this class tend to lie).
        cand = np.concatenate([cand, means[:, None, :], _scale_to_box(means)[:, None, :]], axis=1)
        scores = score(cand.reshape(-1, dim)).reshape(runs, population + 2)
        order = np.argsort(scores, axis=1)[:, ::-1][:, :elite]
        elites = np.take_along_axis(cand, order[:, :, None], axis=1)
        top = np.take_along_axis(scores, order, axis=1)
        r, c = np.unravel_index(np.argmax(scores), scores.shape)
        if scores[r, c] > best_score:
            best_score, best_theta = float(scores[r, c]), cand[r, c].copy()
        means = elites.mean(axis=1)
        stds = np.maximum(elites.std(axis=1), min_std)
        history.append(
            {
                "stage": stage,
                "iteration": it,
                "best_per_run": top[:, 0].tolist(),
                "elite_mean_per_run": top.mean(axis=1).tolist(),
                "best_so_far": best_score,
            }
        )
        left = time_left(time.perf_counter() - t0, it + 1, iterations)
        progress(
            f"  CEM {stage} {it + 1:2d}/{iterations}: best {top[:, 0].max():.4f} "
            f"(median over {runs} runs {np.median(top[:, 0]):.4f}), "
            f"best so far {best_score:.4f} cm/step" + ("" if it + 1 == iterations else f", {left}")
        )
    return best_theta, best_score, means, stds


def logistic_cem(
    *,
    seed: int | np.random.SeedSequence,
    restarts: int = 16,
    iterations: int = 10,
    population: int = 24,
    elite: int = 5,
    trials: int = 8,
    steps: int = 500,
    polish_iterations: int = 10,
    polish_population: int = 32,
    polish_elite: int = 6,
    polish_trials: int = 32,
    polish_steps: int = 2000,
    polish_std: float = 10.0,
    init_std: float = 50.0,
    min_std: float = 1.0,
    final_trials: int = 128,
    final_steps: int = 5000,
    warmup: int = 100,
    workers: int = 2,
    noise: bool = True,
    log: Progress | Callable[[str], None] | None = None,
) -> dict:
    """Cross-entropy search over theta in [-100, 100]^6 for the best logistic policy.

    The objective is very multimodal, so the search has two stages. Exploration:
    `restarts` independent CEM runs from N(0, init_std^2 I), each generation sampling
    `population` candidates per run (clipped to the box) plus the run's mean, all
    scored in one vectorized batch by the mean reward of `trials` x `steps`
    stochastic-policy steps (after `warmup` uncounted steps from the mid-range start;
    common random numbers: every candidate sees the same env and policy streams),
    each run refitting its Gaussian to its `elite` best. Polish: one CEM run from the
    best exploration candidate (std `polish_std`) with the longer `polish_trials` x
    `polish_steps` evaluation. The best polished candidate is then re-run with fresh
    seeds (`final_trials` x `final_steps`, mean +- s.e. over trials), with and
    without motor noise.
    """
    # Every argument but these is a setting recorded with the result (signature order).
    settings = {k: v for k, v in locals().items() if k not in ("seed", "workers", "log")}
    t0 = time.perf_counter()
    progress = Progress.of(log)
    sample_ss, crn_ss, polish_ss, fresh_ss, fresh_nf_ss = child_seeds_of(seed, 5)
    rng = np.random.Generator(np.random.PCG64(sample_ss))
    dim = logistic_policy.THETA_DIM
    history: list[dict] = []
    common = dict(iterations=iterations, population=population, elite=elite, min_std=min_std)
    explore_theta, explore_score_best, _, _ = cem(
        np.zeros((restarts, dim)),
        np.full((restarts, dim), init_std),
        _scorer(workers, seed=crn_ss, trials=trials, steps=steps, noise=noise, warmup=warmup),
        rng,
        **common,
        stage="explore",
        history=history,
        log=progress,
    )
    best_theta, best_score = explore_theta, -np.inf
    if polish_iterations > 0:
        best_theta, best_score = _polish(
            explore_theta, rng, settings, workers, polish_ss, history, progress
        )
    progress(f"  CEM: re-running the best theta with fresh seeds ({final_trials} trials)")
    final, noise_free = _fresh_check(
        best_theta, workers, (fresh_ss, fresh_nf_ss), final_trials, final_steps, noise, warmup
    )
    return {
        "value": final["mean"],
        "se": final["se"],
        "theta": best_theta.reshape(robot.NUM_JOINTS, robot.STATE_DIM).tolist(),
        "explore_score": explore_score_best,
        "polish_score": best_score,
        "noise_free": noise_free,
        "settings": settings,
        "history": history,
        "time_s": time.perf_counter() - t0,
    }


def _polish(
    theta: np.ndarray,
    rng: np.random.Generator,
    s: dict,
    workers: int,
    seed: np.random.SeedSequence,
    history: list[dict],
    progress: Progress,
) -> tuple[np.ndarray, float]:
    """One CEM run from `theta` (std `polish_std`) with the longer evaluation of the
    `logistic_cem` settings `s`; the best candidate and its score."""
    score = _scorer(
        workers,
        seed=seed,
        trials=s["polish_trials"],
        steps=s["polish_steps"],
        noise=s["noise"],
        warmup=s["warmup"],
    )
    best_theta, best_score, _, _ = cem(
        theta[None, :],
        np.full((1, theta.size), s["polish_std"]),
        score,
        rng,
        iterations=s["polish_iterations"],
        population=s["polish_population"],
        elite=s["polish_elite"],
        min_std=s["min_std"],
        stage="polish",
        history=history,
        log=progress,
    )
    return best_theta, best_score


def _fresh_check(
    theta: np.ndarray,
    workers: int,
    seeds: tuple[np.random.SeedSequence, np.random.SeedSequence],
    trials: int,
    steps: int,
    noise: bool,
    warmup: int,
) -> tuple[dict, dict]:
    """`theta` re-run with fresh seeds: (with `noise`, over `trials` trials split in two
    halves, one per worker; noise-free, 8 trials), each as mean +- s.e."""
    fresh = _evaluate_parallel(
        np.stack([theta] * 2),
        workers,
        seed=seeds[0],
        trials=trials // 2,
        steps=steps,
        noise=noise,
        warmup=warmup,
    ).ravel()
    fresh_nf = evaluate_thetas(
        theta[None, :], seed=seeds[1], trials=8, steps=steps, noise=False, warmup=warmup
    ).ravel()
    return mean_se(fresh), mean_se(fresh_nf)

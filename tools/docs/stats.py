"""Interval estimates behind the docs' comparative claims, after rliable.

R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville, M. G. Bellemare, "Deep Reinforcement
Learning at the Edge of the Statistical Precipice", NeurIPS 2021: report an aggregate that is
robust to outlying trials (the interquartile mean), with a percentile confidence interval
from a stratified bootstrap, and compare two learners by the probability of improvement,
P(X > Y) = the chance that a random trial of X beats a random trial of Y (ties count half).

"Stratified" here: each sample (one learner's trials, on one simulator) is resampled with
replacement within itself, so a two-learner statistic keeps both learners' trial counts.
The bootstrap is seeded (one seed, `SeedSequence` streams), so the docs regenerate
byte-identically. Small samples (10 trials) give wide intervals: a claim is written only
where its interval allows it (`separated`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

#: Bootstrap resamples per interval, and the interval's level.
REPS = 10_000
LEVEL = 0.95
SEED = 0


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean: the mean of the middle half (scipy's `trim_mean(x, 0.25)`:
    int(n / 4) values cut from each end)."""
    x = np.sort(np.asarray(x, dtype=float), axis=axis)
    n = x.shape[axis]
    cut = int(0.25 * n)
    return np.take(x, range(cut, n - cut), axis=axis).mean(axis=axis)


def prob_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all pairs of a trial of `x` and one of `y` (the last
    axis is the trials; leading axes broadcast, e.g. bootstrap resamples)."""
    x, y = np.asarray(x, dtype=float)[..., :, None], np.asarray(y, dtype=float)[..., None, :]
    return ((x > y) + 0.5 * (x == y)).mean(axis=(-2, -1))


def bootstrap_ci(
    samples: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    reps: int = REPS,
    level: float = LEVEL,
    seed: int = SEED,
) -> tuple[float, float, float]:
    """(statistic of the samples, lower, upper): the percentile interval of `statistic`
    over `reps` stratified resamples. `statistic(*arrays)` reduces each array's last axis
    and must accept a leading resample axis."""
    samples = [np.asarray(s, dtype=float) for s in samples]
    if any(s.ndim != 1 or s.size == 0 for s in samples):
        raise ValueError("each sample must be a non-empty 1-D array of trials")
    streams = np.random.SeedSequence(seed).spawn(len(samples))
    resampled = [
        s[np.random.default_rng(ss).integers(0, s.size, size=(reps, s.size))]
        for s, ss in zip(samples, streams, strict=True)
    ]
    stats = statistic(*resampled)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(stats, [tail, 100 - tail])
    return float(statistic(*samples)), float(lo), float(hi)


def separated(lo: float, hi: float, at: float = 0.5) -> int:
    """+1 if the interval lies above `at`, -1 if below, 0 if it contains it."""
    return 1 if lo > at else -1 if hi < at else 0

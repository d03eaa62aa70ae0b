"""What the limit searches share: the action table, seed splitting, mean +- s.e."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rlsnac.core import robot

#: The four joint actions (a1, a2), in the order used by every table here.
ACTIONS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])


def action_index(action: Sequence[float]) -> int:
    """The row of `ACTIONS` that equals `action`."""
    a = np.asarray(action, dtype=np.float64)
    hit = np.nonzero((ACTIONS == a).all(axis=1))[0]
    if hit.size != 1:
        raise ValueError(f"action {list(action)} is not one of {ACTIONS.tolist()}")
    return int(hit[0])


def child_seeds_of(seed: int | np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """n children of `seed`, the same on every call (spawn() on a SeedSequence is stateful)."""
    root = robot.as_seed_sequence(seed)
    return np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key).spawn(n)


def child_seeds(seed: int, names: Sequence[str]) -> dict[str, np.random.SeedSequence]:
    """`child_seeds_of`, one child per name."""
    return dict(zip(names, child_seeds_of(seed, len(names)), strict=True))


def int_seed(ss: np.random.SeedSequence) -> int:
    """A 32-bit integer seed drawn from `ss` (for jobs sent to worker processes)."""
    return int(ss.generate_state(1, np.uint32)[0])


def mean_se(per_trial) -> dict:
    """{"mean", "se"} over trials (se = std / sqrt(n), NaN for one trial)."""
    per_trial = np.asarray(per_trial, dtype=np.float64)
    n = per_trial.size
    se = float(per_trial.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return {"mean": float(per_trial.mean()), "se": se}


def fmt_pm(stats: dict, digits: int = 4) -> str:
    """ "mean ± se" of a `mean_se` dict."""
    return f"{stats['mean']:.{digits}f} ± {stats['se']:.{digits}f}"

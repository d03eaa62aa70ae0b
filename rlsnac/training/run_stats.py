"""The statistics of a run's rewards: the final velocity per trial and over the trials.

Layer: training.
"""

from __future__ import annotations

import numpy as np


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

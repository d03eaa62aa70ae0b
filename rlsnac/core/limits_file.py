"""The committed limits: `rlsnac/data/limits.json`, read by plots and training summaries.

A low-level data reader (json and the file system only; nothing of the searches), so
the training layer may import it: `known_limit(sim)` reads the committed values
(written by `scripts/limit.py --update-limits`), so plots can show fractions of the
limit. `limits_entry` and `update_limits_file` write a search result's summary there.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

__all__ = ["LIMITS_FILE", "committed_entry", "known_limit", "limits_entry"]
__all__ += ["update_limits_file"]

#: The committed limits, keyed by simulator.
LIMITS_FILE = Path(__file__).resolve().parent.parent / "data" / "limits.json"


def committed_entry(sim: str) -> dict | None:
    """The entry of `sim` in `LIMITS_FILE`; None if the file is missing or unreadable."""
    try:
        with open(LIMITS_FILE) as f:
            return json.load(f).get(sim)
    except (OSError, json.JSONDecodeError):
        return None


def known_limit(sim: str, noise: bool = True) -> float | None:
    """The best achievable velocity (cm/step) found for `sim`, from `rlsnac/data/limits.json`.

    With `noise` (the paper's setting): the kinematic noisy limit, or for MuJoCo the best
    of the noisy cycle, logistic and replayed policies. Without: the noise-free limit
    (kinematic, exact) or best noise-free cycle (MuJoCo). None if nothing is on file for
    `sim` (a simulator whose limit was never searched).
    """
    entry = committed_entry(sim)
    if not entry:
        return None
    value = entry.get("limit" if noise else "limit_noise_free")
    return None if value is None else float(value)


def limits_entry(result: dict) -> dict:
    """The summary of a `kinematic_limits` / `mujoco_limits` result kept in limits.json."""
    if result["sim"] == "kinematic":
        return {
            "limit": result["limit_noisy"],
            "limit_noise_free": result["limit_noise_free"],
            "limit_noisy": result["limit_noisy"],
            "limit_noisy_simulated": result["limit_noisy_simulated"],
            "limit_logistic": result["limit_logistic"],
            "logistic_theta": result["logistic"]["theta"],
            "noise_free_cycle": result["noise_free"]["cycle"],
            "seed": result["seed"],
            "settings": result["settings"],
        }
    return _mujoco_entry(result)


def _best_key(values: dict[str, float]) -> str:
    """The key of the largest value, NaN counting as -inf."""
    return max(values, key=lambda k: -math.inf if math.isnan(values[k]) else values[k])


def _mujoco_entry(result: dict) -> dict:
    lg = result["logistic"]
    policies = dict(result["replays"]) | {
        "best_threshold": lg["threshold"],
        "best_logistic": {k: lg[k] for k in ("noisy", "noise_free")},
    }
    noisy = {"best_cycle_noisy": result["best_cycle_noisy"]} | {
        k: r["noisy"]["mean"] for k, r in policies.items()
    }
    noise_free = {"best_cycle": result["best_cycle"]} | {
        k: r["noise_free"]["mean"] for k, r in policies.items()
    }
    best_noisy, best_nf = _best_key(noisy), _best_key(noise_free)
    replays = {
        k: {"noise_free": v["noise_free"]["mean"], "noisy": v["noisy"]["mean"]}
        for k, v in result["replays"].items()
    }
    replays["best_threshold"] = {
        "noise_free": lg["threshold"]["noise_free"]["mean"],
        "noisy": lg["threshold"]["noisy"]["mean"],
    }
    return {
        "limit": noisy[best_noisy],
        "limit_source": best_noisy,
        "limit_noise_free": noise_free[best_nf],
        "limit_noise_free_source": best_nf,
        "best_cycle": result["best_cycle"],
        "best_cycle_noisy": result["best_cycle_noisy"],
        "best_logistic": result["best_logistic"],
        "cycle": result["cycle"]["actions"],
        "cycle_prefix": result["cycle"]["prefix"],
        "cycle_noisy": result["cycle_noisy"]["actions"],
        "cycle_noisy_prefix": result["cycle_noisy"]["prefix"],
        "best_logistic_noise_free": lg["noise_free"]["mean"],
        "model_sha256": result["model_sha256"],
        "best_logistic_theta": lg["theta"],
        "replays": replays,
        "seed": result["seed"],
        "settings": result["settings"],
    }


def update_limits_file(result: dict, path: str | os.PathLike = LIMITS_FILE) -> None:
    """Stores `limits_entry(result)` under the result's sim in `path` (atomically)."""
    from rlsnac.core.atomic_files import write_json_atomic

    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        data = {}
    data[result["sim"]] = limits_entry(result) | {"units": "cm per control step"}
    write_json_atomic(path, data)

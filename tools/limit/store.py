"""A limit search's result written into the committed `rlsnac/data/limits.json`.

Writing the committed file from a search is the workshop's job (`scripts/limit.py --sim
SIM --update-limits`): the package reads the file (`rlsnac.core.limits_file`) and its
replays add their records to it, but it runs no search. `limits_entry` is the summary of
a search's result that the file keeps; `update_limits_file` stores it, refusing to lower
the limit on file (`rlsnac.core.limits_file.RefusedUpdate`).
"""

from __future__ import annotations

import json
import os

from rlsnac.core.atomic_files import write_json_atomic
from rlsnac.core.limits_file import LIMITS_FILE, best_key, refuse_if_lower, stamp

__all__ = ["limits_entry", "update_limits_file"]


def kinematic_entry(result: dict) -> dict:
    """The summary of a `tools.limit.kinematic.kinematic_limits` result."""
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


def mujoco_entry(result: dict) -> dict:
    """The summary of a `tools.limit.mujoco.mujoco_limits` result: the limit is the best of
    its replayed policies and its logistic theta (and its threshold version)."""
    lg = result["logistic"]
    policies = dict(result["replays"]) | {
        "best_threshold": lg["threshold"],
        "best_logistic": {k: lg[k] for k in ("noisy", "noise_free")},
    }
    noisy = {k: r["noisy"]["mean"] for k, r in policies.items()}
    noise_free = {k: r["noise_free"]["mean"] for k, r in policies.items()}
    best_noisy, best_nf = best_key(noisy), best_key(noise_free)
    replays = {
        k: {"noise_free": v["noise_free"]["mean"], "noisy": v["noisy"]["mean"]}
        for k, v in policies.items()
        if k != "best_logistic"
    }
    return {
        "limit": noisy[best_noisy],
        "limit_source": best_noisy,
        "limit_noise_free": noise_free[best_nf],
        "limit_noise_free_source": best_nf,
        "best_logistic": result["best_logistic"],
        "best_logistic_theta": lg["theta"],
        "replays": replays,
        "seed": result["seed"],
        "settings": result["settings"],
        **({"engine_versions": result["engine_versions"]} if "engine_versions" in result else {}),
    }


#: The summary each search's result keeps in the file, by simulator (each search is written
#: for its simulator's dynamics: `tools.limit.cli.SEARCHES`).
ENTRIES = {"kinematic": kinematic_entry, "mujoco": mujoco_entry}


def limits_entry(result: dict) -> dict:
    """The summary of a `kinematic_limits` / `mujoco_limits` result kept in limits.json."""
    return ENTRIES[result["sim"]](result)


def update_limits_file(result: dict, path: str | os.PathLike = LIMITS_FILE) -> dict:
    """Stores `limits_entry(result)` under the result's sim in `path` (atomically); returns
    the stored entry.

    The replays on file that the result does not measure again are kept, and the limit is
    the best of the result's and theirs. If that is below the limit on file the update is
    refused (`RefusedUpdate`): a search with other settings cannot lower a committed limit.
    """
    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        data = {}
    old = data.get(result["sim"]) or {}
    entry = limits_entry(result) | {"units": "cm per control step"}
    if "replays" in entry:
        kept = {k: v for k, v in old.get("replays", {}).items() if k not in entry["replays"]}
        entry["replays"] = entry["replays"] | kept
        for key, rep in kept.items():
            if rep.get("noisy") is not None and rep["noisy"] > entry["limit"]:
                entry["limit"], entry["limit_source"] = rep["noisy"], key
    src = f" ({old['limit_source']})" if old.get("limit_source") else ""
    refuse_if_lower(f"the {result['sim']} limit", entry["limit"], old.get("limit"), path, src)
    if old and all(old.get(k) == v for k, v in entry.items()):
        return old  # the same values: the file (and its stamp) unchanged
    entry["data"] = stamp()
    data[result["sim"]] = entry
    write_json_atomic(path, data)
    return entry

"""The committed limits: `rlsnac/data/limits.json`, read by plots and training summaries.

A low-level data reader (json and the file system only; nothing of the searches), so
the training layer may import it: `known_limit(sim)` reads the committed values
(written by `scripts/limit.py --update-limits`), so plots can show fractions of the
limit. `limits_entry` and `update_limits_file` write a search result's summary there.

Committed values are only ever improved on purpose: an update that would lower the limit
on file, or a replay's value on record, is refused (`RefusedUpdate`, naming what the file
holds) and leaves the file as it was. Each entry carries a stamp `"data": {"date",
"commit"}` of its last change, which the docs' data lines quote.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from rlsnac.core.errors import UsageError

__all__ = ["LIMITS_FILE", "committed_entry", "known_limit", "limits_entry"]
__all__ += ["RefusedUpdate", "best_on_file", "refuse_if_lower", "stamp", "update_limits_file"]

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


def best_on_file(entry: dict) -> tuple[float, str]:
    """(the best noisy value, its key) of a MuJoCo entry as stored: the searches' best cycle
    and logistic theta, and every replay on record."""
    noisy = {k: float(entry[k]) for k in ("best_cycle_noisy", "best_logistic") if k in entry}
    noisy |= {k: r["noisy"] for k, r in entry.get("replays", {}).items()
              if r.get("noisy") is not None}  # fmt: skip
    key = _best_key(noisy)
    return noisy[key], key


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
        **({"engine_versions": result["engine_versions"]} if "engine_versions" in result else {}),
    }


class RefusedUpdate(UsageError):
    """An update that would replace a committed value by a lower one; nothing is written."""


def refuse_if_lower(what: str, new: float, old: float | None, path, holds: str = "") -> None:
    """Raises `RefusedUpdate` if `new` < `old` (the value on record); the message says
    what `path` holds."""
    if old is not None and new < old:
        raise RefusedUpdate(
            f"{path} holds {what} = {old:.4f}{holds}; this result's {new:.4f} is lower: "
            "refused, the file is unchanged (committed values are only improved on purpose)"
        )


def stamp() -> dict:
    """{"date": today (UTC), "commit": HEAD}: when and by what code an entry changed."""
    import datetime as _dt

    from rlsnac.core.result_files import head_commit

    return {"date": _dt.datetime.now(_dt.UTC).date().isoformat(),
            "commit": head_commit()}  # fmt: skip


def update_limits_file(result: dict, path: str | os.PathLike = LIMITS_FILE) -> dict:
    """Stores `limits_entry(result)` under the result's sim in `path` (atomically); returns
    the stored entry.

    The replays on file that the result does not measure again are kept, and the limit is
    the best of the result's and theirs. If that is below the limit on file the update is
    refused (`RefusedUpdate`): a search with other settings cannot lower a committed limit.
    """
    from rlsnac.core.atomic_files import write_json_atomic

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

"""The committed limits: `rlsnac/data/limits.json`, read by plots and training summaries.

A low-level data reader (json and the file system only; nothing of the searches), so
the training layer may import it: `known_limit(sim)` reads the committed values, so plots
can show fractions of the limit. The replays of `rlsnac.experiments.limit.replay` write
their records here with `refuse_if_lower` and `stamp`; the searches that made the rest
(and write it with `scripts/limit.py --update-limits`) are the repository's tools/limit/.

Committed values are only ever improved on purpose: an update that would lower the limit
on file, or a replay's value on record, is refused (`RefusedUpdate`, naming what the file
holds) and leaves the file as it was. Each entry carries a stamp `"data": {"date",
"commit"}` of its last change, which the docs' data lines quote.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from rlsnac.core.errors import UsageError

__all__ = ["LIMITS_FILE", "committed_entry", "known_limit"]
__all__ += ["RefusedUpdate", "best_key", "best_on_file", "refuse_if_lower", "stamp"]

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
    of the replayed policies (and of a logistic theta, if one was searched under the pinned
    MuJoCo). Without: the noise-free limit (kinematic, exact) or the best noise-free policy
    (MuJoCo). None if nothing is on file for `sim` (a simulator whose limit was never
    searched).
    """
    entry = committed_entry(sim)
    if not entry:
        return None
    value = entry.get("limit" if noise else "limit_noise_free")
    return None if value is None else float(value)


def best_key(values: dict[str, float]) -> str:
    """The key of the largest value, NaN counting as -inf."""
    return max(values, key=lambda k: -math.inf if math.isnan(values[k]) else values[k])


def best_on_file(entry: dict) -> tuple[float, str]:
    """(the best noisy value, its key) of a MuJoCo entry as stored: the search's best
    logistic theta, and every replay on record."""
    noisy = {"best_logistic": float(entry["best_logistic"])} if "best_logistic" in entry else {}
    noisy |= {k: r["noisy"] for k, r in entry.get("replays", {}).items()
              if r.get("noisy") is not None}  # fmt: skip
    key = best_key(noisy)
    return noisy[key], key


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

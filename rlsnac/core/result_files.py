"""Committed results apart from their volatile metadata.

A result file (`renders/compare_<sim>.json`, `fig1_<sim>.json`, the ablation and sweep
json) holds what the experiment found: configs, velocities, trial counts. What changes
from one identical run to the next (the git commit, library versions, wall times, worker
counts, whether a run was reused) goes to a sidecar `<stem>.meta.json` beside it, which
.gitignore ignores. So regenerating identical results rewrites identical bytes and leaves
`git status` clean; the timings that docs quote come from `renders/timings.json`
(`tools.timings`), never from a sidecar.

Each result file carries a stamp `"data": {"date", "commit"}`: the day the results were
produced and the code's commit. It is kept when the results are unchanged, so it dates
the numbers, not the last rerun. The docs' data lines are generated from it.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
from pathlib import Path

__all__ = ["VOLATILE_KEYS", "read_results", "split_volatile", "write_results"]
__all__ += ["merge_volatile", "meta_path", "head_commit"]

#: Keys whose values change between identical runs; anywhere in a result's dict tree.
VOLATILE_KEYS = frozenset(
    {"git_commit", "versions", "wall_time_s", "wall_s", "wall_s_per_100k", "workers", "run"}
)
#: The stamp's key in a result file.
STAMP = "data"


def meta_path(path: str | os.PathLike) -> Path:
    """`x.json` -> `x.meta.json` (the sidecar of volatile metadata)."""
    path = Path(path)
    return path.with_name(path.name.removesuffix(".json") + ".meta.json")


def split_volatile(obj):
    """(results, volatile): `obj` without the `VOLATILE_KEYS` anywhere in it, and a tree
    of the same shape holding only them (None if there were none)."""
    if isinstance(obj, dict):
        kept, gone = {}, {}
        for k, v in obj.items():
            if k in VOLATILE_KEYS:
                gone[k] = v
                continue
            kept[k], sub = split_volatile(v)
            if sub is not None:
                gone[k] = sub
        return kept, gone or None
    if isinstance(obj, list):
        parts = [split_volatile(v) for v in obj]
        subs = [s for _, s in parts]
        return [k for k, _ in parts], (subs if any(s is not None for s in subs) else None)
    return obj, None


def merge_volatile(results, volatile):
    """The inverse of `split_volatile` (a missing sidecar leaves `results` as they are)."""
    if volatile is None:
        return results
    if isinstance(results, dict) and isinstance(volatile, dict):
        out = dict(results)
        for k, v in volatile.items():
            out[k] = merge_volatile(results[k], v) if k in results else v
        return out
    if isinstance(results, list) and isinstance(volatile, list):
        return [merge_volatile(r, v) for r, v in zip(results, volatile, strict=False)]
    return results


def head_commit(cwd: str | os.PathLike | None = None) -> str | None:
    """The git commit of the code (None outside a git checkout)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=cwd or Path(__file__).parent, timeout=10, check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _dump(obj) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False, allow_nan=True) + "\n").encode()


def write_results(path: str | os.PathLike, obj: dict) -> None:
    """Writes `obj`'s results to `path` and its volatile keys to `meta_path(path)`.

    The stamp `"data": {"date", "commit"}` is today's and HEAD's, unless `path` already
    holds the same results: then its stamp is kept and the file is not rewritten.
    """
    from rlsnac.core.atomic_files import write_bytes_atomic, write_json_atomic

    path = Path(path)
    results, volatile = split_volatile({k: v for k, v in obj.items() if k != STAMP})
    stamp = None
    try:
        old_bytes = path.read_bytes()
        old_stamp = json.loads(old_bytes).get(STAMP)
        # Compared as bytes: NaN != NaN would renew the stamp of identical results.
        if old_stamp is not None and _dump({**results, STAMP: old_stamp}) == old_bytes:
            stamp = old_stamp
    except (OSError, ValueError, AttributeError):
        pass
    if stamp is None:
        stamp = {"date": _dt.date.today().isoformat(), "commit": head_commit()}
    data = _dump({**results, STAMP: stamp})
    if not path.is_file() or path.read_bytes() != data:
        write_bytes_atomic(path, data)
    now = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    write_json_atomic(meta_path(path), {"written_at": now, **(volatile or {})})


def read_results(path: str | os.PathLike) -> dict:
    """A result file with its sidecar's volatile keys merged back (when there is one)."""
    path = Path(path)
    results = json.loads(path.read_text())
    side = meta_path(path)
    if side.is_file():
        volatile = json.loads(side.read_text())
        volatile.pop("written_at", None)
        return merge_volatile(results, volatile)
    return results

"""Hyperparameter grids: every combination trained with the same seeds, one row each.

    rows = sweep(TrainConfig(algo="sga", trials=10), {"alpha": [0.003, 0.01], "trace": [0.9]})
    write_table(rows, "renders/sweep_sga")   # .csv and .md, atomically

Rows hold the grid values and final velocity mean, std and standard error
over trials (cm/step). The grid runs in a process pool; each run is seeded by
its config alone, so the table does not depend on the number of workers.

Resume. With `cells_dir`, each finished cell is written there as it finishes
(`cell-<hash of its config>.json`, atomically, with its config); a sweep started
again with the same grid reads the cells that are there and computes only the
others, so a killed sweep rerun with the same command gives the same table bit for
bit (JSON keeps floats exactly).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import os
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_bytes_atomic, write_json_atomic
from rlsnac.core.result_files import write_results
from rlsnac.training.backend_pool import die_with_parent
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_stats import velocity_stats
from rlsnac.training.trainer import train


def grid_configs(base: TrainConfig, grid: dict[str, list]) -> list[TrainConfig]:
    """All combinations of `grid` (learner field -> values) applied to `base`."""
    names = list(grid)
    fields = {f.name for f in dataclasses.fields(base.learner)}
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise ValueError(
            f"grid parameter(s) {', '.join(unknown)} not in {type(base.learner).__name__}; "
            f"allowed: {', '.join(sorted(fields))}"
        )
    out = []
    for values in itertools.product(*(grid[n] for n in names)):
        learner = dataclasses.replace(base.learner, **dict(zip(names, values, strict=True)))
        out.append(dataclasses.replace(base, learner=learner))
    return out


def _run_one(args: tuple[TrainConfig, tuple[str, ...]]) -> dict:
    config, names = args
    res = train(config)
    st = velocity_stats(res.rewards, config.window)
    nan = float("nan")
    row = {n: getattr(config.learner, n) for n in names}
    row.update(
        final_velocity_mean=nan if st["mean"] is None else st["mean"],
        final_velocity_std=nan if st["std"] is None else st["std"],
        final_velocity_sem=nan if st["sem"] is None else st["sem"],
        trials_ok=st["trials_ok"],
        trials=config.trials,
        mean_velocity=float(np.nanmean(res.rewards)),
    )
    return row


def cell_path(cells_dir: str | Path, config: TrainConfig, names: tuple[str, ...]) -> Path:
    """Where the finished cell of `config` is kept."""
    key = json.dumps({"config": config.to_dict(), "names": list(names)}, sort_keys=True)
    return Path(cells_dir) / f"cell-{hashlib.sha256(key.encode()).hexdigest()[:16]}.json"


def _saved_cell(path: Path, config: TrainConfig, names: tuple[str, ...]) -> dict | None:
    """The row of a finished cell, if `path` holds one for exactly this config."""
    try:
        cell = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(cell, dict) or cell.get("config") != config.to_dict():
        return None
    if cell.get("names") != list(names) or not isinstance(cell.get("row"), dict):
        return None
    return cell["row"]


def sweep(
    base: TrainConfig,
    grid: dict[str, list],
    workers: int | None = None,
    progress: bool = False,
    cells_dir: str | Path | None = None,
    backend: str = "local",
    address: str | None = None,
    note=None,
) -> list[dict]:
    """Trains every grid point of `grid` on top of `base`; returns one row per point.

    `progress`: a bar over the grid's cells on stderr, with the time left.
    `cells_dir`: keep each finished cell there, and reuse the cells already there.
    `backend`: "local" (a process pool) or "ray" (tasks on a Ray cluster, see
    `rlsnac.training.backend_ray.ray_map`; `address` joins a running one).
    """
    configs = grid_configs(base, grid)
    names = tuple(grid)
    rows: list[dict | None] = [None] * len(configs)
    paths = [None if cells_dir is None else cell_path(cells_dir, c, names) for c in configs]
    for i, (config, path) in enumerate(zip(configs, paths, strict=True)):
        if path is not None and path.is_file():
            rows[i] = _saved_cell(path, config, names)
    todo = [i for i, r in enumerate(rows) if r is None]
    if note is not None and len(todo) < len(configs):
        note(
            f"note: {len(configs) - len(todo)} of {len(configs)} cells already done in "
            f"{cells_dir}; computing the other {len(todo)}"
        )
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(configs), initial=len(configs) - len(todo), desc="sweep",
                   unit="cell", file=sys.stderr)  # fmt: skip

    def finished(i: int, row: dict) -> None:
        rows[i] = row
        if paths[i] is not None:
            cell = {"config": configs[i].to_dict(), "names": list(names), "row": row}
            write_json_atomic(paths[i], cell)
        if bar is not None:
            bar.update(1)

    try:
        if backend == "ray":
            from rlsnac.training.backend_ray import ray_map

            ray_map(_run_one, {i: (configs[i], names) for i in todo}, finished, address)
        elif workers == 1:
            for i in todo:
                finished(i, _run_one((configs[i], names)))
        else:
            # A worker must not outlive a killed sweep (a rerun would then race it).
            with ProcessPoolExecutor(max_workers=workers, initializer=die_with_parent) as pool:
                futures = {pool.submit(_run_one, (configs[i], names)): i for i in todo}
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in sorted(done, key=futures.get):
                        finished(futures[f], f.result())
    finally:
        if bar is not None:
            bar.close()
    return rows


def write_table(rows: list[dict], stem: str | Path, meta: dict | None = None) -> None:
    """Writes `stem`.csv, `stem`.md (mean ± std) and `stem`.json (rows + meta).

    The extensions are appended (a stem may contain dots, e.g. `lam0.9`).
    """
    stem = Path(stem)
    if not rows:
        raise ValueError("no rows to write")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_bytes_atomic(Path(f"{stem}.csv"), buf.getvalue().encode())
    params = [
        k
        for k in rows[0]
        if k
        not in (
            "final_velocity_mean",
            "final_velocity_std",
            "final_velocity_sem",
            "trials_ok",
            "trials",
            "mean_velocity",
        )
    ]
    lines = [
        "| " + " | ".join(params) + " | final velocity (cm/step), mean ± std | trials ok |",
        "|" + "---|" * (len(params) + 2),
    ]
    for r in rows:
        cells = [f"{r[p]:g}" if isinstance(r[p], float) else str(r[p]) for p in params]
        vel = f"{r['final_velocity_mean']:.3f} ± {r['final_velocity_std']:.3f}"
        lines.append("| " + " | ".join(cells) + f" | {vel} | {r['trials_ok']}/{r['trials']} |")
    write_bytes_atomic(Path(f"{stem}.md"), ("\n".join(lines) + "\n").encode())
    write_results(Path(f"{stem}.json"), {"meta": meta or {}, "rows": rows})

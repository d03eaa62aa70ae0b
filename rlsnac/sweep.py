"""Hyperparameter grids: every combination trained with the same seeds, one row each.

    rows = sweep(TrainConfig(algo="sga", trials=10), {"alpha": [0.003, 0.01], "trace": [0.9]})
    write_table(rows, "renders/sweep_sga")   # .csv and .md, atomically

Rows hold the grid values and final velocity mean, std and standard error
over trials (cm/step). The grid runs in a process pool; each run is seeded by
its config alone, so the table does not depend on the number of workers.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rlsnac.config import TrainConfig
from rlsnac.io import write_bytes_atomic, write_json_atomic
from rlsnac.rundir import velocity_stats
from rlsnac.train import train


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


def sweep(base: TrainConfig, grid: dict[str, list], workers: int | None = None) -> list[dict]:
    """Trains every grid point of `grid` on top of `base`; returns one row per point."""
    configs = grid_configs(base, grid)
    names = tuple(grid)
    workers = workers or os.cpu_count() or 1
    jobs = [(c, names) for c in configs]
    if workers == 1:
        return [_run_one(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_run_one, jobs))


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
    write_json_atomic(Path(f"{stem}.json"), {"meta": meta or {}, "rows": rows})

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
import sys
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


def sweep(
    base: TrainConfig, grid: dict[str, list], workers: int | None = None, progress: bool = False
) -> list[dict]:
    """Trains every grid point of `grid` on top of `base`; returns one row per point.

    `progress`: a bar over the grid's cells on stderr, with the time left.
    """
    configs = grid_configs(base, grid)
    names = tuple(grid)
    workers = min(workers or os.cpu_count() or 1, len(configs))
    jobs = [(c, names) for c in configs]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="sweep", unit="cell", file=sys.stderr)
    rows = []
    try:
        if workers == 1:
            for j in jobs:
                rows.append(_run_one(j))
                if bar is not None:
                    bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                for r in pool.map(_run_one, jobs):
                    rows.append(r)
                    if bar is not None:
                        bar.update(1)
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
    write_json_atomic(Path(f"{stem}.json"), {"meta": meta or {}, "rows": rows})

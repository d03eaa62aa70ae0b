"""The paper's experiments: Fig. 1 (RLS-NAC vs SGA) and a sensitivity grid.

    python scripts/reproduce_fig1.py --sim kinematic     # runs/fig1/fig1_kinematic.{png,npz,json}
    python scripts/sweep.py                              # runs/sweep/sweep_nac_kinematic.*
    (--out renders: the committed files)

Every figure is written with the data it was drawn from (`.npz`) and the
resolved configs (`.json`), so it can be redrawn without re-running
(`--from-data`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_npz_atomic
from rlsnac.core.limits_file import known_limit
from rlsnac.core.result_files import read_results, write_results
from rlsnac.experiments.plots import plot_fig1, plot_heatmap
from rlsnac.experiments.sweep import sweep, write_table
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.registry import learner_config
from rlsnac.learners.sga import SGAConfig
from rlsnac.sims.registry import engine_field
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import resolved_config
from rlsnac.training.run_stats import velocity_stats
from rlsnac.training.trainer import train


def fig1_configs(
    sim: str, trials: int, steps: int, seed: int, nac: NACConfig | None = None
) -> dict[str, TrainConfig]:
    """RLS-NAC with the paper's parameters (or `nac`) and SGA with our defaults."""
    return {
        "nac": TrainConfig(
            sim=sim, algo="nac", trials=trials, steps=steps, seed=seed, learner=nac or NACConfig()
        ),
        "sga": TrainConfig(
            sim=sim, algo="sga", trials=trials, steps=steps, seed=seed, learner=SGAConfig()
        ),
    }


def _fig1_velocity(rewards: np.ndarray) -> dict:
    st = velocity_stats(rewards, 1000)
    nan = float("nan")
    return {
        "per_trial": st["per_trial"],
        "mean": nan if st["mean"] is None else st["mean"],
        "std": 0.0 if st["std"] is None else st["std"],
        "window": st["window"],
    }


def _timed_train(config: TrainConfig, progress: bool = False, workers: int | None = None):
    t0 = time.perf_counter()
    rewards = train(config, progress=progress, workers=workers).rewards
    return rewards, time.perf_counter() - t0


def reproduce_fig1(
    sim: str,
    out_dir: str | Path,
    *,
    trials: int = 10,
    steps: int = 20_000,
    seed: int = 0,
    smooth: int = 500,
    workers: int | None = None,
    nac: NACConfig | None = None,
    progress: bool = False,
    tag: str = "",
    log: Callable[[str], None] | None = None,
) -> dict:
    """Trains both learners, writes fig1_<sim><tag>.{npz,json,png}; returns the summary."""
    out_dir = Path(out_dir)
    configs = fig1_configs(sim, trials, steps, seed, nac)
    rewards, wall = {}, {}
    # One learner after the other, in this process: a kinematic learner takes a
    # fraction of a second in the compiled loop of `rlsnac.training.kinematic_loop`, less than a
    # process start (not two threads: the fixed start-up costs hold the GIL;
    # docs/history.md). MuJoCo runs spread their trials over `workers` processes.
    for k, (algo, cfg) in enumerate(configs.items()):
        if log is not None:
            done = sum(wall.values())
            left = "" if not wall else f", about {done / len(wall) * (len(configs) - k):.0f} s left"
            log(f"fig1: training {algo}/{sim}, {trials} trials x {steps} steps "
                f"({k + 1} of {len(configs)}{left})")  # fmt: skip
        rewards[algo], wall[algo] = _timed_train(cfg, progress=progress, workers=workers)
    stem = out_dir / f"fig1_{sim}{tag}"
    meta = {
        "sim": sim,
        **engine_field(sim),
        "smooth": smooth,
        "configs": {a: resolved_config(c) for a, c in configs.items()},
        "wall_time_s": wall,
        "final_velocity": {a: _fig1_velocity(r) for a, r in rewards.items()},
        "limit": known_limit(sim),
    }
    write_npz_atomic(Path(f"{stem}.npz"), **{f"rewards_{a}": r for a, r in rewards.items()})
    write_results(Path(f"{stem}.json"), meta)
    draw_fig1(Path(f"{stem}.npz"))
    return meta


def draw_fig1(data_path: str | Path, png_path: str | Path | None = None) -> Path:
    """Redraws a Fig. 1 PNG from its `.npz` and `.json` (no training)."""
    data_path = Path(data_path)
    meta_path = data_path.with_suffix(".json")
    if not data_path.is_file() or not meta_path.is_file():
        raise ValueError(f"{data_path} or {meta_path} is missing; run reproduce_fig1.py first")
    meta = read_results(meta_path)
    with np.load(data_path) as f:
        curves = {k.removeprefix("rewards_"): f[k] for k in f.files if k.startswith("rewards_")}
    lam = meta["configs"]["nac"]["config"]["learner"]["lam"]
    n = next(iter(curves.values())).shape[0]
    title = f"{meta['sim']} crawler: mean of {n} trials (RLS-NAC λ={lam:g})"
    png = Path(png_path) if png_path else data_path.with_suffix(".png")
    limit = meta.get("limit")
    limit = known_limit(meta["sim"]) if limit is None else limit
    plot_fig1(curves, png, smooth=int(meta["smooth"]), title=title, limit=limit)
    return png


#: The sensitivity grid of the reproduction report.
LAMBDAS = [0.0, 0.5, 0.7, 0.9, 1.0]
ALPHAS = [1e-4, 3e-4, 1e-3]


def sensitivity(
    stem: str | Path,
    *,
    sim: str = "kinematic",
    trials: int = 10,
    steps: int = 20_000,
    seed: int = 0,
    lambdas: list[float] = LAMBDAS,
    alphas: list[float] = ALPHAS,
    workers: int | None = None,
    progress: bool = False,
    resume: bool = True,
    backend: str = "local",
    address: str | None = None,
    note: Callable[[str], None] | None = None,
) -> list[dict]:
    """RLS-NAC over lambda x alpha; writes `stem`.{csv,md,json,png}.

    Finished cells are kept in `stem`.cells/ as they finish; with `resume`, cells
    already there are not computed again (`rlsnac.experiments.sweep.sweep`)."""
    base = TrainConfig(sim=sim, algo="nac", trials=trials, steps=steps, seed=seed)
    rows = _sweep_table(
        stem, base, {"lam": lambdas, "alpha": alphas}, {}, workers=workers, progress=progress,
        resume=resume, backend=backend, address=address, note=note,
    )  # fmt: skip
    stem = Path(stem)
    grid = np.array(
        [[r["final_velocity_mean"] for r in rows if r["lam"] == lam] for lam in lambdas]
    )
    notes = [
        [
            f"{r['final_velocity_mean']:.2f}\n±{r['final_velocity_std']:.2f}"
            + ("" if r["trials_ok"] == r["trials"] else f"\n{r['trials_ok']}/{r['trials']} ok")
            for r in rows
            if r["lam"] == lam
        ]
        for lam in lambdas
    ]
    plot_heatmap(
        grid,
        alphas,
        lambdas,
        Path(f"{stem}.png"),
        xlabel="α (actor learning rate)",
        ylabel="λ (trace decay)",
        title=f"RLS-NAC final velocity, {sim}, {trials} trials × {steps} steps (mean ± std)",
        annotations=notes,
    )
    return rows


def cells_dir(stem: str | Path, resume: bool = True) -> Path:
    """`stem`.cells/: a sweep's finished cells; emptied first unless `resume`."""
    path = Path(f"{stem}.cells")
    if not resume and path.is_dir():
        for f in path.glob("cell-*.json"):
            f.unlink()
    return path


def grid_sweep(
    stem: str | Path,
    *,
    algo: str,
    grid: dict[str, list[float]],
    sim: str = "kinematic",
    trials: int = 10,
    steps: int = 20_000,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = False,
    resume: bool = True,
    backend: str = "local",
    address: str | None = None,
    note: Callable[[str], None] | None = None,
) -> list[dict]:
    """Any learner's grid (e.g. SGA's defaults); writes `stem`.{csv,md,json}.

    Finished cells are kept in `stem`.cells/ (see `sensitivity`)."""
    learner = learner_config(algo)
    base = TrainConfig(sim=sim, algo=algo, trials=trials, steps=steps, seed=seed, learner=learner)
    return _sweep_table(
        stem, base, grid, {"grid": grid}, workers=workers, progress=progress, resume=resume,
        backend=backend, address=address, note=note,
    )  # fmt: skip


def _sweep_table(stem, base: TrainConfig, grid: dict, meta: dict, *, resume: bool,
                 **run) -> list[dict]:  # fmt: skip
    """The sweep of `grid` around `base`, its cells kept in `stem`.cells/; writes
    `stem`.{csv,md,json} with the json's meta {"base", **meta, "wall_time_s"}."""
    t0 = time.perf_counter()
    rows = sweep(base, grid, cells_dir=cells_dir(stem, resume), **run)
    meta = {"base": resolved_config(base), **meta, "wall_time_s": time.perf_counter() - t0}
    write_table(rows, Path(stem), meta)
    return rows


__all__ = ["grid_sweep", "reproduce_fig1", "draw_fig1", "sensitivity"]

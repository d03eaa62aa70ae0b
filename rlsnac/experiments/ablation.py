"""The robust RLS-NAC's experiments (`rlsnac.learners.nac_robust`): its ablation and its Fig. 1.

    rows = ablation()                     # each departure off in turn (the committed table)
    write_ablation(rows, "renders/ablation_nac-robust", meta)
    fig1_robust("kinematic", "renders")   # renders/fig1_robust_kinematic.{png,npz,json}

Each row is one learner config; each column one experiment (simulator, trials,
steps, lambda and alpha where they differ from the row's). A cell is the final
velocity (mean reward over the last 1,000 steps, cm/step), mean ± std over the
trials that did not stop, the worst trial, and how many trials stopped.

Layer: experiments.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from rlsnac.core.atomic_files import write_bytes_atomic, write_npz_atomic
from rlsnac.core.limits_file import known_limit
from rlsnac.core.result_files import write_results
from rlsnac.experiments.plots import plot_fig1
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.nac_robust import RobustNACConfig
from rlsnac.learners.sga import SGAConfig
from rlsnac.sims.registry import engine_field
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import resolved_config
from rlsnac.training.run_stats import velocity_stats
from rlsnac.training.trainer import train

#: (label, algo, learner config) per row: the defaults, each departure off in turn (the
#: paper's beta alone, then with its bound), all off, the decaying step (off by default)
#: on, nac-robust's first defaults (before departures 3-7 were on: the paper's policy
#: class, lambda = 0.9, beta 0.99, bound 100) and the paper's learner for reference.
_PAPER_RLS = dict(beta=0.99, bound=100.0)
_ALL_OFF = dict(reg=0.0, rbf=0, policy_rbf=0, max_step=0.0, solve_every=1, **_PAPER_RLS)
ROWS = [
    ("nac-robust, defaults", "nac-robust", RobustNACConfig()),
    ("  reg = 0 (the paper's forgetting)", "nac-robust", RobustNACConfig(reg=0.0)),
    ("  rbf = 0 (the paper's φ(s) = s)", "nac-robust", RobustNACConfig(rbf=0)),
    ("  policy_rbf = 0 (the paper's policy, θ 2 × 3)", "nac-robust", RobustNACConfig(policy_rbf=0)),
    ("  max_step = 0 (the paper's uncapped step)", "nac-robust", RobustNACConfig(max_step=0.0)),
    ("  solve_every = 1 (the critic solved every step)", "nac-robust",
     RobustNACConfig(solve_every=1)),
    ("  beta = 0.99 (the paper's memory)", "nac-robust", RobustNACConfig(beta=0.99)),
    ("  beta = 0.99, bound = 100 (the paper's memory and bound)", "nac-robust",
     RobustNACConfig(**_PAPER_RLS)),
    ("  all off (the paper's algorithm at λ = 1, α = 1e-3)", "nac-robust",
     RobustNACConfig(**_ALL_OFF)),
    ("  alpha_tau = 50000 (decaying step on)", "nac-robust", RobustNACConfig(alpha_tau=50_000.0)),
    ("nac-robust, its first defaults (λ = 0.9, θ 2 × 3, only reg and rbf on)", "nac-robust",
     RobustNACConfig(lam=0.9, policy_rbf=0, max_step=0.0, solve_every=1, **_PAPER_RLS)),
    ("nac, the paper's parameters", "nac", NACConfig()),
]  # fmt: skip

#: (label, sim, trials, steps, learner overrides, workers) per column.
COLUMNS = [
    ("kinematic 10×20k", "kinematic", 10, 20_000, {}, 1),
    ("kinematic 10×20k, λ = 0.5", "kinematic", 10, 20_000, {"lam": 0.5}, 1),
    ("kinematic 10×100k", "kinematic", 10, 100_000, {}, 1),
    ("kinematic 4×1M, λ = 0, α = 1e-3", "kinematic", 4, 1_000_000, {"lam": 0.0, "alpha": 1e-3}, 1),
    ("MuJoCo 4×20k", "mujoco", 4, 20_000, {}, 2),
]


def run_cell(algo: str, learner, sim: str, trials: int, steps: int, overrides: dict,
             workers: int, seed: int = 0) -> dict:  # fmt: skip
    """One experiment; the final-velocity statistics, the first stop and the wall time."""
    config = TrainConfig(
        sim=sim, algo=algo, trials=trials, steps=steps, seed=seed,
        learner=dataclasses.replace(learner, **overrides),
    )  # fmt: skip
    t0 = time.perf_counter()
    res = train(config, workers=workers)
    st = velocity_stats(res.rewards, config.window)
    ok = [v for v in st["per_trial"] if v is not None]
    return {
        "sim": sim, "mean": st["mean"], "std": st["std"], "min": min(ok) if ok else None,
        "trials_ok": st["trials_ok"], "trials": trials,
        "first_stop": min((e["step"] for e in res.events), default=None),
        "wall_s": time.perf_counter() - t0, "limit": known_limit(sim),
    }  # fmt: skip


def ablation(columns=None, rows=None, progress=print) -> list[dict]:
    """Every row x column; one dict per row: label, algo, learner, cells {column: cell}."""
    out = []
    for label, algo, learner in rows or ROWS:
        cells = {}
        for col, sim, trials, steps, overrides, workers in columns or COLUMNS:
            over = {k: v for k, v in overrides.items() if hasattr(learner, k)}
            cells[col] = run_cell(algo, learner, sim, trials, steps, over, workers)
            if progress:
                progress(f"ablation: {label.strip()} | {col}: {format_cell(cells[col])}")
        out.append(
            {"label": label, "algo": algo, "learner": dataclasses.asdict(learner), "cells": cells}
        )
    return out


def format_cell(c: dict) -> str:
    if c["mean"] is None:
        return f"all {c['trials']} stopped (first at step {c['first_stop']})"
    std = "" if c["std"] is None else f" ± {c['std']:.3f}"
    text = f"{c['mean']:.3f}{std} (worst {c['min']:.3f})"
    if c["trials_ok"] < c["trials"]:
        text += f", {c['trials'] - c['trials_ok']}/{c['trials']} stopped"
    return text


def write_ablation(rows: list[dict], stem: str | Path, meta: dict | None = None) -> None:
    """`stem`.md (the table) and `stem`.json (rows with every cell's numbers, and meta)."""
    cols = list(rows[0]["cells"])
    lines = ["| learner | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for r in rows:
        cells = [format_cell(r["cells"][c]) for c in cols]
        lines.append(f"| {r['label'].strip()} | " + " | ".join(cells) + " |")
    stem = Path(stem)
    write_bytes_atomic(Path(f"{stem}.md"), ("\n".join(lines) + "\n").encode())
    write_results(Path(f"{stem}.json"), {"meta": meta or {}, "rows": rows})


def fig1_robust(sim: str, out_dir: str | Path, *, trials: int = 10, steps: int = 20_000,
                seed: int = 0, smooth: int = 500, workers: int | None = None,
                log=None) -> dict:  # fmt: skip
    """Fig. 1 with three learners, each with its defaults: nac (the paper's parameters),
    nac-robust and sga. Writes fig1_robust_<sim>.{npz,json,png}; returns the json's dict."""
    learners = {"nac": NACConfig(), "nac-robust": RobustNACConfig(), "sga": SGAConfig()}
    rewards, configs, wall = {}, {}, {}
    for algo, learner in learners.items():
        configs[algo] = TrainConfig(sim=sim, algo=algo, trials=trials, steps=steps, seed=seed,
                                    learner=learner)  # fmt: skip
        if log is not None:
            log(f"fig1_robust: training {algo}/{sim}, {trials} trials x {steps} steps")
        t0 = time.perf_counter()
        rewards[algo] = train(configs[algo], workers=workers).rewards
        wall[algo] = time.perf_counter() - t0
    stem = Path(out_dir) / f"fig1_robust_{sim}"
    final = {}
    for algo, r in rewards.items():
        st = velocity_stats(r, 1000)
        final[algo] = {k: st[k] for k in ("per_trial", "mean", "std", "trials_ok")}
    meta = {"sim": sim, **engine_field(sim), "smooth": smooth, "limit": known_limit(sim),
            "wall_time_s": wall,
            "configs": {a: resolved_config(c) for a, c in configs.items()},
            "final_velocity": final}  # fmt: skip
    write_npz_atomic(Path(f"{stem}.npz"), **{f"rewards_{a}": r for a, r in rewards.items()})
    write_results(Path(f"{stem}.json"), meta)
    title = f"{sim} crawler: mean of {trials} trials, each learner with its defaults"
    names = {"nac": "RLS-NAC, the paper's parameters (λ = 0.5)",
             "nac-robust": "RLS-NAC robust, its defaults (λ = 1, RBF policy)",
             "sga": "sga"}  # fmt: skip
    curves = {names[a]: r for a, r in rewards.items()}
    plot_fig1(curves, Path(f"{stem}.png"), smooth=smooth, title=title, limit=meta["limit"])
    return meta

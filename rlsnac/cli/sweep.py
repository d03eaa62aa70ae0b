"""`scripts/sweep.py`: final velocity over a grid of learner parameters."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from rlsnac.cli.arguments import (
    Parser,
    add_backend_flags,
    backend_address,
    finite_float,
    nonneg_int,
    note_workers,
    positive_int,
)
from rlsnac.core.errors import UsageError
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.registry import LEARNERS, learner_config
from rlsnac.sims.registry import SIMULATORS
from rlsnac.training.resources import check_fits


def _grid_item(text: str) -> tuple[str, list[float]]:
    name, sep, values = text.partition("=")
    if not sep or not name or not values:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=V1,V2,...")
    # Integer-looking values stay ints (e.g. bins=6,8): int fields refuse floats.
    return name, [int(v) if v.strip().lstrip("-").isdigit() else finite_float(v)
                  for v in values.split(",")]  # fmt: skip


def sweep_main(argv: list[str] | None = None) -> int:
    """`scripts/sweep.py`: RLS-NAC sensitivity to lambda and alpha, or any learner grid."""
    from rlsnac.experiments.fig1 import ALPHAS, LAMBDAS, grid_sweep, sensitivity

    p = Parser(
        prog="sweep.py",
        description="Final velocity over a grid: RLS-NAC lambda x alpha by default, or --grid.",
    )
    p.add_argument(
        "--sim", choices=list(SIMULATORS), default="kinematic", help="simulator (kinematic)"
    )
    p.add_argument("--algo", choices=list(LEARNERS), default="nac", help="learner (nac)")
    p.add_argument("--trials", type=positive_int, default=10, help="trials per grid point (10)")
    p.add_argument("--steps", type=positive_int, default=20_000, help="steps per trial (20000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--lams", type=finite_float, nargs="+", default=LAMBDAS, help="lambda values")
    p.add_argument("--alphas", type=finite_float, nargs="+", default=ALPHAS, help="alpha values")
    p.add_argument(
        "--grid",
        type=_grid_item,
        nargs="+",
        metavar="NAME=V1,V2",
        help="a grid over learner fields instead, e.g. alpha=0.01,0.02 trace=0.9,0.95",
    )
    p.add_argument("--workers", type=positive_int, help="processes (default: all cores)")
    p.add_argument(
        "--fresh",
        action="store_true",
        help="recompute every cell (default: reuse the cells a killed run of the same sweep "
        "left in <out>/<name>.cells/)",
    )
    add_backend_flags(p, "cells")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs") / "sweep",
        help="output folder (runs/sweep/; --out renders regenerates the committed files)",
    )
    p.add_argument("--name", help="file stem (default: sweep_<algo>_<sim>[_<params>])")
    try:
        args = p.parse_args(argv)
        address = backend_address(args)
        if args.name is not None and (not args.name or "/" in args.name):
            raise UsageError(f"--name {args.name!r} must be a plain file stem")
        if args.grid:
            grid = dict(args.grid)
            for name, values in grid.items():
                for v in values:
                    learner_config(args.algo, **{name: v})
        else:
            if args.algo != "nac":
                raise UsageError("the default lambda x alpha grid is for --algo nac; use --grid")
            for lam in args.lams:
                NACConfig(lam=lam)
            for alpha in args.alphas:
                NACConfig(alpha=alpha)
        cells = (
            math.prod(len(v) for v in dict(args.grid).values())
            if args.grid
            else len(args.lams) * len(args.alphas)
        )
        # Each cell is one run in memory (no run directory); up to `workers` at once.
        at_once = min(args.workers or os.cpu_count() or 1, cells)
        check_fits(args.trials * at_once, args.steps, args.sim, None)
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    note_workers(args.workers, min(args.workers or cells, cells),
                 f"one process per grid cell, and there are {cells}")  # fmt: skip
    common = dict(
        sim=args.sim, trials=args.trials, steps=args.steps, seed=args.seed,
        progress=sys.stderr.isatty(), resume=not args.fresh, backend=args.backend,
        address=address, note=lambda line: print(line, file=sys.stderr),
    )  # fmt: skip
    if args.grid:
        stem = args.out / (args.name or f"sweep_{args.algo}_{args.sim}_" + "_".join(grid))
        rows = grid_sweep(stem, algo=args.algo, grid=grid, workers=args.workers, **common)
    else:
        stem = args.out / (args.name or f"sweep_nac_{args.sim}")
        rows = sensitivity(
            stem, lambdas=args.lams, alphas=args.alphas, workers=args.workers, **common
        )
    print(Path(f"{stem}.md").read_text(), end="")
    print(f"({len(rows)} grid points) wrote {stem}.{{md,csv,json}}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-sweep` and `python -m rlsnac.cli.sweep`: `sweep_main`."""
    return sweep_main(argv)


if __name__ == "__main__":
    sys.exit(main())

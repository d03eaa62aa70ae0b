"""`scripts/reproduce_fig1.py`: the paper's Fig. 1, both learners; or a redraw from data."""

from __future__ import annotations

import sys
from pathlib import Path

from rlsnac.cli.arguments import Parser, finite_float, nonneg_int, note_workers, positive_int
from rlsnac.core.errors import UsageError
from rlsnac.learners.nac import NACConfig
from rlsnac.sims.registry import SIMULATORS


def fig1_main(argv: list[str] | None = None) -> int:
    """`scripts/reproduce_fig1.py`: both learners, Fig. 1 PNG + data; or redraw from data."""
    from rlsnac.experiments.fig1 import draw_fig1, reproduce_fig1

    p = Parser(prog="reproduce_fig1.py", description="Reproduce the paper's Fig. 1.")
    p.add_argument(
        "--sim", choices=list(SIMULATORS), default="kinematic", help="simulator (kinematic)"
    )
    p.add_argument("--trials", type=positive_int, default=10, help="trials per learner (10)")
    p.add_argument("--steps", type=positive_int, default=20_000, help="steps per trial (20000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--smooth", type=positive_int, default=500, help="moving-average steps (500)")
    p.add_argument("--lam", type=finite_float, help="RLS-NAC lambda (paper: 0.5)")
    p.add_argument("--workers", type=positive_int, help="processes for MuJoCo trials")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs") / "fig1",
        help="output folder (runs/fig1/; --out renders regenerates the committed files)",
    )
    p.add_argument("--tag", default="", help="suffix for the file names, e.g. _lam0.9")
    p.add_argument("--from-data", type=Path, metavar="NPZ", help="redraw from a saved .npz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        args = p.parse_args(argv)
        if args.from_data is not None:
            print(f"redrew {draw_fig1(args.from_data)}")
            return 0
        nac = NACConfig(lam=args.lam) if args.lam is not None else None
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    if not SIMULATORS[args.sim].compiled_loop:
        note_workers(args.workers, min(args.workers or 1, args.trials),
                     f"at most one process per trial, and there are {args.trials}")  # fmt: skip
    elif args.workers is not None and args.workers > 1:
        note_workers(args.workers, 1, f"{args.sim} runs all trials in one compiled process")
    meta = reproduce_fig1(
        args.sim,
        args.out,
        trials=args.trials,
        steps=args.steps,
        seed=args.seed,
        smooth=args.smooth,
        workers=args.workers,
        nac=nac,
        progress=not args.quiet and sys.stderr.isatty(),
        tag=args.tag,
        log=None if args.quiet else lambda line: print(line, file=sys.stderr, flush=True),
    )
    for algo, fv in meta["final_velocity"].items():
        print(
            f"{algo}/{args.sim}: final velocity {fv['mean']:.3f} ± {fv['std']:.3f} cm/step "
            f"({args.trials} trials, {meta['wall_time_s'][algo]:.1f} s)"
        )
    print(f"wrote {args.out / f'fig1_{args.sim}{args.tag}'}.{{png,npz,json}}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-fig1` and `python -m rlsnac.cli.fig1`: `fig1_main`."""
    return fig1_main(argv)


if __name__ == "__main__":
    sys.exit(main())

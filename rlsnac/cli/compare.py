"""`scripts/compare.py`: every learner on one simulator, a figure and a table; or a redraw."""

from __future__ import annotations

import sys
from pathlib import Path

from rlsnac.cli.arguments import Parser, nonneg_int, positive_int
from rlsnac.core.errors import UsageError
from rlsnac.learners.registry import LEARNERS
from rlsnac.sims.registry import SIMULATORS


def compare_parser() -> Parser:
    """The command's flags (the repository's scripts/compare.py adds `--write-timings`)."""
    from rlsnac.experiments.comparison import LEARNER_SET

    p = Parser(
        prog="compare.py",
        description=f"Train every learner ({', '.join(LEARNERS)}) on one simulator; write a "
        "figure, a table and their data.",
    )
    p.add_argument(
        "--sim", choices=list(SIMULATORS), default="kinematic", help="simulator (kinematic)"
    )
    p.add_argument("--trials", type=positive_int, default=10, help="trials per learner (10)")
    p.add_argument(
        "--sb3-trials", type=positive_int, help="trials for PPO, A2C, DQN (default: --trials)"
    )
    p.add_argument("--steps", type=positive_int, default=100_000, help="steps per trial (100000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--workers", type=positive_int, help="processes (default: all cores)")
    p.add_argument(
        "--learners", nargs="+", metavar="KEY",
        help=f"only these ({', '.join(LEARNER_SET)}); default all",
    )  # fmt: skip
    p.add_argument("--merge", action="store_true", help="keep the other learners of existing files")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs") / "compare",
        help="output folder (runs/compare/; --out renders regenerates the committed files)",
    )
    p.add_argument(
        "--runs", type=Path, metavar="DIR",
        help="each learner's run directory goes to DIR/<learner>/ (default "
        "runs/compare-<sim>); a finished one with the same config is reused, an unfinished "
        "one resumed; 'none' keeps the runs in memory only",
    )  # fmt: skip
    p.add_argument("--from-data", type=Path, metavar="NPZ", help="redraw from a saved .npz")
    p.add_argument(
        "--fig1", nargs="+", type=Path, metavar="NPZ",
        help="draw the Fig. 1-style figure (RLS-NAC paper and robust, SGA, PPO; one panel "
        "per saved comparison) to OUT/fig1_learners.png; no training",
    )  # fmt: skip
    p.add_argument(
        "--regret", nargs="+", type=Path, metavar="NPZ",
        help="draw every learner's cumulative regret (one panel per saved comparison) to "
        "OUT/regret.png; no training",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def compare_main(argv: list[str] | None = None, command: str | None = None) -> int:
    """`scripts/compare.py`; returns the exit status. `command`: the command line that
    continues an interrupted run (default `python scripts/compare.py ARGV`)."""
    from rlsnac.experiments.comparison import LEARNER_SET, compare, draw
    from rlsnac.training.trainer import Interrupted

    p = compare_parser()
    try:
        args = p.parse_args(argv)
        if args.regret is not None:
            from rlsnac.experiments.comparison import draw_regret

            print(f"drew {draw_regret(args.regret, args.out / 'regret.png')}")
            return 0
        if args.fig1 is not None:
            from rlsnac.experiments.comparison import draw_fig1_learners

            print(f"drew {draw_fig1_learners(args.fig1, args.out / 'fig1_learners.png')}")
            return 0
        if args.from_data is not None:
            png, md = draw(args.from_data, args.out)
            print(f"redrew {png} and {md}")
            return 0
        unknown = [k for k in args.learners or [] if k not in LEARNER_SET]
        if unknown:
            raise UsageError(f"--learners {' '.join(unknown)}: not one of {', '.join(LEARNER_SET)}")
        for key in args.learners or list(LEARNER_SET):
            entry = LEARNERS[LEARNER_SET[key][0]]
            try:
                if entry.check_installed is not None:
                    entry.check_installed()
            except ImportError as err:
                print(f"{p.prog}: error: {err}", file=sys.stderr)
                return 1
        runs = args.runs if args.runs is not None else Path("runs") / f"compare-{args.sim}"
        runs = None if str(runs) == "none" else runs
        meta = compare(
            args.sim, args.out, trials=args.trials, sb3_trials=args.sb3_trials,
            steps=args.steps, seed=args.seed, workers=args.workers, learners=args.learners,
            merge=args.merge, runs_dir=runs, progress=not args.quiet and sys.stderr.isatty(),
            log=None if args.quiet else lambda line: print(line, file=sys.stderr, flush=True),
        )  # fmt: skip
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    except Interrupted as stop:
        again = command or "python scripts/compare.py " + " ".join(
            argv if argv is not None else sys.argv[1:]
        )
        where = f"; the runs are in {runs}" if runs is not None else " (--runs none: nothing kept)"
        print(f"{p.prog}: interrupted at step {stop.step} of a learner's run{where}. Continue "
              f"with the same command (finished learners are reused, the interrupted one "
              f"resumes from its checkpoints): {again}", file=sys.stderr)  # fmt: skip
        return 130
    from rlsnac.experiments.comparison import table

    print(table(meta), end="")
    for v in meta["learners"].values():
        if "wall_s_per_100k" in v:
            print(f"{v['label']}: {v['wall_s_per_100k']:.3g} s per 100k trial-steps "
                  f"({v['workers']} worker process(es), {v['run']})")  # fmt: skip
    print(f"wrote {args.out / f'compare_{args.sim}'}.{{png,md,npz,json}} (+ .meta.json)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-compare` and `python -m rlsnac.cli.compare`: `compare_main`."""
    return compare_main(argv)


if __name__ == "__main__":
    sys.exit(main())

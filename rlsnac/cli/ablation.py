"""`scripts/ablation.py`: the robust RLS-NAC with each departure from the paper off in turn."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rlsnac.cli.arguments import Parser, positive_int
from rlsnac.core.errors import UsageError
from rlsnac.sims.registry import SIMULATORS, engine_field


def ablation_main(argv: list[str] | None = None) -> int:
    """Writes runs/ablation/ablation_nac-robust.{md,json} (`--out renders`: the committed
    files; see rlsnac.experiments.ablation)."""
    from rlsnac.experiments import ablation

    p = Parser(
        prog="ablation.py",
        description="Final velocity of nac-robust with each departure off in turn (seed 0).",
    )
    p.add_argument("--mujoco-trials", type=positive_int, default=4, help="MuJoCo trials (4)")
    p.add_argument("--mujoco-steps", type=positive_int, default=20_000, help="MuJoCo steps (20000)")
    p.add_argument("--no-mujoco", action="store_true", help="kinematic columns only")
    p.add_argument("--no-long", action="store_true", help="skip the 4 x 1M-step column")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs") / "ablation",
        help="output folder (runs/ablation/; --out renders regenerates the committed files)",
    )
    p.add_argument("--name", default="ablation_nac-robust", help="file stem")
    p.add_argument(
        "--fig1",
        choices=list(SIMULATORS),
        help="instead: Fig. 1 of nac, nac-robust and sga on this simulator "
        "(OUT/fig1_robust_<sim>.{png,npz,json})",
    )
    p.add_argument("--trials", type=positive_int, default=10, help="--fig1: trials (10)")
    p.add_argument("--steps", type=positive_int, default=20_000, help="--fig1: steps (20000)")
    p.add_argument("--workers", type=positive_int, help="--fig1: processes for MuJoCo")
    try:
        args = p.parse_args(argv)
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    if args.fig1:
        meta = ablation.fig1_robust(
            args.fig1, args.out, trials=args.trials, steps=args.steps, workers=args.workers,
            log=lambda m: print(m, file=sys.stderr, flush=True),
        )  # fmt: skip
        for algo, fv in meta["final_velocity"].items():
            print(f"{algo}: {fv['mean']:.3f} ± {fv['std']:.3f} ({fv['trials_ok']} trials ok)")
        print(f"wrote {args.out / f'fig1_robust_{args.fig1}'}.{{png,npz,json}}")
        return 0
    columns = []
    for col in ablation.COLUMNS:
        label, sim, trials, steps, overrides, workers = col
        # A name switch, one of the few left: the table's MuJoCo column (named in
        # `ablation.COLUMNS`) is the one --no-mujoco/--mujoco-trials/--mujoco-steps size.
        if sim == "mujoco":
            if args.no_mujoco:
                continue
            trials, steps = args.mujoco_trials, args.mujoco_steps
            label = f"MuJoCo {trials}×{steps // 1000}k"
        if steps >= 1_000_000 and args.no_long:
            continue
        columns.append((label, sim, trials, steps, overrides, workers))
    t0 = time.perf_counter()
    rows = ablation.ablation(columns, progress=lambda m: print(m, file=sys.stderr, flush=True))
    stem = args.out / args.name
    meta = {"seed": 0, "window": 1000, **engine_field(*(c[1] for c in columns)),
            "wall_time_s": time.perf_counter() - t0,
            "command": "python scripts/ablation.py " + " ".join(argv or sys.argv[1:])}  # fmt: skip
    ablation.write_ablation(rows, stem, meta)
    print(Path(f"{stem}.md").read_text(), end="")
    print(f"wrote {stem}.{{md,json}}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-ablation` and `python -m rlsnac.cli.ablation`: `ablation_main`."""
    return ablation_main(argv)


if __name__ == "__main__":
    sys.exit(main())

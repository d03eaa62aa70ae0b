"""`scripts/train.py`: train a learner on the crawler, with checkpoints, resume and a video."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rlsnac.cli._args import Parser, UsageError, finite_float, nonneg_int, positive_int
from rlsnac.config import ALGOS, SIMS, NACConfig, SGAConfig, TrainConfig, learner_config

#: CLI flag -> (config field, the algos it belongs to).
_HYPER_FLAGS = {
    "alpha": ("alpha", ("nac", "sga")),
    "beta": ("beta", ("nac",)),
    "gamma": ("gamma", ("nac",)),
    "lam": ("lam", ("nac",)),
    "delta": ("delta", ("nac",)),
    "bound": ("bound", ("nac", "sga")),
    "trace": ("trace", ("sga",)),
    "baseline_rate": ("baseline_rate", ("sga",)),
}


#: Flags that define the experiment: refused together with --resume.
_EXPERIMENT_FLAGS = ("sim", "algo", "trials", "steps", "seed", "no_noise", "window", *_HYPER_FLAGS)


def train_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="train.py",
        description="Train RLS-NAC or SGA on the crawling two-link arm (Park, Kim & Kang 2005).",
    )
    # Experiment flags default to None so that --resume can tell which were given.
    p.add_argument("--sim", choices=SIMS, help="simulator (default kinematic)")
    p.add_argument("--algo", choices=ALGOS, help="learner (default nac = RLS-NAC)")
    p.add_argument("--trials", type=positive_int, help="independent trials (10)")
    p.add_argument("--steps", type=positive_int, help="steps per trial (20000)")
    p.add_argument("--seed", type=nonneg_int, help="root seed (0)")
    p.add_argument("--no-noise", action="store_true", default=None, help="motor noise eps = 0")
    p.add_argument("--window", type=positive_int, help="final-velocity window, steps (1000)")
    p.add_argument(
        "--out", type=Path, default=None, help="run directory (default runs/<time>-<algo>-<sim>)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument(
        "--resume", type=Path, metavar="DIR", help="continue the run in DIR from its checkpoints"
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        help="processes for MuJoCo trials (default: all cores); results do not depend on it",
    )
    p.add_argument(
        "--checkpoint-every",
        type=nonneg_int,
        default=1000,
        help="steps between checkpoints (1000; 0 = only at the end and on Ctrl-C)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--video",
        action="store_true",
        help="at the end, render trial 0's final policy to <out>/video.mp4 (MuJoCo: EGL)",
    )
    p.add_argument(
        "--video-steps", type=positive_int, default=100, help="control steps filmed (100)"
    )
    nac = NACConfig()
    sga = SGAConfig()
    g = p.add_argument_group("RLS-NAC (paper's symbols; defaults are the paper's)")
    g.add_argument(
        "--alpha", type=finite_float, help=f"learning rate (nac {nac.alpha}, sga {sga.alpha})"
    )
    g.add_argument("--beta", type=finite_float, help=f"RLS forgetting factor ({nac.beta})")
    g.add_argument("--gamma", type=finite_float, help=f"discount rate ({nac.gamma})")
    g.add_argument("--lam", type=finite_float, help=f"trace decay lambda ({nac.lam})")
    g.add_argument("--delta", type=finite_float, help=f"M_0 = delta I + ... ({nac.delta})")
    g.add_argument("--bound", type=finite_float, help=f"bound M on |theta_i| ({nac.bound})")
    g = p.add_argument_group("SGA")
    g.add_argument("--trace", type=finite_float, help=f"eligibility trace discount ({sga.trace})")
    g.add_argument(
        "--baseline-rate", type=finite_float, help=f"baseline step size rho ({sga.baseline_rate})"
    )
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    default = TrainConfig()
    algo = args.algo or default.algo
    overrides = {}
    for flag, (name, algos) in _HYPER_FLAGS.items():
        value = getattr(args, flag)
        if value is None:
            continue
        if algo not in algos:
            raise UsageError(
                f"--{flag.replace('_', '-')} applies to --algo {'/'.join(algos)}, not {algo}"
            )
        overrides[name] = value

    def pick(name):
        value = getattr(args, name)
        return getattr(default, name) if value is None else value

    try:
        learner = learner_config(algo, **overrides)
        return TrainConfig(
            sim=pick("sim"),
            algo=algo,
            trials=pick("trials"),
            steps=pick("steps"),
            seed=pick("seed"),
            noise=not args.no_noise,
            window=pick("window"),
            learner=learner,
        )
    except ValueError as err:
        raise UsageError(str(err)) from None


def _default_out(config: TrainConfig) -> Path:
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{config.algo}-{config.sim}"


def _resume_target(args: argparse.Namespace):
    from rlsnac.train import load_config

    given = [f for f in _EXPERIMENT_FLAGS if getattr(args, f) not in (None, False)]
    if given:
        flags = ", ".join("--" + f.replace("_", "-") for f in given)
        raise UsageError(f"{flags} would change the experiment; --resume uses the saved config")
    if args.out is not None and args.out != args.resume:
        raise UsageError(
            f"--out {args.out} differs from --resume {args.resume}; give only --resume"
        )
    if args.overwrite:
        raise UsageError("--overwrite and --resume exclude each other")
    if not args.resume.is_dir():
        raise UsageError(f"--resume {args.resume} is not a directory")
    try:
        return load_config(args.resume), args.resume
    except ValueError as err:
        raise UsageError(f"--resume {args.resume}: {err}") from None


def train_main(argv: list[str] | None = None) -> int:
    """`scripts/train.py`; returns the exit status."""
    from rlsnac.train import Interrupted, holds_run, start_run, train, write_run

    parser = train_parser()
    try:
        args = parser.parse_args(argv)
        if args.resume is not None:
            config, out = _resume_target(args)
        else:
            config = config_from_args(args)
            out = args.out if args.out is not None else _default_out(config)
            if out.exists() and not out.is_dir():
                raise UsageError(f"--out {out} exists and is not a directory")
            if out.is_dir() and holds_run(out) and not args.overwrite:
                raise UsageError(
                    f"--out {out} already holds a run; pass --overwrite, --resume {out}, "
                    "or choose another directory"
                )
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    if config.sim == "mujoco":
        try:  # fail before anything is written if MuJoCo cannot work here
            import rlsnac.crawler  # noqa: F401
        except ImportError as err:
            print(f"{parser.prog}: error: {err}", file=sys.stderr)
            return 1
    if args.resume is not None and (out / "summary.json").exists():
        print(f"{out}: the run is already complete (summary.json exists); nothing to do")
        return 0
    if args.resume is None:
        if args.overwrite and out.is_dir():
            _clear_run(out)
        start_run(config, out)
    progress = not args.quiet and sys.stderr.isatty()
    try:
        result = train(
            config,
            progress=progress,
            workers=args.workers,
            run_dir=out,
            checkpoint_every=args.checkpoint_every,
            resume=args.resume is not None,
        )
    except ImportError as err:  # MuJoCo unusable here (e.g. MUJOCO_GL names a missing backend)
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 1
    except Interrupted as stop:
        print(
            f"{parser.prog}: interrupted at step {stop.step} of {config.steps}; checkpoints are in "
            f"{out / 'checkpoints'}. Resume with: python scripts/train.py --resume {out}",
            file=sys.stderr,
        )
        return 130
    summary = write_run(result, out)
    if summary.get("kernels_compiled"):
        print(
            f"note: numba compiled {summary['kernels_compiled']} kernels for this machine in "
            f"{summary['kernel_warmup_s']:.1f} s (once: later runs load them from its cache)",
            file=sys.stderr,
        )
    mean, std = summary["final_velocity_mean"], summary["final_velocity_std"]
    vel = "n/a" if mean is None else f"{mean:.3f}" + ("" if std is None else f" ± {std:.3f}")
    frac = summary.get("final_velocity_fraction_of_limit")
    frac = "" if frac is None else f" ({100 * frac:.0f}% of the limit)"
    print(
        f"{config.algo}/{config.sim}: final velocity {vel} cm/step{frac} "
        f"({summary['trials_ok']}/{config.trials} trials, last {summary['window']} of "
        f"{config.steps} steps), {summary['wall_time_s']:.1f} s, "
        f"{summary['steps_per_s']:.0f} trial-steps/s -> {out}"
    )
    for ev in summary["events"]:
        print(
            f"  trial {ev['trial']} stopped at step {ev['step']}: {ev['message']}", file=sys.stderr
        )
    if summary["trials_ok"] == 0:
        print(f"{parser.prog}: error: all {config.trials} trials failed", file=sys.stderr)
        return 1
    if args.video:
        video = argparse.Namespace(
            policy=out, gait=None, trial=0, sim=config.sim, steps=args.video_steps,
            out=out / "video.mp4", camera="tracking", width=640, height=480, fps=20,
            frames_per_step=8, seed=config.seed, no_noise=not config.noise, quiet=args.quiet,
        )  # fmt: skip
        try:
            from rlsnac.cli.render import render_video

            print(render_video(video))
        except (RuntimeError, ValueError) as err:  # the training results are kept
            print(f"{parser.prog}: error: video not written: {err}", file=sys.stderr)
            return 1
    return 0


def _clear_run(out: Path) -> None:
    """--overwrite: remove the old run's files (only ours), so no stale checkpoint is resumed."""
    from rlsnac.train import CHECKPOINT_DIR, RESULT_FILES

    for name in RESULT_FILES:
        (out / name).unlink(missing_ok=True)
    ck = out / CHECKPOINT_DIR
    if ck.is_dir():
        for f in [*ck.glob("unit-*.pkl"), ck / "units.json"]:
            f.unlink(missing_ok=True)

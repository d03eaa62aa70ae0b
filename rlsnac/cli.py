"""Command-line entry points; `scripts/*.py` only call these, so tests can run them in-process.

Usage errors print one line on stderr (`<prog>: error: <what is wrong>`) and
exit with status 2, before anything is written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from rlsnac.config import ALGOS, SIMS, NACConfig, SGAConfig, TrainConfig, learner_config


class UsageError(Exception):
    """A bad command line or config value; exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit 2."""

    def error(self, message: str):  # noqa: D401 - argparse's name
        raise UsageError(message)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _nonneg_int(text: str) -> int:
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative; expected an integer >= 0")
    return value


def _positive_int(text: str) -> int:
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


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
    p = _Parser(
        prog="train.py",
        description="Train RLS-NAC or SGA on the crawling two-link arm (Park, Kim & Kang 2005).",
    )
    # Experiment flags default to None so that --resume can tell which were given.
    p.add_argument("--sim", choices=SIMS, help="simulator (default kinematic)")
    p.add_argument("--algo", choices=ALGOS, help="learner (default nac = RLS-NAC)")
    p.add_argument("--trials", type=_positive_int, help="independent trials (10)")
    p.add_argument("--steps", type=_positive_int, help="steps per trial (20000)")
    p.add_argument("--seed", type=_nonneg_int, help="root seed (0)")
    p.add_argument("--no-noise", action="store_true", default=None, help="motor noise eps = 0")
    p.add_argument("--window", type=_positive_int, help="final-velocity window, steps (1000)")
    p.add_argument(
        "--out", type=Path, default=None, help="run directory (default runs/<time>-<algo>-<sim>)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument(
        "--resume", type=Path, metavar="DIR", help="continue the run in DIR from its checkpoints"
    )
    p.add_argument(
        "--workers",
        type=_positive_int,
        help="processes for MuJoCo trials (default: all cores); results do not depend on it",
    )
    p.add_argument(
        "--checkpoint-every",
        type=_nonneg_int,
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
        "--video-steps", type=_positive_int, default=100, help="control steps filmed (100)"
    )
    nac = NACConfig()
    sga = SGAConfig()
    g = p.add_argument_group("RLS-NAC (paper's symbols; defaults are the paper's)")
    g.add_argument(
        "--alpha", type=_finite_float, help=f"learning rate (nac {nac.alpha}, sga {sga.alpha})"
    )
    g.add_argument("--beta", type=_finite_float, help=f"RLS forgetting factor ({nac.beta})")
    g.add_argument("--gamma", type=_finite_float, help=f"discount rate ({nac.gamma})")
    g.add_argument("--lam", type=_finite_float, help=f"trace decay lambda ({nac.lam})")
    g.add_argument("--delta", type=_finite_float, help=f"M_0 = delta I + ... ({nac.delta})")
    g.add_argument("--bound", type=_finite_float, help=f"bound M on |theta_i| ({nac.bound})")
    g = p.add_argument_group("SGA")
    g.add_argument("--trace", type=_finite_float, help=f"eligibility trace discount ({sga.trace})")
    g.add_argument(
        "--baseline-rate", type=_finite_float, help=f"baseline step size rho ({sga.baseline_rate})"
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


def fig1_main(argv: list[str] | None = None) -> int:
    """`scripts/reproduce_fig1.py`: both learners, Fig. 1 PNG + data; or redraw from data."""
    from rlsnac.experiments import draw_fig1, reproduce_fig1

    p = _Parser(prog="reproduce_fig1.py", description="Reproduce the paper's Fig. 1.")
    p.add_argument("--sim", choices=SIMS, default="kinematic", help="simulator (kinematic)")
    p.add_argument("--trials", type=_positive_int, default=10, help="trials per learner (10)")
    p.add_argument("--steps", type=_positive_int, default=20_000, help="steps per trial (20000)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--smooth", type=_positive_int, default=500, help="moving-average steps (500)")
    p.add_argument("--lam", type=_finite_float, help="RLS-NAC lambda (paper: 0.5)")
    p.add_argument("--workers", type=_positive_int, help="processes for MuJoCo trials")
    p.add_argument("--out", type=Path, default=Path("renders"), help="output folder (renders/)")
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
    )
    for algo, fv in meta["final_velocity"].items():
        print(
            f"{algo}/{args.sim}: final velocity {fv['mean']:.3f} ± {fv['std']:.3f} cm/step "
            f"({args.trials} trials, {meta['wall_time_s'][algo]:.1f} s)"
        )
    print(f"wrote {args.out / f'fig1_{args.sim}{args.tag}'}.{{png,npz,json}}")
    return 0


def _grid_item(text: str) -> tuple[str, list[float]]:
    name, sep, values = text.partition("=")
    if not sep or not name or not values:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=V1,V2,...")
    return name, [_finite_float(v) for v in values.split(",")]


def sweep_main(argv: list[str] | None = None) -> int:
    """`scripts/sweep.py`: RLS-NAC sensitivity to lambda and alpha, or any learner grid."""
    from rlsnac.experiments import ALPHAS, LAMBDAS, grid_sweep, sensitivity

    p = _Parser(
        prog="sweep.py",
        description="Final velocity over a grid: RLS-NAC lambda x alpha by default, or --grid.",
    )
    p.add_argument("--sim", choices=SIMS, default="kinematic", help="simulator (kinematic)")
    p.add_argument("--algo", choices=ALGOS, default="nac", help="learner (nac)")
    p.add_argument("--trials", type=_positive_int, default=10, help="trials per grid point (10)")
    p.add_argument("--steps", type=_positive_int, default=20_000, help="steps per trial (20000)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--lams", type=_finite_float, nargs="+", default=LAMBDAS, help="lambda values")
    p.add_argument("--alphas", type=_finite_float, nargs="+", default=ALPHAS, help="alpha values")
    p.add_argument(
        "--grid",
        type=_grid_item,
        nargs="+",
        metavar="NAME=V1,V2",
        help="a grid over learner fields instead, e.g. alpha=0.01,0.02 trace=0.9,0.95",
    )
    p.add_argument("--workers", type=_positive_int, help="processes (default: all cores)")
    p.add_argument("--out", type=Path, default=Path("renders"), help="output folder (renders/)")
    p.add_argument("--name", help="file stem (default: sweep_<algo>_<sim>[_<params>])")
    try:
        args = p.parse_args(argv)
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
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    common = dict(sim=args.sim, trials=args.trials, steps=args.steps, seed=args.seed)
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


def render_main(argv: list[str] | None = None) -> int:
    """`scripts/render.py`: a trained policy or a scripted gait to .mp4/.gif."""
    p = _Parser(prog="render.py", description="Record the crawler's gait to a video.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=Path, metavar="RUN_DIR", help="a scripts/train.py run")
    src.add_argument("--gait", choices=("crawl", "random"), help="a scripted gait instead")
    p.add_argument("--trial", type=_nonneg_int, default=0, help="which trial's policy (0)")
    p.add_argument("--sim", choices=SIMS, help="simulator (default: the run's, or mujoco)")
    p.add_argument("--steps", type=_positive_int, default=60, help="control steps (60)")
    p.add_argument("--out", type=Path, required=True, help="output .mp4 or .gif")
    p.add_argument("--camera", choices=("tracking", "fixed"), default="tracking")
    p.add_argument("--width", type=_positive_int, default=640, help="pixels (640)")
    p.add_argument("--height", type=_positive_int, default=480, help="pixels (480)")
    p.add_argument("--fps", type=_positive_int, default=20, help="frames per second of video (20)")
    p.add_argument(
        "--frames-per-step", type=_positive_int, default=8, help="frames per control step (8)"
    )
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed for noise and policy (0)")
    p.add_argument("--no-noise", action="store_true", help="motor noise eps = 0")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        args = p.parse_args(argv)
        summary = render_video(args)
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    except (RuntimeError, ImportError) as err:  # RenderError, PhysicsFailure, no GL backend
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 1
    print(summary)
    return 0


def render_video(args: argparse.Namespace) -> str:
    from rlsnac import render
    from rlsnac.train import load_policy

    out = render.check_video_path(args.out)
    if args.out.suffix.lower() == ".mp4" and (args.width % 2 or args.height % 2):
        raise UsageError(f"--width {args.width} --height {args.height}: H.264 needs even sizes")
    if args.policy is not None:
        theta = load_policy(args.policy, args.trial)
        with np.load(args.policy / "policy.npz") as f:
            run_sim = str(f["sim"])
        act = render.policy_actions(theta, seed=args.seed)
        sim = args.sim or run_sim
        what = f"policy {args.policy} trial {args.trial} (trained on {run_sim})"
    else:
        act = render.gait_actions(args.gait, seed=args.seed)
        sim = args.sim or "mujoco"
        what = f"gait {args.gait}"
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=args.steps, desc=f"rendering {out.name}", unit="step", file=sys.stderr)
    travelled = [0.0]

    def on_step(t: int, reward: float) -> None:
        travelled[0] += reward
        if bar is not None:
            bar.update(1)

    common = dict(
        width=args.width, height=args.height, frames_per_step=args.frames_per_step, on_step=on_step
    )
    try:
        if sim == "mujoco":
            from rlsnac.crawler import load

            render.check_gl()
            env = load(args.seed, noise=not args.no_noise)
            frames = render.mujoco_frames(env, act, args.steps, camera=args.camera, **common)
        else:
            frames = render.kinematic_frames(
                act, args.steps, seed=args.seed, noise=not args.no_noise, **common
            )
        n = render.write_video(frames, out, fps=args.fps)
    finally:
        if bar is not None:
            bar.close()
    return (
        f"{what} on {sim}: {args.steps} steps, {n} frames {args.width}x{args.height} -> {out} "
        f"(travelled {travelled[0]:.1f} cm, {travelled[0] / args.steps:.2f} cm/step)"
    )


def benchmark_main(argv: list[str] | None = None) -> int:
    """`scripts/benchmark.py`: the speed table (and --json)."""
    from rlsnac.benchmark import format_table, run
    from rlsnac.io import write_json_atomic

    p = _Parser(prog="benchmark.py", description="Speed of the simulators, learners and renderer.")
    p.add_argument("--quick", action="store_true", help="short measurements (a smoke test)")
    p.add_argument("--full", action="store_true", help="also time full Fig. 1 reproductions")
    p.add_argument("--repeats", type=_positive_int, default=3, help="repeats per figure (3)")
    p.add_argument("--json", type=Path, help="also write the results here")
    try:
        args = p.parse_args(argv)
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    result = run(quick=args.quick, full=args.full, repeats=args.repeats)
    print(format_table(result))
    if args.json is not None:
        write_json_atomic(args.json, result)
    return 0

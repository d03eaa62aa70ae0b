"""`scripts/train.py`: train a learner on the crawler, with checkpoints, resume and a video.

Presets name whole experiments; any flag given explicitly overrides the preset's value:

    --preset demo    RLS-NAC with lambda = 0.9 (the paper's other parameters) on MuJoCo,
                     2 trials x 12,000 steps, then a video of the best trial's gait.
                     lambda = 0.9 because the paper's 0.5 mostly freezes in MuJoCo
                     (docs/reproduction.md); about a minute on 2 cores.
    --preset paper   the paper's exact setting: RLS-NAC with its Section 3 parameters,
                     10 trials x 20,000 steps (on --sim, kinematic by default).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from rlsnac.cli._args import (
    Parser,
    add_backend_flags,
    backend_address,
    nonneg_float,
    nonneg_int,
    positive_int,
)
from rlsnac.cli._fields import add_learner_flags, hyper_flags
from rlsnac.cli._watch import add_watch_flags, check_watch_args, start_watcher
from rlsnac.core.errors import UsageError
from rlsnac.learners.registry import LEARNERS, learner_config
from rlsnac.sims.registry import SIMULATORS
from rlsnac.training.run_config import TrainConfig

#: name -> (flag values it sets, one line saying what it is).
PRESETS: dict[str, tuple[dict, str]] = {
    "demo": (
        {"sim": "mujoco", "algo": "nac", "lam": 0.9, "trials": 2, "steps": 12_000, "video": True,
         "video_trial": "best", "video_steps": 40},
        "RLS-NAC, lambda = 0.9, MuJoCo, 2 trials x 12,000 steps, then a video of the best trial",
    ),
    "paper": (
        {"algo": "nac", "trials": 10, "steps": 20_000},
        "RLS-NAC with the paper's parameters (alpha 3e-4, beta 0.99, gamma 0.99, lambda 0.5, "
        "delta 10, M 100), 10 trials x 20,000 steps",
    ),
}  # fmt: skip

#: Default wall time between checkpoints: a checkpoint costs O(new steps), so this only
#: bounds the work a kill loses; 20 s keeps the cost negligible on both simulators
#: (docs/scale.md, Checkpoint cost).
CHECKPOINT_SECONDS = 20.0

#: Flags that define the experiment: refused together with --resume.
_RUN_FLAGS = ("sim", "algo", "trials", "steps", "seed", "no_noise", "window", "preset")


def _experiment_flags() -> tuple[str, ...]:
    return (*_RUN_FLAGS, *hyper_flags())


def train_parser() -> Parser:
    p = Parser(
        prog="train.py",
        description="Train a learner (RLS-NAC, SGA, ...) on the crawling two-link arm "
        "(Park, Kim & Kang 2005).",
        epilog="presets: " + "; ".join(f"{name}: {text}" for name, (_, text) in PRESETS.items()),
    )
    # Experiment flags default to None so that --resume and --preset can tell which were given.
    p.add_argument("--preset", choices=list(PRESETS), help="a named experiment (see below)")
    p.add_argument("--sim", choices=list(SIMULATORS), help="simulator (default kinematic)")
    p.add_argument("--algo", choices=list(LEARNERS), help="learner (default nac = RLS-NAC)")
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
        default=0,
        help="steps between checkpoints (default 0: every --checkpoint-seconds instead)",
    )
    p.add_argument(
        "--checkpoint-seconds",
        type=nonneg_float,
        default=None,
        help=f"wall time between checkpoints ({CHECKPOINT_SECONDS:g}; 0 with --checkpoint-every "
        "0 = only at the end and on Ctrl-C); results never depend on it",
    )
    p.add_argument(
        "--max-restarts",
        type=nonneg_int,
        default=None,
        help="restarts of the worker pool after a worker process died (3); each unit "
        "continues from its last checkpoint, results unchanged",
    )
    add_backend_flags(p, "trials")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--tensorboard",
        metavar="DIR",
        default=None,
        help="TensorBoard logs in DIR, one run per trial: the velocity and reward (every "
        "learner, written at the end) and SB3's own scalars (live); results never depend "
        "on it (pip install -e '.[tensorboard]')",
    )
    p.add_argument(
        "--video",
        action="store_true",
        default=None,
        help="at the end, film a trial's final policy to <out>/video.mp4 (MuJoCo: EGL)",
    )
    p.add_argument(
        "--video-steps", type=positive_int, default=None, help="control steps filmed (100)"
    )
    p.add_argument(
        "--video-trial",
        default=None,
        help="which trial to film: a number, or 'best' (highest final velocity); default 0",
    )
    add_watch_flags(p, trial=True, delay=0.0)
    add_learner_flags(p)
    return p


def _apply_preset(args: argparse.Namespace) -> None:
    """Fills the flags the preset sets and the user did not give."""
    if args.preset is None:
        return
    values, _ = PRESETS[args.preset]
    for name, value in values.items():
        if getattr(args, name) is None:
            setattr(args, name, value)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    default = TrainConfig()
    algo = args.algo or default.algo
    overrides = {}
    for flag, algos in hyper_flags().items():
        value = getattr(args, flag)
        if value is None:
            continue
        if algo not in algos:
            raise UsageError(
                f"--{flag.replace('_', '-')} applies to --algo {'/'.join(algos)}, not {algo}"
            )
        overrides[flag] = value

    def pick(name):
        value = getattr(args, name)
        return getattr(default, name) if value is None else value

    try:
        return TrainConfig(
            sim=pick("sim"),
            algo=algo,
            trials=pick("trials"),
            steps=pick("steps"),
            seed=pick("seed"),
            noise=not args.no_noise,
            window=pick("window"),
            learner=learner_config(algo, **overrides),
        )
    except ValueError as err:
        raise UsageError(str(err)) from None


def _default_out(config: TrainConfig, preset: str | None) -> Path:
    name = preset or f"{config.algo}-{config.sim}"
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"


def _resume_target(args: argparse.Namespace):
    from rlsnac.training.run_dir import load_config

    given = [f for f in _experiment_flags() if getattr(args, f) not in (None, False)]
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
        config = load_config(args.resume)
    except ValueError as err:
        raise UsageError(f"--resume {args.resume}: {err}") from None
    return config, args.resume


def _video_trial(text: str | None, trials: int) -> int | str:
    if text is None or text == "best":
        return 0 if text is None else "best"
    try:
        k = int(text)
    except ValueError:
        raise UsageError(f"--video-trial {text!r} is not a trial number or 'best'") from None
    if not 0 <= k < trials:
        raise UsageError(f"--video-trial {k} is outside 0..{trials - 1}")
    return k


def _parse(parser: Parser, argv: list[str] | None):
    """(args, config, out) or UsageError; nothing is written."""
    from rlsnac.training.run_dir import holds_run

    args = parser.parse_args(argv)
    args.address = backend_address(args)
    if args.resume is not None:
        config, out = _resume_target(args)
    else:
        _apply_preset(args)
        config = config_from_args(args)
        out = args.out if args.out is not None else _default_out(config, args.preset)
        # Without --out, train_main creates the directory exclusively (another name if taken).
        if args.out is not None and out.exists() and not out.is_dir():
            raise UsageError(f"--out {out} exists and is not a directory")
        if args.out is not None and out.is_dir() and holds_run(out) and not args.overwrite:
            raise UsageError(
                f"--out {out} already holds a run; pass --overwrite, --resume {out}, "
                "or choose another directory"
            )
    args.video_trial = _video_trial(args.video_trial, config.trials)
    check_watch_args(args, config.trials, delay=0.0)
    _resolve_checkpoint_flags(args, config)
    from rlsnac.training.resources import check_fits

    kept = 0
    if args.resume is not None:  # what the run directory already holds is not needed again
        kept = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    check_fits(config.trials, config.steps, config.sim, out, already_written=kept,
               streamed=LEARNERS[config.algo].streams_rewards)  # fmt: skip
    return args, config, out


def _resolve_checkpoint_flags(args: argparse.Namespace, config: TrainConfig) -> None:
    """Fills in the checkpoint flags' defaults; a whole-trial learner (SB3) refuses
    --max-restarts, which it would ignore (none is silently ignored)."""
    if not LEARNERS[config.algo].restartable:
        if args.max_restarts:
            raise UsageError(
                f"--max-restarts does not apply to --algo {config.algo}: a failed trial is not "
                "restarted (it owns its env loop); resume the run from its checkpoints"
            )
        args.max_restarts = 0
    if args.checkpoint_seconds is None:
        args.checkpoint_seconds = CHECKPOINT_SECONDS
    if args.max_restarts is None:
        args.max_restarts = 3


def _workers_note(args: argparse.Namespace, config: TrainConfig) -> None:
    """Says so when the run will not use the --workers that was asked for."""
    from rlsnac.training.trainer import units_for

    if args.workers is None:
        return
    used = len(units_for(config, args.workers))
    if used < args.workers:
        why = (
            f"{config.sim} runs all trials in one compiled process"
            if SIMULATORS[config.sim].compiled_loop
            else f"at most one process per trial, and there are {config.trials}"
        )
        print(f"note: --workers {args.workers} reduced to {used}: {why}", file=sys.stderr)
    cores = os.cpu_count() or 1
    if used > cores:
        print(
            f"note: --workers {used} is more than this machine's {cores} cores; "
            "the processes will share them (results are the same)",
            file=sys.stderr,
        )


def _preflight(prog: str, args, config: TrainConfig) -> int:
    """Fails (exit 1) before anything is written if MuJoCo, the video or the learner's
    libraries (Stable-Baselines3) cannot work here."""
    check_installed = LEARNERS[config.algo].check_installed
    try:
        if check_installed is not None:
            check_installed()
    except ImportError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    sim = SIMULATORS[config.sim]
    if args.video and sim.frames is None:
        print(f"{prog}: error: --video: sim={config.sim!r} cannot be filmed (its registry "
              "entry has no frames)", file=sys.stderr)  # fmt: skip
        return 1
    try:
        if sim.check_installed is not None:
            sim.check_installed()
        if args.video and sim.needs_gl:
            from rlsnac.sims.mujoco_camera import check_gl

            check_gl()
    except (ImportError, RuntimeError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    return 0


def train_main(argv: list[str] | None = None) -> int:
    """`scripts/train.py`; returns the exit status."""
    from rlsnac.training.run_dir import create_unique, start_run

    parser = train_parser()
    try:
        args, config, out = _parse(parser, argv)
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    if _preflight(parser.prog, args, config):
        return 1
    if args.tensorboard is not None:
        from rlsnac.training.tensorboard_logs import check_log_dir

        try:
            check_log_dir(args.tensorboard)
        except ImportError as err:
            print(f"{parser.prog}: error: {err}", file=sys.stderr)
            return 1
        except UsageError as err:
            print(f"{parser.prog}: error: {err}", file=sys.stderr)
            return 2
    if args.resume is not None and (out / "summary.json").exists():
        print(f"{out}: the run is already complete (summary.json exists); nothing to do")
        return 0
    if args.preset is not None:
        print(f"preset {args.preset}: {PRESETS[args.preset][1]}", file=sys.stderr)
    _workers_note(args, config)
    progress = not args.quiet and sys.stderr.isatty()
    watcher, code = _start_watch(parser.prog, args, config)  # before anything is written
    if code:
        return code
    try:
        if args.resume is None:
            if args.out is None:  # runs/<time>-<name>, or -2, -3, ... if another run has it
                out = create_unique(out)
            elif args.overwrite and out.is_dir():
                _clear_run(out)
            start_run(config, out)
        try:
            return _train_and_report(parser.prog, args, config, out, progress, watcher)
        finally:
            if watcher is not None:
                watcher.close()
    except OSError as err:  # a full disk, an I/O error, a read-only directory
        resumable = (out / "checkpoints").is_dir()
        then = (
            f"the checkpoints in {out / 'checkpoints'} are intact; after fixing it: "
            f"{_resume_command(args, out)}"
            if resumable
            else "start the run again after fixing it"
        )
        print(
            f"{parser.prog}: error: cannot write {err.filename}: {err.strerror}; {then}",
            file=sys.stderr,
        )
        return 1


def _start_watch(prog: str, args, config: TrainConfig):
    """--watch: (the started `rlsnac.training.watch.Watcher`, 0), (None, 0) without it, or
    (None, 1) after a one-line error."""
    if args.watch is None:
        return None, 0
    from rlsnac.training.watch import Watcher

    return start_watcher(prog, Watcher(
        config.sim, config.algo, config.trials, config.steps, trial=args.watch_trial,
        delay=args.watch_delay, host=args.watch_host, port=args.watch, noise=config.noise,
    ))  # fmt: skip


def _train_and_report(prog: str, args, config: TrainConfig, out: Path, progress: bool,
                      watcher=None) -> int:  # fmt: skip
    """train() and the run's files; OSError when a write fails."""
    from rlsnac.training.backend_common import WorkerFailed
    from rlsnac.training.checkpoints import CheckpointError
    from rlsnac.training.trainer import Interrupted, train

    try:
        result = train(
            config,
            progress=progress,
            workers=args.workers,
            run_dir=out,
            checkpoint_every=args.checkpoint_every,
            checkpoint_seconds=args.checkpoint_seconds,
            resume=args.resume is not None,
            max_restarts=args.max_restarts,
            backend=args.backend,
            address=args.address,
            tensorboard=args.tensorboard,
            watch=None if watcher is None else watcher.spec,
        )
    except KeyboardInterrupt:  # --backend ray: the tasks were cancelled, checkpoints kept
        print(
            f"{prog}: interrupted; checkpoints are in {out / 'checkpoints'}. "
            f"Resume with: {_resume_command(args, out)}",
            file=sys.stderr,
        )
        return 130
    except CheckpointError as err:
        print(f"{prog}: error: --resume {out}: {err}", file=sys.stderr)
        return 2
    except WorkerFailed as err:
        print(
            f"{prog}: error: {err}; gave up after --max-restarts {args.max_restarts}. "
            f"Checkpoints are kept in {out / 'checkpoints'}. "
            f"Resume with: {_resume_command(args, out)}",
            file=sys.stderr,
        )
        return 1
    except ImportError as err:  # MuJoCo unusable here (e.g. MUJOCO_GL names a missing backend)
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except Interrupted as stop:
        print(
            f"{prog}: interrupted at step {stop.step} of {config.steps}; checkpoints are in "
            f"{out / 'checkpoints'}. Resume with: {_resume_command(args, out)}",
            file=sys.stderr,
        )
        return 130
    return _report(prog, args, config, result, out)


def _resume_command(args, out: Path) -> str:
    """The command that continues this run, on the backend (and cluster) it used."""
    line = f"python scripts/train.py --resume {out}"
    if args.backend == "ray":
        line += " --backend ray" + (f" --address {args.address}" if args.address else "")
    return line


def _report(prog: str, args, config: TrainConfig, result, out: Path) -> int:
    """Writes the run's files, prints the summary line, films the video if asked."""
    from rlsnac.training.run_dir import write_run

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
    if args.tensorboard is not None:
        print(f"tensorboard: a run per trial in {args.tensorboard} "
              f"(tensorboard --logdir {args.tensorboard})")  # fmt: skip
    for ev in summary["events"]:
        print(
            f"  trial {ev['trial']} stopped at step {ev['step']}: {ev['message']}", file=sys.stderr
        )
    if summary["trials_ok"] == 0:
        print(f"{prog}: error: all {config.trials} trials failed", file=sys.stderr)
        return 1
    if args.video:
        return _film(prog, args, config, summary, out)
    return 0


def _film(prog: str, args, config: TrainConfig, summary: dict, out: Path) -> int:
    from rlsnac.experiments import videos

    trial = args.video_trial
    if trial == "best":
        finals = [(v, k) for k, v in enumerate(summary["final_velocity"]) if v is not None]
        trial = max(finals)[1]
    try:
        line = videos.film(
            out / "video.mp4", policy_run=out, trial=trial, sim=config.sim,
            steps=args.video_steps or 100, seed=config.seed, noise=config.noise,
            progress=not args.quiet and sys.stderr.isatty(),
        )  # fmt: skip
    except (RuntimeError, ValueError) as err:  # the training results are kept
        print(f"{prog}: error: video not written: {err}", file=sys.stderr)
        return 1
    print(f"video: {line}")
    return 0


def _clear_run(out: Path) -> None:
    """--overwrite: remove the old run's files (only ours), so no stale checkpoint is resumed."""
    from rlsnac.training.checkpoints import CHECKPOINT_DIR
    from rlsnac.training.run_dir import RESULT_FILES

    for name in RESULT_FILES:
        (out / name).unlink(missing_ok=True)
    for f in (out / "video.mp4", *out.glob("policy-*.zip")):
        f.unlink(missing_ok=True)
    ck = out / CHECKPOINT_DIR
    if ck.is_dir():
        for f in [*ck.glob("unit-*.pkl"), ck / "units.json"]:
            f.unlink(missing_ok=True)
        for unit in ck.glob("unit-*"):
            if unit.is_dir():
                for f in [*unit.glob("state-*.npz*"), *unit.glob("rewards-*.npy"),
                          *unit.glob("sb3-*")]:  # fmt: skip
                    f.unlink(missing_ok=True)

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
import dataclasses
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rlsnac.cli._fields import add_learner_flags, foreign_flag, hyper_flags, learner_fields
from rlsnac.cli._watch import WatchRequest, add_watch_flags, start_watcher, watch_request
from rlsnac.cli.arguments import (
    Parser,
    add_backend_flags,
    backend_address,
    nonneg_float,
    nonneg_int,
    positive_int,
)
from rlsnac.core.errors import UsageError
from rlsnac.learners.registry import LEARNERS, learner_config
from rlsnac.sims.registry import SIMULATORS
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_options import MAX_RESTARTS, RunOptions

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
#: (docs/howto-runs.md, checkpoints). (The library's `RunOptions` default is 0: no
#: checkpoint before the end, for a run that did not ask for a run directory.)
CHECKPOINT_SECONDS = 20.0
#: Control steps filmed by --video.
VIDEO_STEPS = 100
#: --watch-delay's default: training speed.
WATCH_DELAY = 0.0
#: The experiment's and the run's defaults, which the flags and their help texts show.
_DEFAULT = TrainConfig()
_RUN_DEFAULT = RunOptions()

#: Flags that define the experiment: refused together with --resume.
_RUN_FLAGS = ("sim", "algo", "trials", "steps", "seed", "no_noise", "window", "preset")


def _experiment_flags() -> tuple[str, ...]:
    return (*_RUN_FLAGS, *hyper_flags())


def train_parser(algo: str | None = _DEFAULT.algo) -> Parser:
    """The parser of a command line for `algo`: its learner flags are `algo`'s (None:
    every learner's, for --resume, which refuses them all)."""
    p = Parser(
        prog="train.py",
        description="Train a learner (RLS-NAC, SGA, ...) on the crawling two-link arm "
        "(Park, Kim & Kang 2005). The learner flags listed are those of --algo (default "
        f"{_DEFAULT.algo}): train.py --algo NAME --help lists NAME's.",
        epilog="presets: " + "; ".join(f"{name}: {text}" for name, (_, text) in PRESETS.items()),
    )
    # Experiment flags default to None so that --resume and --preset can tell which were given.
    p.add_argument("--preset", choices=list(PRESETS), help="a named experiment (see below)")
    p.add_argument("--sim", choices=list(SIMULATORS), help=f"simulator (default {_DEFAULT.sim})")
    p.add_argument("--algo", choices=list(LEARNERS),
                   help=f"learner (default {_DEFAULT.algo} = RLS-NAC)")  # fmt: skip
    p.add_argument("--trials", type=positive_int, help=f"independent trials ({_DEFAULT.trials})")
    p.add_argument("--steps", type=positive_int, help=f"steps per trial ({_DEFAULT.steps})")
    p.add_argument("--seed", type=nonneg_int, help=f"root seed ({_DEFAULT.seed})")
    p.add_argument("--no-noise", action="store_true", default=None, help="motor noise eps = 0")
    p.add_argument("--window", type=positive_int,
                   help=f"final-velocity window, steps ({_DEFAULT.window})")  # fmt: skip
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
        default=_RUN_DEFAULT.checkpoint_every,
        help=f"steps between checkpoints (default {_RUN_DEFAULT.checkpoint_every}: every "
        "--checkpoint-seconds instead)",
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
        help=f"restarts of the worker pool after a worker process died ({MAX_RESTARTS}); each "
        "unit continues from its last checkpoint, results unchanged",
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
        "--video-steps", type=positive_int, default=None,
        help=f"control steps filmed ({VIDEO_STEPS})",
    )  # fmt: skip
    p.add_argument(
        "--video-trial",
        default=None,
        help="which trial to film: a number, or 'best' (highest final velocity); default 0",
    )
    add_watch_flags(p, trial=True, delay=WATCH_DELAY)
    add_learner_flags(p, algo)
    return p


class _Flags:
    """The flags as given, with the preset's values where a flag was not given: read-only
    (nothing below changes what the user typed)."""

    def __init__(self, args: argparse.Namespace):
        values = dict(vars(args))
        if args.preset is not None and args.resume is None:  # --resume refuses a preset
            preset, _ = PRESETS[args.preset]
            values = {**values, **{k: v for k, v in preset.items() if values.get(k) is None}}
        object.__setattr__(self, "_values", values)

    def __getattr__(self, name: str):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value) -> None:
        raise AttributeError(f"the flags are read-only ({name})")


def _algo_asked(argv: list[str]) -> str | None:
    """The learner whose flags the command line may use: --algo's, else the preset's, else
    the default; None with --resume (the saved run's learner: every learner flag is
    refused) or an unknown --algo (the parser names the allowed ones)."""
    pre = Parser(prog="train.py", add_help=False)
    for name in ("--algo", "--preset", "--resume"):
        pre.add_argument(name)
    known, _ = pre.parse_known_args(argv)
    if known.algo is not None:
        return known.algo if known.algo in LEARNERS else None
    if known.resume is not None:
        return None
    preset = PRESETS.get(known.preset, ({}, ""))[0]
    return preset.get("algo", _DEFAULT.algo)


def config_from_args(args) -> TrainConfig:
    """The experiment of the (read-only) flags: `_DEFAULT`'s values where none was given."""
    default = _DEFAULT
    algo = args.algo or default.algo
    overrides = {}
    for flag in learner_fields(algo):
        value = getattr(args, flag)
        if value is None:
            continue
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


def _resume_target(args):
    from rlsnac.training.run_dir import load_config

    given = [f for f in _experiment_flags() if getattr(args, f, None) not in (None, False)]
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


@dataclass(frozen=True)
class TrainCommand:
    """A train.py command line, checked and resolved once (`parse_command`): the code below
    it reads this, never the flags."""

    config: TrainConfig
    """What is trained (the saved config on --resume)."""
    options: RunOptions
    """How: the run directory, checkpoints, restarts, backend, logs, progress bar. Its
    `run_dir` is `out`; `train_main` fills in the directory it created (without --out) and
    the live view's spec once the viewer has started."""
    out: Path
    """The run directory (without --out: runs/<time>-<name>, another name if taken)."""
    out_given: bool
    """Whether --out (or --resume) named the directory."""
    overwrite: bool
    """--overwrite: replace the run already in --out."""
    preset: str | None
    """The preset's name, if one was given."""
    video: bool
    """Film a trial's final policy at the end."""
    video_steps: int
    """Control steps filmed."""
    video_trial: int | str
    """The trial filmed, or "best"."""
    quiet: bool
    """--quiet: no progress bars."""
    watch: WatchRequest | None
    """--watch and its flags, checked (None: no live view)."""


def parse_command(argv: list[str] | None = None) -> TrainCommand:
    """The checked command line, or UsageError (one line); nothing is written."""
    from rlsnac.training.run_dir import holds_run

    argv = sys.argv[1:] if argv is None else list(argv)
    algo = _algo_asked(argv)
    if algo is not None and (refused := foreign_flag(argv, algo)):
        raise UsageError(refused)
    args = _Flags(train_parser(algo).parse_args(argv))
    address = backend_address(args)
    if args.resume is not None:
        config, out = _resume_target(args)
    else:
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
    video_trial = _video_trial(args.video_trial, config.trials)
    watch = watch_request(args, config.trials, delay=WATCH_DELAY)
    options = _run_options(args, config, out, address)
    from rlsnac.training.resources import check_fits

    kept = 0
    if args.resume is not None:  # what the run directory already holds is not needed again
        kept = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    check_fits(config.trials, config.steps, config.sim, out, already_written=kept,
               streamed=LEARNERS[config.algo].streams_rewards)  # fmt: skip
    return TrainCommand(
        config=config, options=options, out=out,
        out_given=args.out is not None or args.resume is not None, overwrite=args.overwrite,
        preset=args.preset, video=bool(args.video),
        video_steps=args.video_steps or VIDEO_STEPS, video_trial=video_trial,
        quiet=args.quiet, watch=watch,
    )  # fmt: skip


def _run_options(args, config: TrainConfig, out: Path, address: str | None) -> RunOptions:
    """The run's options, their defaults filled in; a whole-trial learner (SB3) refuses
    --max-restarts, which it would ignore (none is silently ignored)."""
    restartable = LEARNERS[config.algo].restartable
    if not restartable and args.max_restarts:
        raise UsageError(
            f"--max-restarts does not apply to --algo {config.algo}: a failed trial is not "
            "restarted (it owns its env loop); resume the run from its checkpoints"
        )
    seconds = args.checkpoint_seconds
    return RunOptions(
        progress=not args.quiet and sys.stderr.isatty(),
        workers=args.workers,
        run_dir=out,
        checkpoint_every=args.checkpoint_every,
        checkpoint_seconds=CHECKPOINT_SECONDS if seconds is None else seconds,
        resume=args.resume is not None,
        max_restarts=args.max_restarts,
        backend=args.backend,
        address=address,
        tensorboard=args.tensorboard,
    ).resolved(restartable)


def _workers_note(cmd: TrainCommand) -> None:
    """Says so when the run will not use the --workers that was asked for."""
    from rlsnac.training.trainer import units_for

    config, asked = cmd.config, cmd.options.workers
    if asked is None:
        return
    used = len(units_for(config, asked))
    if used < asked:
        why = (
            f"{config.sim} runs all trials in one compiled process"
            if SIMULATORS[config.sim].compiled_loop
            else f"at most one process per trial, and there are {config.trials}"
        )
        print(f"note: --workers {asked} reduced to {used}: {why}", file=sys.stderr)
    cores = os.cpu_count() or 1
    if used > cores:
        print(
            f"note: --workers {used} is more than this machine's {cores} cores; "
            "the processes will share them (results are the same)",
            file=sys.stderr,
        )


def _preflight(prog: str, cmd: TrainCommand) -> int:
    """Fails (exit 1) before anything is written if MuJoCo, the video or the learner's
    libraries (Stable-Baselines3) cannot work here."""
    config = cmd.config
    check_installed = LEARNERS[config.algo].check_installed
    try:
        if check_installed is not None:
            check_installed()
    except ImportError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    sim = SIMULATORS[config.sim]
    if cmd.video and sim.frames is None:
        print(f"{prog}: error: --video: sim={config.sim!r} cannot be filmed (its registry "
              "entry has no frames)", file=sys.stderr)  # fmt: skip
        return 1
    try:
        if sim.check_installed is not None:
            sim.check_installed()
        if cmd.video and sim.needs_gl:
            from rlsnac.sims.mujoco_camera import check_gl

            check_gl()
    except (ImportError, RuntimeError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    return 0


def train_main(argv: list[str] | None = None) -> int:
    """`scripts/train.py`; returns the exit status."""
    from rlsnac.training.run_dir import create_unique, start_run

    prog = "train.py"
    try:
        cmd = parse_command(argv)
    except UsageError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    if _preflight(prog, cmd):
        return 1
    tensorboard, out = cmd.options.tensorboard, cmd.out
    if tensorboard is not None:
        from rlsnac.training.tensorboard_logs import check_log_dir

        try:
            check_log_dir(tensorboard)
        except ImportError as err:
            print(f"{prog}: error: {err}", file=sys.stderr)
            return 1
        except UsageError as err:
            print(f"{prog}: error: {err}", file=sys.stderr)
            return 2
    if cmd.options.resume and (out / "summary.json").exists():
        print(f"{out}: the run is already complete (summary.json exists); nothing to do")
        return 0
    if cmd.preset is not None:
        print(f"preset {cmd.preset}: {PRESETS[cmd.preset][1]}", file=sys.stderr)
    _workers_note(cmd)
    watcher, code = _start_watch(prog, cmd)  # before anything is written
    if code:
        return code
    try:
        if not cmd.options.resume:
            if not cmd.out_given:  # runs/<time>-<name>, or -2, -3, ... if another run has it
                out = create_unique(out)
            elif cmd.overwrite and out.is_dir():
                _clear_run(out)
        # The two values known only now: the directory made, the live view's spec.
        options = dataclasses.replace(
            cmd.options, run_dir=out, watch=None if watcher is None else watcher.spec
        )
        if not cmd.options.resume:
            start_run(cmd.config, out, options)
        try:
            return _train_and_report(prog, cmd, options)
        finally:
            if watcher is not None:
                watcher.close()
    except OSError as err:  # a full disk, an I/O error, a read-only directory
        resumable = (out / "checkpoints").is_dir()
        then = (
            f"the checkpoints in {out / 'checkpoints'} are intact; after fixing it: "
            f"{_resume_command(cmd.options, out)}"
            if resumable
            else "start the run again after fixing it"
        )
        print(
            f"{prog}: error: cannot write {err.filename}: {err.strerror}; {then}",
            file=sys.stderr,
        )
        return 1


def _start_watch(prog: str, cmd: TrainCommand):
    """--watch: (the started `rlsnac.training.watch.Watcher`, 0), (None, 0) without it, or
    (None, 1) after a one-line error."""
    if cmd.watch is None:
        return None, 0
    from rlsnac.training.watch import Watcher

    config, w = cmd.config, cmd.watch
    return start_watcher(prog, Watcher(
        config.sim, config.algo, config.trials, config.steps, trial=w.trial,
        delay=w.delay, host=w.host, port=w.port, noise=config.noise,
    ))  # fmt: skip


def _train_and_report(prog: str, cmd: TrainCommand, options: RunOptions) -> int:
    """train() and the run's files; OSError when a write fails."""
    from rlsnac.training.backend_common import WorkerFailed
    from rlsnac.training.checkpoints import CheckpointError
    from rlsnac.training.trainer import Interrupted, train

    config, out = cmd.config, Path(options.run_dir)
    try:
        result = train(config, options)
    except KeyboardInterrupt:  # --backend ray: the tasks were cancelled, checkpoints kept
        print(
            f"{prog}: interrupted; checkpoints are in {out / 'checkpoints'}. "
            f"Resume with: {_resume_command(options, out)}",
            file=sys.stderr,
        )
        return 130
    except CheckpointError as err:
        print(f"{prog}: error: --resume {out}: {err}", file=sys.stderr)
        return 2
    except WorkerFailed as err:
        print(
            f"{prog}: error: {err}; gave up after --max-restarts {options.max_restarts}. "
            f"Checkpoints are kept in {out / 'checkpoints'}. "
            f"Resume with: {_resume_command(options, out)}",
            file=sys.stderr,
        )
        return 1
    except ImportError as err:  # MuJoCo unusable here (e.g. MUJOCO_GL names a missing backend)
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    except Interrupted as stop:
        print(
            f"{prog}: interrupted at step {stop.step} of {config.steps}; checkpoints are in "
            f"{out / 'checkpoints'}. Resume with: {_resume_command(options, out)}",
            file=sys.stderr,
        )
        return 130
    return _report(prog, cmd, result, out)


def _resume_command(options: RunOptions, out: Path) -> str:
    """The command that continues this run, on the backend (and cluster) it used."""
    line = f"python scripts/train.py --resume {out}"
    if options.backend == "ray":
        line += " --backend ray" + (f" --address {options.address}" if options.address else "")
    return line


def _report(prog: str, cmd: TrainCommand, result, out: Path) -> int:
    """Writes the run's files, prints the summary line, films the video if asked."""
    from rlsnac.training.run_dir import write_run

    config, tensorboard = cmd.config, cmd.options.tensorboard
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
    if tensorboard is not None:
        print(f"tensorboard: a run per trial in {tensorboard} "
              f"(tensorboard --logdir {tensorboard})")  # fmt: skip
    for ev in summary["events"]:
        print(
            f"  trial {ev['trial']} stopped at step {ev['step']}: {ev['message']}", file=sys.stderr
        )
    if summary["trials_ok"] == 0:
        print(f"{prog}: error: all {config.trials} trials failed", file=sys.stderr)
        return 1
    if cmd.video:
        return _film(prog, cmd, summary, out)
    return 0


def _film(prog: str, cmd: TrainCommand, summary: dict, out: Path) -> int:
    from rlsnac.experiments import videos

    config, trial = cmd.config, cmd.video_trial
    if trial == "best":
        finals = [(v, k) for k, v in enumerate(summary["final_velocity"]) if v is not None]
        trial = max(finals)[1]
    try:
        line = videos.film(
            out / "video.mp4", policy_run=out, trial=trial, sim=config.sim,
            steps=cmd.video_steps, seed=config.seed, noise=config.noise,
            progress=not cmd.quiet and sys.stderr.isatty(),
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


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-train` and `python -m rlsnac.cli.train`: `train_main`."""
    return train_main(argv)


if __name__ == "__main__":
    sys.exit(main())

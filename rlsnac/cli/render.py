"""`scripts/render.py`: a trained policy or a scripted gait to .mp4/.gif, or (`--policy RUN
--watch`) a trained policy replayed live in a browser, then it exits."""

from __future__ import annotations

import sys
from pathlib import Path

from rlsnac.cli._watch import add_watch_flags, check_watch_args, start_watcher
from rlsnac.cli.arguments import Parser, nonneg_int, positive_int
from rlsnac.core.errors import UsageError
from rlsnac.sims.registry import SIMULATORS


def render_parser() -> Parser:
    p = Parser(prog="render.py", description="Record the crawler's gait to a video.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=Path, metavar="RUN_DIR", help="a scripts/train.py run")
    src.add_argument("--gait", choices=("crawl", "random"), help="a scripted gait instead")
    p.add_argument("--trial", type=nonneg_int, default=0, help="which trial's policy (0)")
    p.add_argument(
        "--sim", choices=list(SIMULATORS), help="simulator (default: the run's, or mujoco)"
    )
    p.add_argument("--steps", type=positive_int, default=60, help="control steps (60)")
    p.add_argument("--out", type=Path, help="output .mp4 or .gif (not with --watch)")
    cameras = sorted({c for e in SIMULATORS.values() for c in e.cameras})
    p.add_argument(
        "--camera", choices=cameras, default=None,
        help="camera of the simulator (default: its first; the kinematic figure has none)",
    )  # fmt: skip
    p.add_argument("--width", type=positive_int, default=640, help="pixels (640)")
    p.add_argument("--height", type=positive_int, default=480, help="pixels (480)")
    p.add_argument("--fps", type=positive_int, default=20, help="frames per second of video (20)")
    p.add_argument(
        "--frames-per-step", type=positive_int, default=8, help="frames per control step (8)"
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed for noise and policy (0)")
    p.add_argument("--no-noise", action="store_true", help="motor noise eps = 0")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_watch_flags(p, trial=False, delay=WATCH_DELAY)
    return p


#: --watch: seconds after each control step of the replay by default (real time).
WATCH_DELAY = 0.4


def render_main(argv: list[str] | None = None) -> int:
    """`scripts/render.py`; returns the exit status."""
    from rlsnac.experiments import videos

    p = render_parser()
    try:
        args = p.parse_args(argv)
        check_watch_args(args, None, delay=WATCH_DELAY)
        if args.watch is not None:
            return _watch(p.prog, args)
        if args.out is None:
            raise UsageError("--out is required (or --watch, with --policy, to watch live)")
        summary = videos.film(
            args.out, policy_run=args.policy, trial=args.trial, gait=args.gait, sim=args.sim,
            steps=args.steps, camera=args.camera, width=args.width, height=args.height,
            fps=args.fps, frames_per_step=args.frames_per_step, seed=args.seed,
            noise=not args.no_noise, progress=not args.quiet and sys.stderr.isatty(),
        )  # fmt: skip
    except (UsageError, ValueError) as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    except (RuntimeError, ImportError) as err:  # RenderError, PhysicsFailure, no GL backend
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 1
    print(summary)
    return 0


def _watch(prog: str, args) -> int:
    """--policy RUN --watch: the replay, live; the video flags do not apply."""
    from rlsnac.experiments import live_replay

    bad = [f"--{n}" for n in ("gait", "out", "camera") if getattr(args, n) is not None]
    if bad:
        raise UsageError(f"--watch replays a --policy live; {', '.join(bad)} "
                         f"{'does' if len(bad) == 1 else 'do'} not apply")  # fmt: skip
    act, sim, watcher = live_replay.watcher_for(
        args.policy, args.trial, args.sim, args.steps, args.watch_delay, args.watch_host,
        args.watch, noise=not args.no_noise, seed=args.seed,
    )  # fmt: skip
    watcher, code = start_watcher(prog, watcher)
    if code:
        return code
    try:
        print(live_replay.replay(act, sim, watcher, args.steps, seed=args.seed,
                                 noise=not args.no_noise))  # fmt: skip
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    finally:
        watcher.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-render` and `python -m rlsnac.cli.render`: `render_main`."""
    return render_main(argv)


if __name__ == "__main__":
    sys.exit(main())

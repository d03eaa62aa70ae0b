"""`scripts/render.py`: a trained policy or a scripted gait to .mp4/.gif."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rlsnac.cli._args import Parser, UsageError, nonneg_int, positive_int
from rlsnac.config import SIMS


def render_main(argv: list[str] | None = None) -> int:
    """`scripts/render.py`: a trained policy or a scripted gait to .mp4/.gif."""
    p = Parser(prog="render.py", description="Record the crawler's gait to a video.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=Path, metavar="RUN_DIR", help="a scripts/train.py run")
    src.add_argument("--gait", choices=("crawl", "random"), help="a scripted gait instead")
    p.add_argument("--trial", type=nonneg_int, default=0, help="which trial's policy (0)")
    p.add_argument("--sim", choices=SIMS, help="simulator (default: the run's, or mujoco)")
    p.add_argument("--steps", type=positive_int, default=60, help="control steps (60)")
    p.add_argument("--out", type=Path, required=True, help="output .mp4 or .gif")
    p.add_argument("--camera", choices=("tracking", "fixed"), default="tracking")
    p.add_argument("--width", type=positive_int, default=640, help="pixels (640)")
    p.add_argument("--height", type=positive_int, default=480, help="pixels (480)")
    p.add_argument("--fps", type=positive_int, default=20, help="frames per second of video (20)")
    p.add_argument(
        "--frames-per-step", type=positive_int, default=8, help="frames per control step (8)"
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed for noise and policy (0)")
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

"""Watching the crawler: offscreen MuJoCo videos and kinematic stick-figure animations.

    python scripts/render.py --gait crawl --steps 40 --out runs/crawl.mp4
    python scripts/render.py --policy runs/RUN --trial 0 --steps 200 --out runs/learned.gif

Each simulator films itself (`SIMULATORS[sim].frames`: `rlsnac.sims.mujoco_camera`,
`rlsnac.sims.stick_figure`); every frame carries the step, the distance travelled and
the action. Here: which policy to film, the checks before anything is written, and
the file.
Output by extension: `.mp4` (imageio-ffmpeg, H.264) or `.gif` (Pillow).
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from rlsnac.core import robot
from rlsnac.core.errors import UsageError
from rlsnac.sims.mujoco_camera import check_gl
from rlsnac.sims.registry import simulator_entry

__all__ = ["film"]

VIDEO_EXTENSIONS = (".mp4", ".gif")


def check_video_path(path: str | Path) -> Path:
    """The path if its extension is one we write; else ValueError naming it."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_EXTENSIONS:
        raise ValueError(
            f"video path {path} has extension {path.suffix or '(none)'!r}; "
            f"allowed: {', '.join(VIDEO_EXTENSIONS)}"
        )
    return path


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> int:
    """Writes RGB uint8 frames (H, W, 3) to `path` (.mp4 or .gif) atomically; returns the count.

    Works without OpenGL (frames can be anything), so it is tested on synthetic frames.
    """
    import imageio.v2 as imageio

    path = check_video_path(path)
    if not fps > 0:
        raise ValueError(f"fps={fps!r} is not positive")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    count = 0
    try:
        if path.suffix.lower() == ".mp4":
            # macro_block_size=1: keep the exact size (ffmpeg's default would rescale
            # to a multiple of 16); libx264 needs even sizes, checked by the caller.
            writer = imageio.get_writer(
                tmp, fps=fps, codec="libx264", quality=7, macro_block_size=1, pixelformat="yuv420p"
            )
        else:
            writer = imageio.get_writer(tmp, mode="I", duration=1000.0 / fps, loop=0)
        with writer:
            for frame in frames:
                frame = np.asarray(frame)
                if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
                    raise ValueError(
                        f"frame {count} has shape {frame.shape} dtype {frame.dtype}; "
                        "expected (H, W, 3) uint8"
                    )
                writer.append_data(frame)
                count += 1
        if count == 0:
            raise ValueError("no frames to write")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return count


def gait_actions(name: str, seed: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """An action source for a scripted gait: "crawl" (the tests' gait) or "random"."""
    if name == "crawl":
        from rlsnac.sims.mujoco_crawler import CRAWL_GAIT

        gait = itertools.cycle([np.array(a, dtype=np.float64) for a in CRAWL_GAIT])
        return lambda obs: next(gait)
    if name == "random":
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        return lambda obs: rng.choice([-1.0, 1.0], size=robot.NUM_JOINTS)
    raise ValueError(f"gait {name!r} is not one of crawl, random")


def policy_actions(
    theta: np.ndarray, seed: int = 0, greedy: bool = False
) -> Callable[[np.ndarray], np.ndarray]:
    """Samples the logistic policy theta (2, 3) given normalized joint angles (2,); greedy:
    its most likely action instead (`rlsnac.learners.logistic_policy.greedy_uniforms`)."""
    from rlsnac.learners import logistic_policy

    theta = np.asarray(theta, dtype=np.float64).reshape(1, robot.NUM_JOINTS, robot.STATE_DIM)
    uniforms = logistic_policy.greedy_uniforms(seed, greedy)

    def act(obs: np.ndarray) -> np.ndarray:
        s = robot.features(np.asarray(obs)[None, :])
        return logistic_policy.sample(theta, s, uniforms())[0]

    return act


def run_policy_actions(run_dir: Path, trial: int, seed: int = 0, greedy: bool = False):
    """(act, the run's sim) for trial `trial` of a scripts/train.py run, whatever its learner:
    the registry entry's `policy_actions` if it has one (e.g. nac-robust's, whose policy may
    be over RBF features), else the paper's logistic theta (2, 3). greedy: each policy's
    most likely action instead of a sample (Q-learning's is greedy either way)."""
    from rlsnac.learners.registry import LEARNERS
    from rlsnac.training.run_dir import load_policy

    path = Path(run_dir) / "policy.npz"
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist; expected the policy.npz of a scripts/train.py run"
        )
    with np.load(path) as f:
        run_sim, algo = str(f["sim"]), str(f["algo"])
    entry = LEARNERS.get(algo)
    if entry is not None and entry.policy_actions is not None:
        return entry.policy_actions(run_dir, trial, seed, greedy=greedy), run_sim
    return policy_actions(load_policy(run_dir, trial), seed=seed, greedy=greedy), run_sim


# --- one call: a run's policy or a scripted gait, to a video file --------------------------


def _film_source(policy_run, trial: int, gait: str | None, seed: int):
    """(act, the simulator it belongs to, a description) for a run's trial or a gait."""
    from rlsnac.core.errors import UsageError

    if (policy_run is None) == (gait is None):
        raise UsageError("film needs exactly one of a policy run or a gait")
    if gait is not None:
        return gait_actions(gait, seed=seed), "mujoco", f"gait {gait}"
    policy_run = Path(policy_run)
    act, run_sim = run_policy_actions(policy_run, trial, seed)
    return act, run_sim, f"policy {policy_run} trial {trial} (trained on {run_sim})"


def film(
    out: str | Path,
    *,
    policy_run: str | Path | None = None,
    trial: int = 0,
    gait: str | None = None,
    sim: str | None = None,
    steps: int = 60,
    camera: str | None = None,
    width: int = 640,
    height: int = 480,
    fps: int = 20,
    frames_per_step: int = 8,
    seed: int = 0,
    noise: bool = True,
    progress: bool = False,
) -> str:
    """Films trial `trial` of the run in `policy_run` (or the scripted `gait`) to `out`.

    `sim` defaults to the run's simulator (MuJoCo for a gait). Returns a one-line
    summary with the distance travelled. Raises UsageError for bad arguments (before
    anything is rendered), RenderError when no GL backend works.
    """
    out = check_video_path(out)
    if out.suffix.lower() == ".mp4" and (width % 2 or height % 2):
        raise UsageError(f"--width {width} --height {height}: H.264 needs even sizes")
    act, run_sim, what = _film_source(policy_run, trial, gait, seed)
    sim = sim or run_sim
    entry = simulator_entry(sim)
    if entry.frames is None:
        raise UsageError(f"sim={sim!r} cannot be filmed (its registry entry has no frames)")
    if camera is not None and camera not in entry.cameras:
        allowed = ", ".join(entry.cameras) or "none"
        raise UsageError(f"camera={camera!r} is not a camera of sim={sim!r}; allowed: {allowed}")
    if entry.needs_gl:
        check_gl()  # before anything is written
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"rendering {out.name}", unit="step", file=sys.stderr)
    travelled = [0.0]

    def on_step(t: int, reward: float) -> None:
        travelled[0] += reward
        if bar is not None:
            bar.update(1)

    try:
        frames = entry.frames(
            act, steps, seed=seed, noise=noise, camera=camera, width=width, height=height,
            frames_per_step=frames_per_step, on_step=on_step,
        )  # fmt: skip
        n = write_video(frames, out, fps=fps)
    finally:
        if bar is not None:
            bar.close()
    return (
        f"{what} on {sim}: {steps} steps, {n} frames {width}x{height} -> {out} "
        f"(travelled {travelled[0]:.1f} cm, {travelled[0] / steps:.2f} cm/step)"
    )

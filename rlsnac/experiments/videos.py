"""Watching the crawler: offscreen MuJoCo videos and kinematic stick-figure animations.

    python scripts/render.py --gait crawl --steps 40 --out renders/crawl.mp4
    python scripts/render.py --policy runs/RUN --trial 0 --steps 200 --out renders/learned.gif

MuJoCo frames come from dm_control's `physics.render` (one renderer kind per
process: mixing it with `mujoco.Renderer` gave garbage frames here) with the
EGL backend unless the user set `MUJOCO_GL` (`rlsnac/__init__.py` sets the
default before dm_control is imported). Frames are sampled at a fixed rate
of *simulated* time, several per control step, by cutting the control step's
substeps at frame boundaries; this runs exactly the same substeps as
`env.step`, so the filmed trajectory is the trained one (tested).

Every frame carries a small overlay: step, distance travelled, and the action.
Output by extension: `.mp4` (imageio-ffmpeg, H.264) or `.gif` (Pillow).
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from rlsnac.core import robot

VIDEO_EXTENSIONS = (".mp4", ".gif")
CAMERAS = ("tracking", "fixed")


class RenderError(RuntimeError):
    """Offscreen rendering is not available (no working OpenGL backend)."""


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


def overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """Draws text lines in the frame's top-left corner (Pillow's default font)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    h = max(12, frame.shape[0] // 32)
    for i, line in enumerate(lines):
        xy = (6, 4 + i * (h + 2))
        draw.text((xy[0] + 1, xy[1] + 1), line, fill=(0, 0, 0))
        draw.text(xy, line, fill=(255, 255, 255))
    return np.asarray(img)


# --- actions ---------------------------------------------------------------------------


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

    path = Path(run_dir) / "logistic_policy.npz"
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist; expected the logistic_policy.npz of a scripts/train.py run"
        )
    with np.load(path) as f:
        run_sim, algo = str(f["sim"]), str(f["algo"])
    entry = LEARNERS.get(algo)
    if entry is not None and entry.policy_actions is not None:
        return entry.policy_actions(run_dir, trial, seed, greedy=greedy), run_sim
    return policy_actions(load_policy(run_dir, trial), seed=seed, greedy=greedy), run_sim


# --- MuJoCo ----------------------------------------------------------------------------


def mujoco_frames(
    env,
    act: Callable[[np.ndarray], np.ndarray],
    steps: int,
    *,
    width: int = 640,
    height: int = 480,
    camera: str = "tracking",
    frames_per_step: int = 8,
    on_step: Callable[[int, float], None] | None = None,
) -> Iterator[np.ndarray]:
    """Frames of `steps` control steps of a crawler env, `frames_per_step` per step.

    The first frame shows the reset pose. `on_step(t, reward)` is called after each
    control step (progress bars, tests).
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera {camera!r} is not one of {', '.join(CAMERAS)}")
    physics, task = env.physics, env.task
    ts = env.reset()
    obs = ts.observation["joint_angles"]
    x0 = physics.body_x()
    substeps = task.substeps
    if substeps % frames_per_step:
        raise ValueError(
            f"frames_per_step={frames_per_step} does not divide the {substeps} substeps "
            "of a control step"
        )
    every = substeps // frames_per_step
    cam = physics.model.name2id(camera, "camera")

    def frame(t: int, a: np.ndarray | None) -> np.ndarray:
        try:
            img = physics.render(height=height, width=width, camera_id=cam)
        except Exception as err:  # dm_control raises various GL errors
            raise RenderError(_gl_message(err)) from err
        label = "" if a is None else f"  action ({int(a[0]):+d}, {int(a[1]):+d})"
        dist = 100.0 * (physics.body_x() - x0)
        # The simulated time makes every frame distinct (GIF writers merge equal frames).
        return overlay(
            img, [f"step {t}{label}", f"travelled {dist:6.1f} cm   t = {physics.data.time:5.2f} s"]
        )

    yield frame(0, None)
    for t in range(1, steps + 1):
        a = robot.validate_action(act(obs))
        task.before_step(a, physics)
        done = 0
        for ctrl, n in zip(task.phase_ctrls, task.phase_steps, strict=True):
            while n > 0:
                chunk = min(n, every - done % every)
                physics.step_segments(ctrl[None, :], (chunk,), what=f"control step {t}")
                done += chunk
                n -= chunk
                if done % every == 0:
                    yield frame(t, a)
        reward = task.get_reward(physics)
        obs = task.get_observation(physics)["joint_angles"]
        if on_step is not None:
            on_step(t, reward)


def _gl_message(err: Exception) -> str:
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    first_line = str(err).splitlines()[0].rstrip(".") if str(err) else ""
    return (
        f"offscreen rendering failed with MUJOCO_GL={backend}: {type(err).__name__}: "
        f"{first_line}. Tried: {backend}. "
        "Set MUJOCO_GL=egl (needs libEGL, e.g. Mesa's llvmpipe) or MUJOCO_GL=osmesa "
        "before starting Python."
    )


def check_gl() -> None:
    """Raises RenderError with a clear message when no GL context can be made.

    A failed context still runs dm_control's `ContextBase.__del__` later, which
    then fails too and prints a traceback from the finalizer at interpreter exit,
    after our one-line message. So the half-made context is collected here, at
    once, with that one expected finalizer error silenced (and nothing else).
    """
    try:
        from dm_control import _render

        ctx = _render.Renderer(max_width=16, max_height=16)
        ctx.free()
    except Exception as err:
        message = _gl_message(err)
        _collect_failed_context(err)
        del err
        raise RenderError(message) from None


def _collect_failed_context(err: BaseException) -> None:
    """Frees what a failed `_render.Renderer(...)` left behind, silencing its finalizer."""
    import gc
    import sys
    import traceback

    previous = sys.unraisablehook

    def hook(unraisable) -> None:
        owner = getattr(unraisable.object, "__qualname__", "")
        module = getattr(unraisable.object, "__module__", "") or ""
        if not (owner.endswith("__del__") and module.startswith("dm_control._render")):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        traceback.clear_frames(err.__traceback__)  # the frames hold the half-made context
        err.__traceback__ = None
        gc.collect()
    finally:
        sys.unraisablehook = previous


# --- kinematic -------------------------------------------------------------------------


def kinematic_frames(
    act: Callable[[np.ndarray], np.ndarray],
    steps: int,
    *,
    seed: int = 0,
    noise: bool = True,
    width: int = 640,
    height: int = 480,
    frames_per_step: int = 8,
    on_step: Callable[[int, float], None] | None = None,
) -> Iterator[np.ndarray]:
    """Stick-figure frames of the kinematic crawler (matplotlib, no OpenGL).

    Within a step both joints move linearly (the model's own rule), and the body's
    position at each frame is the contact integral up to that fraction of the move.
    """
    from rlsnac.sims.kinematic import KinematicEnv, body_displacement
    from rlsnac.sims.stick_figure import StickFigure

    env = KinematicEnv(seed, noise=noise)
    ts = env.reset()
    obs = ts.observation["joint_angles"]
    figure = StickFigure(width, height)

    def draw(angles: np.ndarray, body_x: float, t: int, a, k: int) -> np.ndarray:
        action = "" if a is None else f"   action ({int(a[0]):+d}, {int(a[1]):+d})"
        title = f"kinematic crawler   step {t}{action}\ntravelled {body_x:.1f} cm   frame {k}"
        return figure.draw(angles, body_x, title)

    yield draw(env.angles_deg, env.body_x_cm, 0, None, 0)
    for t in range(1, steps + 1):
        a = robot.validate_action(act(obs))
        start, x_start = env.angles_deg, env.body_x_cm
        ts = env.step(a)
        end = env.angles_deg
        for f in np.arange(1, frames_per_step + 1) / frames_per_step:
            mid = start + f * (end - start)
            x = x_start + float(body_displacement(start[None], mid[None])[0])
            yield draw(mid, x, t, a, (t - 1) * frames_per_step + round(f * frames_per_step))
        obs = ts.observation["joint_angles"]
        if on_step is not None:
            on_step(t, float(ts.reward))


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
    camera: str = "tracking",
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
        from rlsnac.core.errors import UsageError

        raise UsageError(f"--width {width} --height {height}: H.264 needs even sizes")
    act, run_sim, what = _film_source(policy_run, trial, gait, seed)
    sim = sim or run_sim
    if sim == "mujoco":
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

    common = dict(width=width, height=height, frames_per_step=frames_per_step, on_step=on_step)
    try:
        if sim == "mujoco":
            from rlsnac.sims.mujoco_crawler import load

            env = load(seed, noise=noise)
            frames = mujoco_frames(env, act, steps, camera=camera, **common)
        else:
            frames = kinematic_frames(act, steps, seed=seed, noise=noise, **common)
        n = write_video(frames, out, fps=fps)
    finally:
        if bar is not None:
            bar.close()
    return (
        f"{what} on {sim}: {steps} steps, {n} frames {width}x{height} -> {out} "
        f"(travelled {travelled[0]:.1f} cm, {travelled[0] / steps:.2f} cm/step)"
    )

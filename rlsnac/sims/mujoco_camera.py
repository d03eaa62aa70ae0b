"""The MuJoCo crawler filmed offscreen: dm_control's `physics.render` through EGL.

One renderer kind per process: mixing `physics.render` with `mujoco.Renderer` gave
garbage frames here. The backend is EGL unless the user set `MUJOCO_GL`
(`rlsnac/__init__.py` sets the default before dm_control is imported). Frames are
sampled at a fixed rate of *simulated* time, several per control step, by cutting the
control step's substeps at frame boundaries; this runs exactly the same substeps as
`env.step`, so the filmed trajectory is the trained one (tested).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import numpy as np

from rlsnac.core import robot

#: The model's cameras (models/crawler.xml), the first the default.
CAMERAS = ("tracking", "fixed")


class RenderError(RuntimeError):
    """Offscreen rendering is not available (no working OpenGL backend)."""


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


def film(
    act: Callable[[np.ndarray], np.ndarray],
    steps: int,
    *,
    seed: int = 0,
    noise: bool = True,
    camera: str | None = None,
    **frame_options,
) -> Iterator[np.ndarray]:
    """`mujoco_frames` of a new crawler env seeded by `seed` (the registry's `frames`)."""
    from rlsnac.sims.mujoco_crawler import load

    env = load(seed, noise=noise)
    return mujoco_frames(env, act, steps, camera=camera or CAMERAS[0], **frame_options)

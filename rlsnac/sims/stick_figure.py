"""The kinematic crawler drawn as a stick figure (matplotlib's Agg canvas, no OpenGL).

    fig = StickFigure(width=640, height=480)
    rgb = fig.draw(angles_deg, body_x_cm, title)   # (height, width, 3) uint8

Used by the videos (`film`, the registry's `frames`) and by the Gymnasium env's
`render()` (`rlsnac.sims.gym_env`).

Layer: simulators (beside `rlsnac.sims.kinematic`, whose geometry it draws).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from rlsnac.core import robot
from rlsnac.sims.kinematic import tip_position


class StickFigure:
    """One figure whose artists are made once and moved for every frame (clearing the axes
    and drawing some 80 artists anew cost ~5x more per frame)."""

    def __init__(self, width: int = 640, height: int = 480):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        dpi = 100
        self.width, self.height = int(width), int(height)
        self.fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_subplot()
        self.fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.86)
        self._body = ax.add_patch(Rectangle((0.0, 0), robot.BODY_LENGTH_CM, 20.0,
                                            color="#4a6fa5"))  # fmt: skip
        (self._arm,) = ax.plot([], [], "-o", color="#d08c2f", lw=4, ms=5)
        # Ground marks every 10 cm, fixed to the ground: the motion is visible.
        marks = [[(10 * m, 0), (10 * m - 3, -3)] for m in range(-20, 60)]
        ax.add_collection(LineCollection(marks, colors="0.5", linewidths=1, zorder=2))
        ax.axhline(0, color="0.3", lw=1.5)
        ax.set_ylim(-10, 70)
        ax.set_aspect("equal")
        ax.set_xlabel("x, cm")

    def draw(self, angles: np.ndarray, body_x: float, title: str) -> np.ndarray:
        """The robot at joint angles (2,) degrees with its body's rear at body_x cm."""
        sx, sz = robot.SHOULDER_CM
        elbow = np.array(
            [sx + robot.UPPER_ARM_CM * np.cos(np.deg2rad(angles[0])),
             sz + robot.UPPER_ARM_CM * np.sin(np.deg2rad(angles[0]))]
        )  # fmt: skip
        tip = tip_position(angles)
        bx = body_x
        self._body.set_x(bx)
        self._arm.set_data([bx + sx, bx + elbow[0], bx + tip[0]], [sz, elbow[1], max(tip[1], 0.0)])
        self.ax.set_xlim(bx - 30, bx + 120)
        self.ax.set_title(title, fontsize=max(7, self.width // 55))
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


_FIGURES: dict[tuple[int, int], StickFigure] = {}


def snapshot(env, width: int, height: int, caption: str) -> np.ndarray:
    """The kinematic env's pose now, with `caption` as the title (one figure per size)."""
    figure = _FIGURES.get((width, height))
    if figure is None:
        figure = _FIGURES[(width, height)] = StickFigure(width, height)
    return figure.draw(env.angles_deg, env.body_x_cm, caption)


def film(
    act: Callable[[np.ndarray], np.ndarray],
    steps: int,
    *,
    seed: int = 0,
    noise: bool = True,
    width: int = 640,
    height: int = 480,
    frames_per_step: int = 8,
    camera: str | None = None,
    on_step: Callable[[int, float], None] | None = None,
) -> Iterator[np.ndarray]:
    """Stick-figure frames of the kinematic crawler (matplotlib, no OpenGL).

    Within a step both joints move linearly (the model's own rule), and the body's
    position at each frame is the contact integral up to that fraction of the move.
    The figure has no cameras: `camera` must be None.
    """
    if camera is not None:
        from rlsnac.core.errors import UsageError

        raise UsageError(f"camera={camera!r}: the kinematic stick figure has no cameras")
    from rlsnac.sims.kinematic import KinematicEnv, body_displacement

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

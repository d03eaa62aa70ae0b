"""The kinematic crawler drawn as a stick figure (matplotlib's Agg canvas, no OpenGL).

    fig = StickFigure(width=640, height=480)
    rgb = fig.draw(angles_deg, body_x_cm, title)   # (height, width, 3) uint8

Used by the videos (`rlsnac.experiments.videos.kinematic_frames`) and by the Gymnasium env's
`render()` (`rlsnac.sims.gym_env`).

Layer: simulators (beside `rlsnac.sims.kinematic`, whose geometry it draws).
"""

from __future__ import annotations

import numpy as np

from rlsnac.core import robot
from rlsnac.sims.kinematic import tip_position


class StickFigure:
    """One figure, redrawn for every frame."""

    def __init__(self, width: int = 640, height: int = 480):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        self.width, self.height = int(width), int(height)
        self.fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot()
        self.fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.86)

    def draw(self, angles: np.ndarray, body_x: float, title: str) -> np.ndarray:
        """The robot at joint angles (2,) degrees with its body's rear at body_x cm."""
        from matplotlib.patches import Rectangle

        ax, fig = self.ax, self.fig
        ax.clear()
        sx, sz = robot.SHOULDER_CM
        elbow = np.array(
            [sx + robot.UPPER_ARM_CM * np.cos(np.deg2rad(angles[0])),
             sz + robot.UPPER_ARM_CM * np.sin(np.deg2rad(angles[0]))]
        )  # fmt: skip
        tip = tip_position(angles)
        bx = body_x
        ax.add_patch(Rectangle((bx, 0), robot.BODY_LENGTH_CM, 20.0, color="#4a6fa5"))
        ax.plot([bx + sx, bx + elbow[0], bx + tip[0]], [sz, elbow[1], max(tip[1], 0.0)],
                "-o", color="#d08c2f", lw=4, ms=5)  # fmt: skip
        for mark in range(-20, 60):  # ground marks every 10 cm: the motion is visible
            ax.plot([10 * mark, 10 * mark - 3], [0, -3], color="0.5", lw=1)
        ax.axhline(0, color="0.3", lw=1.5)
        ax.set_xlim(bx - 30, bx + 120)
        ax.set_ylim(-10, 70)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=max(7, self.width // 55))
        ax.set_xlabel("x, cm")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

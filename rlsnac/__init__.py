"""rlsnac: RLS-based natural actor-critic (Park, Kim & Kang 2005) on a crawling two-link arm."""

import os

# Offscreen rendering: dm_control reads MUJOCO_GL when it is first imported, so the
# default must be set before any submodule imports it. EGL works headless on the CPU
# (Mesa llvmpipe); a backend the user chose is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

from rlsnac.gym_env import register as _register_gym  # noqa: E402
from rlsnac.registry import make_env  # noqa: E402

# gymnasium.make("rlsnac/Crawler-v0", sim=...): registered by name only (the entry point is
# a string), so this imports neither MuJoCo nor torch.
_register_gym()

__all__ = ["make_env"]
__version__ = "0.1.0"

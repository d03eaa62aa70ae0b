"""rlsnac: RLS-based natural actor-critic (Park, Kim & Kang 2005) on a crawling two-link arm."""

import os

# Offscreen rendering: dm_control reads MUJOCO_GL when it is first imported, so the
# default must be set before any submodule imports it. EGL works headless on the CPU
# (Mesa llvmpipe); a backend the user chose is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

from rlsnac.registry import make_env  # noqa: E402

__all__ = ["make_env"]
__version__ = "0.1.0"

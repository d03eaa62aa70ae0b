"""rlsnac: RLS-based natural actor-critic (Park, Kim & Kang 2005) on a crawling two-link arm.

The package's folders are its layers, lowest first; a module imports only from its own
layer or below (`tests/test_layers.py` reads this tuple and the folders):

    core/         errors, config checks, the robot's spec, atomic files, seeds, state files
    sims/         the simulators (kinematic, MuJoCo), batches of them, the Gymnasium env
    learners/     the learners and their registry
    training/     the run config, the trainer, run directories, process pool and Ray
    experiments/  Fig. 1, the comparison, sweeps, plots, videos, the limit's replays
    cli/          the command line (`scripts/*.py` are thin wrappers)
"""

import os

# Offscreen rendering: dm_control reads MUJOCO_GL when it is first imported, so the
# default must be set before any submodule imports it. EGL works headless on the CPU
# (Mesa llvmpipe); a backend the user chose is kept.
os.environ.setdefault("MUJOCO_GL", "egl")

#: The layers, lowest first: one folder each.
LAYERS = ("core", "sims", "learners", "training", "experiments", "cli")

from rlsnac.sims.gym_env import register as _register_gym  # noqa: E402
from rlsnac.sims.registry import make_env  # noqa: E402

# gymnasium.make("rlsnac/CrawlerMujoco-v0"), "rlsnac/CrawlerKinematic-v0", "rlsnac/Crawler-v0":
# registered by name only (the entry points are strings), so this imports neither MuJoCo nor
# torch.
_register_gym()

__all__ = ["make_env"]
__version__ = "0.1.0"

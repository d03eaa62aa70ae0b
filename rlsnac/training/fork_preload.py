"""What the pool's fork server loads once, so that each MuJoCo worker forks ready.

`rlsnac.training.backends` starts a fork server that imports this module; every pool worker
is then a fork of it: the imports (numpy, numba, MuJoCo, dm_control, the package) and
the step-by-step kernels of every registered learner (loaded from numba's cache, or
compiled once) are already in memory, instead of ~1 s of imports and kernel loads per
spawned worker. Nothing here creates a GL context or a thread, so forking is safe.

Layer: training.
"""

from __future__ import annotations

from rlsnac.learners import registry
from rlsnac.training import kinematic_loop, trainer  # noqa: F401 - imported to be inherited

try:  # MuJoCo may not be importable here; the workers then report it themselves.
    from rlsnac.sims import mujoco_crawler  # noqa: F401
except ImportError:  # pragma: no cover - depends on the machine
    pass

for _entry in registry.LEARNERS.values():
    try:
        kinematic_loop.warm_up(lambda n, e=_entry: e.learner(e.config(), n), kinematic=False)
    except Exception:  # noqa: BLE001 - a worker that needs it loads it itself
        pass

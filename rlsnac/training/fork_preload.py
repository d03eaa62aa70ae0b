"""What the pool's fork server loads once, so that each MuJoCo worker forks ready.

`rlsnac.training.backend_pool` starts a fork server that imports this module; every pool worker
is then a fork of it: the imports (numpy, numba, MuJoCo, dm_control, the package), numba's
start-up and the step-by-step batch kernels (loaded from numba's cache, or compiled once)
are already in memory, instead of ~2 s of imports and kernel loads per spawned worker.
The batch kernels take any learner's row kernels as arguments, so warming them with the
first registered learner the trainer steps serves all; a worker loads its own learner's
row kernels from the cache (the parent's warm-up has just filled it) in milliseconds, and
a cold cache compiles no learner the run does not use. Nothing here creates a GL context
or a thread, so forking is safe.

Layer: training.
"""

from __future__ import annotations

import gc

from rlsnac.learners import registry
from rlsnac.training import kinematic_loop, trainer  # noqa: F401 - imported to be inherited

try:  # MuJoCo may not be importable here; the workers then report it themselves.
    from rlsnac.sims import mujoco_crawler  # noqa: F401
except ImportError:  # pragma: no cover - depends on the machine
    pass

# The first learner the trainer steps (not one that owns its env loop, as SB3's do).
_first = next(e for e in registry.LEARNERS.values() if e.trial_trainer is None)
try:
    kinematic_loop.warm_up(lambda n: _first.learner(_first.config(), n), kinematic=False)
except Exception:  # noqa: BLE001 - a worker loads what it needs itself
    pass

# What is loaded now lives as long as the server: out of the garbage collector's reach, its
# passes in a worker do not touch (and so copy) these pages (gc.freeze).
gc.collect()
gc.freeze()

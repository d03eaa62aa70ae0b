"""Running training units: inline in this process, in a pool of worker processes, or as
Ray tasks: one module each (`backend_inline`, `backend_pool`, `backend_ray`), chosen here.

A *unit* is a group of trials stepped in lock-step (see `rlsnac.training.trainer`); the
function that runs one, `run_unit(job, unit_index, stop=None, on_progress=None)`,
is passed in, so these modules know nothing of learners or simulators. A worker that
dies is survived by the pool and by Ray alike: its unit continues from its last
checkpoint, at most `max_restarts` times per run (`backend_common.restart_or_fail`).

Layer: training.
"""

from __future__ import annotations

from collections.abc import Callable

from rlsnac.training.backend_common import RunUnit
from rlsnac.training.backend_inline import run_inline
from rlsnac.training.backend_pool import run_pool
from rlsnac.training.backend_ray import run_ray


def run_units(
    run_unit: RunUnit,
    jobs: list,
    *,
    workers: int,
    steps: int,
    backend: str = "local",
    bar=None,
    retry: Callable | None = None,
    max_restarts: int = 0,
    restarts: list | None = None,
) -> list[dict]:
    """Inline when one worker suffices, else in a process pool, or (backend "ray", inside
    `backend_ray.ray_session`) as Ray tasks; results in job order."""
    if backend == "ray":
        return run_ray(run_unit, jobs, bar, retry, max_restarts, restarts)
    if workers == 1:
        return run_inline(run_unit, jobs, bar, steps)
    return run_pool(run_unit, jobs, workers, bar, retry, max_restarts, restarts)

"""What the executors of training units share: the unit's signature, the stop on Ctrl-C,
and the restart-or-fail rule after a worker died.

Layer: training.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import threading
from collections.abc import Callable, Iterator

#: run_unit(job, unit_index, stop=None, on_progress=None) -> the unit's result dict.
RunUnit = Callable[..., dict]


class WorkerFailed(RuntimeError):
    """A worker process died more often than the run may restart it."""


@contextlib.contextmanager
def sigint_sets(stop) -> Iterator[None]:
    """While inside, Ctrl-C sets `stop` (honoured at a step boundary) instead of raising.

    Only the main thread of the main process may install a handler; elsewhere (a train()
    run inside a pool worker) the parent's flag is the way to stop.
    """
    if mp.current_process().name != "MainProcess" or (
        threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def restart_or_fail(dead: str, units: list[int], jobs: list, retry, restarts: list,
                    max_restarts: int) -> None:  # fmt: skip
    """After a worker died: each of `units` gets its retried job (from its last checkpoint)
    and the restart is recorded, or, with no retry or none left, WorkerFailed."""
    if retry is None or len(restarts) >= max_restarts:
        before = f" ({len(restarts)} restart(s) before)" if restarts else ""
        raise WorkerFailed(dead + before) from None
    restarts.append({"restart": len(restarts) + 1, "died": dead, "units": list(units)})
    for i in units:
        jobs[i] = retry(i, jobs[i], dead)


def trials_text(ids: list[int]) -> str:
    """'trial 3', or 'trials 2-5' for a unit of consecutive trials."""
    return f"trial {ids[0]}" if len(ids) == 1 else f"trials {ids[0]}-{ids[-1]}"

"""Running training units: inline in this process, or in a pool of worker processes.

A *unit* is a group of trials stepped in lock-step (see `rlsnac.train`); the
function that runs one, `run_unit(job, unit_index, stop=None, on_progress=None)`,
is passed in, so this module knows nothing of learners or simulators. Inside
a pool worker, the unit finds its stop flag and progress counter here
(`pool_stop`, `pool_report`). A later backend (Ray) goes beside these two.

Layer: training.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

#: run_unit(job, unit_index, stop=None, on_progress=None) -> the unit's result dict.
RunUnit = Callable[..., dict]


# Per-process plumbing for units run in a pool: a shared progress counter per
# unit and a shared stop flag set by the parent on SIGINT.
_progress = None
_stop = None


def _init_worker(progress, stop) -> None:
    global _progress, _stop
    # The parent turns Ctrl-C into the stop flag; a worker must not die half-way
    # through a step (its last checkpoint would still be fine, but this is cleaner).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    _progress, _stop = progress, stop


def _die_with_parent() -> None:
    """A worker whose parent was killed (SIGKILL) must not live on: it would keep
    writing checkpoints into a run that is being resumed. Linux: PR_SET_PDEATHSIG;
    elsewhere the unit notices (`parent_died`) the new parent pid within a few steps."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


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


def run_inline(run_unit: RunUnit, jobs: list, bar, steps: int) -> list[dict]:
    """Runs the units one after the other in this process; Ctrl-C stops them cleanly."""
    stop = threading.Event()
    done_trials = 0

    def on_progress(i: int, t: int) -> None:
        if bar is not None and (t % 1024 == 0 or t == steps):
            bar.update(done_trials * steps + t * len(jobs[i].trial_ids) - bar.n)

    outs = []
    with sigint_sets(stop):
        for i, job in enumerate(jobs):
            out = run_unit(job, unit_index=i, stop=stop, on_progress=on_progress)
            outs.append(out)
            done_trials += len(job.trial_ids)
            if out["interrupted"]:
                break
    return outs


def run_pool(run_unit: RunUnit, jobs: list, workers: int, bar) -> list[dict]:
    """Runs the units in `workers` spawned processes; Ctrl-C sets their stop flag."""
    # spawn, not fork: a forked MuJoCo/GL state or a tqdm thread is a known source
    # of hangs, and start-up cost (~1 s) is small next to a training run.
    ctx = mp.get_context("spawn")
    progress = ctx.Array("q", len(jobs), lock=False)
    stop = ctx.Event()
    sizes = [len(j.trial_ids) for j in jobs]

    with sigint_sets(stop):
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(progress, stop)
        ) as pool:
            futures = {pool.submit(run_unit, job, i): i for i, job in enumerate(jobs)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                if bar is not None:
                    bar.update(sum(p * s for p, s in zip(progress, sizes, strict=True)) - bar.n)
            outs = [f.result() for f in futures]
    return outs


def in_pool_worker() -> bool:
    """True inside a worker process of `run_pool`."""
    return _progress is not None


def pool_stop():
    """The pool's shared stop flag (None outside a worker)."""
    return _stop


def pool_report(unit_index: int, t: int, parent_pid: int) -> None:
    """Publishes a unit's progress from a worker; stops the worker if its parent died."""
    if os.getppid() != parent_pid:
        raise SystemExit(f"worker of unit {unit_index}: the training process died; stopping")
    _progress[unit_index] = t


def run_units(run_unit: RunUnit, jobs: list, workers: int, bar, steps: int) -> list[dict]:
    """Inline when one worker suffices, else in a process pool; results in job order."""
    if workers == 1:
        return run_inline(run_unit, jobs, bar, steps)
    return run_pool(run_unit, jobs, workers, bar)

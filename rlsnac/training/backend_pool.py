"""The process-pool executor: units in worker processes, restarted after a worker died.

Inside a pool worker, a unit finds its stop flag and progress counter here (`pool_stop`,
`pool_report`, `progress_reporter`).

Faults: a pool worker that dies (SIGKILL, the OOM killer) breaks the pool; the units
that had not finished are handed to `retry(unit_index, job, what_died) -> job` (which
points them at their last checkpoint, and says so in one line) and run again in a new
pool, at most `max_restarts` times per run; each restart is appended to `restarts`.
Past that: `rlsnac.training.backend_common.WorkerFailed`, whose message names what died.

Layer: training.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from rlsnac.training.backend_common import RunUnit, restart_or_fail, sigint_sets, trials_text

# Per-process plumbing for units run in a pool: a shared progress counter per
# unit and a shared stop flag set by the parent on SIGINT.
_progress = None
_stop = None
_pids = None


def _init_worker(progress, stop, pids=None, parent_pid=None) -> None:
    global _progress, _stop, _pids
    # The parent turns Ctrl-C into the stop flag; a worker must not die half-way
    # through a step (its last checkpoint would still be fine, but this is cleaner).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    if parent_pid is not None:
        _watch(parent_pid)
    _progress, _stop, _pids = progress, stop, pids


def _watch(pid: int) -> None:
    """Kills this worker when process `pid` (the training process) ends.

    A fork-server worker's parent is the fork server, which outlives a SIGKILLed
    training process as long as a worker lives: PR_SET_PDEATHSIG does not reach it.
    A pidfd becomes readable when `pid` exits (zombie or not); a daemon thread waits on it.
    """
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):  # not Linux >= 5.3: pool_report's check remains
        return

    def wait() -> None:
        import select

        select.select([fd], [], [])
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=wait, name="rlsnac-parent-watch", daemon=True).start()


def _call(run_unit: RunUnit, job, unit_index: int) -> dict:
    """Runs one unit in a pool worker, first recording which process runs it."""
    if _pids is not None:
        _pids[unit_index] = os.getpid()
    return run_unit(job, unit_index)


def _death(process) -> str:
    code = process.exitcode
    if code is None:
        return "did not exit"
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with status {code}"


def die_with_parent() -> None:
    """In a worker process: die (SIGKILL) when its parent does (Linux; a no-op elsewhere).

    A worker whose parent was killed (SIGKILL) must not live on: it would keep
    writing checkpoints into a run that is being resumed. Linux: PR_SET_PDEATHSIG;
    elsewhere the unit notices (`parent_died`) the new parent pid within a few steps."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


#: What the fork server imports once (see `rlsnac.training.fork_preload`).
_PRELOAD = ["rlsnac.training.fork_preload"]


def pool_context():
    """The pool's start method.

    Linux, and no other Python thread in this process (no tqdm monitor, no executor
    thread): a plain fork, whose workers start with everything imported and the
    kernels loaded (the parent warmed them up), in milliseconds. This process has
    made no GL context by then (films are made after training). Otherwise a fork
    server that preloads `rlsnac.training.fork_preload` (forking a process with threads is a
    known source of hangs): its imports overlap the parent's warm-up. Not
    spawn: each spawned worker imports everything and loads the kernels again.
    """
    # Ray's (and other C++) threads are invisible to `threading`: inside a Ray worker,
    # or a driver, take the fork server.
    if (sys.platform.startswith("linux") and threading.active_count() == 1
            and "ray" not in sys.modules):  # fmt: skip
        return mp.get_context("fork")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def prestart_pool() -> None:
    """Starts the fork server now, so that its imports overlap the parent's own set-up
    (the server loads in the background; the first worker waits for it)."""
    from multiprocessing import forkserver

    if pool_context().get_start_method() == "forkserver":
        forkserver.ensure_running()


def run_pool(
    run_unit: RunUnit,
    jobs: list,
    workers: int,
    bar,
    retry: Callable | None = None,
    max_restarts: int = 0,
    restarts: list | None = None,
) -> list[dict]:
    """Runs the units in `workers` worker processes; Ctrl-C sets their stop flag.

    A worker that dies is survived as the module docstring says.
    """
    ctx = pool_context()
    progress = ctx.Array("q", len(jobs), lock=False)
    pids = ctx.Array("q", len(jobs), lock=False)
    stop = ctx.Event()
    sizes = [len(j.trial_ids) for j in jobs]
    jobs = list(jobs)
    outs: list[dict | None] = [None] * len(jobs)
    restarts = [] if restarts is None else restarts

    with sigint_sets(stop):
        while True:
            todo = [i for i, o in enumerate(outs) if o is None]
            try:
                _pool_round(run_unit, jobs, todo, workers, ctx, (progress, stop, pids), bar,
                            sizes, outs)  # fmt: skip
                break
            except _PoolBroke as broke:
                dead = broke.what
            unfinished = [i for i, o in enumerate(outs) if o is None]
            restart_or_fail(dead, unfinished, jobs, None if stop.is_set() else retry,
                             restarts, max_restarts)  # fmt: skip
    return outs


class _PoolBroke(Exception):
    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def _pool_round(run_unit, jobs, todo, workers, ctx, shared, bar, sizes, outs) -> None:
    progress, stop, pids = shared
    for i in todo:
        pids[i] = 0
    with ProcessPoolExecutor(
        max_workers=min(workers, len(todo)), mp_context=ctx, initializer=_init_worker,
        initargs=(*shared, os.getpid()),
    ) as pool:  # fmt: skip
        futures = {pool.submit(_call, run_unit, jobs[i], i): i for i in todo}
        processes = dict(getattr(pool, "_processes", None) or {})
        pending = set(futures)
        broken = False
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            processes.update(getattr(pool, "_processes", None) or {})
            for f in done:
                try:
                    outs[futures[f]] = f.result()
                except BrokenProcessPool:
                    broken = True
            if bar is not None:
                bar.update(sum(p * s for p, s in zip(progress, sizes, strict=True)) - bar.n)
    if broken:
        raise _PoolBroke(_what_died(processes, pids, todo, jobs, outs))


def _what_died(processes: dict, pids, todo, jobs, outs) -> str:
    """'worker process 123 (unit 1, trials 2-3) was killed by SIGKILL', as best known."""
    unit_of = {int(pids[i]): i for i in todo if pids[i]}
    # The executor terminates the other workers once one died: name the one that did not
    # end by its SIGTERM, else any that ended abnormally.
    ended = [(pid, p) for pid, p in processes.items() if p.exitcode not in (None, 0)]
    ended.sort(key=lambda x: x[1].exitcode == -signal.SIGTERM)
    if not ended:
        return "a worker process died"
    pid, process = ended[0]
    i = unit_of.get(pid)
    if i is None:
        where = ""
    else:
        where = f" (unit {i}, {trials_text(jobs[i].trial_ids)})"
    return f"worker process {pid}{where} {_death(process)}"


def progress_reporter(unit_index: int, on_progress=None):
    """report(t): to `on_progress(unit_index, t)` when given, else (in a pool worker) to
    the pool's shared counter, stopping the worker if the training process died."""
    parent = os.getppid()

    def report(t: int) -> None:
        if on_progress is not None:
            on_progress(unit_index, t)
        elif in_pool_worker():
            pool_report(unit_index, t, parent)

    return report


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

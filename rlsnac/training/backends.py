"""Running training units: inline in this process, or in a pool of worker processes.

A *unit* is a group of trials stepped in lock-step (see `rlsnac.training.trainer`); the
function that runs one, `run_unit(job, unit_index, stop=None, on_progress=None)`,
is passed in, so this module knows nothing of learners or simulators. Inside
a pool worker, the unit finds its stop flag and progress counter here
(`pool_stop`, `pool_report`). A later backend (Ray) goes beside these two.

Faults: a pool worker that dies (SIGKILL, the OOM killer) breaks the pool; the units
that had not finished are handed to `retry(unit_index, job, what_died) -> job` (which
points them at their last checkpoint, and says so in one line) and run again in a new
pool, at most `max_restarts` times per run; each restart is appended to `restarts`.
Past that: `WorkerFailed`,
whose message names what died.

Layer: training.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

#: run_unit(job, unit_index, stop=None, on_progress=None) -> the unit's result dict.
RunUnit = Callable[..., dict]


# Per-process plumbing for units run in a pool: a shared progress counter per
# unit and a shared stop flag set by the parent on SIGINT.
_progress = None
_stop = None
_pids = None


class WorkerFailed(RuntimeError):
    """A worker process died more often than the run may restart it."""


def _init_worker(progress, stop, pids=None, parent_pid=None) -> None:
    global _progress, _stop, _pids
    # The parent turns Ctrl-C into the stop flag; a worker must not die half-way
    # through a step (its last checkpoint would still be fine, but this is cleaner).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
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
    """In a worker process: die (SIGKILL) when its parent does (Linux; a no-op elsewhere)."""
    _die_with_parent()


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
            _restart_or_fail(dead, unfinished, jobs, None if stop.is_set() else retry,
                             restarts, max_restarts)  # fmt: skip
    return outs


def _restart_or_fail(dead: str, units: list[int], jobs: list, retry, restarts: list,
                     max_restarts: int) -> None:  # fmt: skip
    """After a worker died: each of `units` gets its retried job (from its last checkpoint)
    and the restart is recorded, or, with no retry or none left, WorkerFailed."""
    if retry is None or len(restarts) >= max_restarts:
        before = f" ({len(restarts)} restart(s) before)" if restarts else ""
        raise WorkerFailed(dead + before) from None
    restarts.append({"restart": len(restarts) + 1, "died": dead, "units": list(units)})
    for i in units:
        jobs[i] = retry(i, jobs[i], dead)


def _trials_text(ids: list[int]) -> str:
    return f"trial {ids[0]}" if len(ids) == 1 else f"trials {ids[0]}-{ids[-1]}"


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
        where = f" (unit {i}, {_trials_text(jobs[i].trial_ids)})"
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


def run_units(
    run_unit: RunUnit,
    jobs: list,
    workers: int,
    bar,
    steps: int,
    retry: Callable | None = None,
    max_restarts: int = 0,
    restarts: list | None = None,
    backend: str = "local",
) -> list[dict]:
    """Inline when one worker suffices, else in a process pool, or (backend "ray", inside
    `ray_session`) as Ray tasks; results in job order."""
    if backend == "ray":
        return run_ray(run_unit, jobs, bar, retry, max_restarts, restarts)
    if workers == 1:
        return run_inline(run_unit, jobs, bar, steps)
    return run_pool(run_unit, jobs, workers, bar, retry, max_restarts, restarts)


# --- Ray: the same units (and sweep cells) as tasks on a Ray cluster --------------------
# `ray` is imported only here, inside functions: only `--backend ray` needs it.


@contextlib.contextmanager
def ray_session(address: str | None = None) -> Iterator[None]:
    """Joins the Ray cluster at `address` (or $RAY_ADDRESS), else starts a local instance
    for the duration; an already-initialized Ray (a caller's cluster) is used as it is."""
    import logging

    import ray

    if ray.is_initialized():
        yield
        return
    import rlsnac

    root = os.path.dirname(os.path.dirname(os.path.abspath(rlsnac.__file__)))  # holds rlsnac/
    env = {"PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    ray.init(
        address=address or os.environ.get("RAY_ADDRESS") or None,
        include_dashboard=False,
        logging_level=logging.ERROR,
        log_to_driver=False,
        runtime_env={"env_vars": env},
    )
    quiet = _quiet_ray_errors() if not os.environ.get(RAY_LOGS_ENV) else contextlib.nullcontext()
    with quiet:  # around the shutdown too: Ray's error listener prints until it is joined
        try:
            yield
        finally:
            ray.shutdown()


#: Set (to anything) to see Ray's own messages; by default a run prints only its own lines.
RAY_LOGS_ENV = "RLSNAC_RAY_LOGS"


@contextlib.contextmanager
def _quiet_ray_errors() -> Iterator[None]:
    """Silences the messages Ray's driver thread prints when a raylet or worker dies (a
    raylet's last 20 log lines, unasked): the run says in one line what it restarted.

    Ray prints them through `ray._private.worker.print_to_stdstream`, looked up at each
    call, so replacing that function for the session is enough; lines that are not from
    a raylet still pass."""
    from ray._private import worker

    original = getattr(worker, "print_to_stdstream", None)
    if original is None:  # another Ray version: leave its printing alone
        yield
        return

    def filtered(data, ignore_prefix: bool = False):
        if data.get("pid") == "raylet":
            return
        original(data, ignore_prefix)

    worker.print_to_stdstream = filtered
    try:
        yield
    finally:
        worker.print_to_stdstream = original


def ray_cpus() -> int:
    """CPUs of the Ray cluster this process is connected to."""
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _ray_unit(run_unit: RunUnit, job, unit_index: int) -> dict:
    """Runs one unit in a Ray worker. `ray.cancel(ref, force=False)` calls this process's
    SIGINT handler (on its main thread, where a task runs): here that sets the unit's stop
    flag, so the unit checkpoints at its next step boundary and returns, as in the pool."""
    stop = threading.Event()
    with sigint_sets(stop):
        return run_unit(job, unit_index, stop=stop, on_progress=lambda i, t: None)


#: After Ctrl-C: how long (s) the units have to checkpoint and return before their tasks
#: are killed (their older checkpoints stay) and KeyboardInterrupt is raised.
RAY_STOP_GRACE = 30.0


def _ray_died(err) -> bool:
    import ray.exceptions as rex

    kinds = tuple(
        getattr(rex, n)
        for n in ("WorkerCrashedError", "NodeDiedError", "ActorDiedError", "LocalRayletDiedError",
                  "OutOfMemoryError", "TaskUnschedulableError", "ObjectLostError")
        if hasattr(rex, n)
    )  # fmt: skip
    return isinstance(err, kinds)


def _ray_death(err, unit_index: int, trial_ids: list[int]) -> str:
    """'the Ray node of unit 1 (trial 1) died (NodeDiedError: Task failed because ...)':
    what died, and the first sentence of Ray's message."""
    import ray.exceptions as rex

    kind = type(err).__name__
    node = isinstance(err, getattr(rex, "NodeDiedError", ())) or "node" in kind.lower()
    text = (str(err).strip().splitlines() or [""])[0].split(". ")[0].rstrip(".")
    what = "node" if node else "worker"
    return (f"the Ray {what} of unit {unit_index} ({_trials_text(trial_ids)}) died "
            f"({kind}{': ' + text if text else ''})")  # fmt: skip


def run_ray(
    run_unit: RunUnit,
    jobs: list,
    bar,
    retry: Callable | None = None,
    max_restarts: int = 0,
    restarts: list | None = None,
) -> list[dict]:
    """Runs each unit as a Ray task (inside `ray_session`); a task whose worker or node
    died runs again from its unit's last checkpoint (`retry`), at most `max_restarts`
    times per run (Ray itself never retries: `max_retries=0`). Ctrl-C asks every unit to
    checkpoint and return (each result then says `interrupted`; a unit that had not
    started yet comes back as `{"interrupted": True, "t": None}`); a unit that does not
    within `RAY_STOP_GRACE` s is killed and KeyboardInterrupt raised."""
    import ray
    from ray.exceptions import TaskCancelledError

    task = ray.remote(max_retries=0, num_cpus=1)(_ray_unit)
    restarts = [] if restarts is None else restarts
    jobs = list(jobs)
    outs: list[dict | None] = [None] * len(jobs)
    stop = threading.Event()
    stopping_since = None
    refs = {task.remote(run_unit, job, i): i for i, job in enumerate(jobs)}
    try:
        with sigint_sets(stop):
            while refs:
                if stop.is_set() and stopping_since is None:
                    stopping_since = time.monotonic()
                    _, running = ray.wait(list(refs), num_returns=len(refs), timeout=0)
                    for ref in running:  # (never a finished one: see `_cancel`)
                        ray.cancel(ref, force=False)
                if stopping_since is not None and (
                    time.monotonic() - stopping_since > RAY_STOP_GRACE
                ):
                    raise KeyboardInterrupt
                done, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
                for ref in done:
                    i = refs.pop(ref)
                    try:
                        outs[i] = ray.get(ref)
                    except Exception as err:  # noqa: BLE001 - sorted out just below
                        if stop.is_set() and isinstance(err, TaskCancelledError):
                            outs[i] = {"interrupted": True, "t": None}
                            continue
                        if not _ray_died(err):
                            raise
                        dead = _ray_death(err, i, jobs[i].trial_ids)
                        _restart_or_fail(dead, [i], jobs, None if stop.is_set() else retry,
                                         restarts, max_restarts)  # fmt: skip
                        refs[task.remote(run_unit, jobs[i], i)] = i
                if bar is not None:  # units report no progress from Ray: count finished ones
                    done_steps = sum(
                        len(j.trial_ids) * o["t"]
                        for j, o in zip(jobs, outs, strict=True)
                        if o and o["t"] is not None
                    )
                    bar.update(done_steps - bar.n)
    except BaseException:
        _cancel(refs)
        raise
    return outs


def ray_map(fn: Callable, items: dict, finished: Callable, address: str | None = None) -> None:
    """`finished(key, fn(args))` for each `key: args` of `items`, computed as Ray tasks and
    reported as they finish; a task whose worker died is retried by Ray (a cell is a pure
    function of its config)."""
    with ray_session(address):
        import ray

        task = ray.remote(max_retries=3, num_cpus=1)(fn)
        refs = {task.remote(args): key for key, args in items.items()}
        try:
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    finished(refs.pop(ref), ray.get(ref))
        except BaseException:
            _cancel(refs)
            raise


def _ray_batch(fn: Callable, items: list) -> list:
    return [fn(x) for x in items]


def ray_imap(fn: Callable, items: list, chunksize: int = 1) -> Iterator:
    """`fn(item)` for each of `items`, yielded in order, computed (inside `ray_session`) as
    Ray tasks of `chunksize` items each: `multiprocessing.Pool.imap` on a cluster. `fn` must
    be a pure function of its item (a task whose worker died is retried by Ray)."""
    import ray

    task = ray.remote(max_retries=3, num_cpus=1)(_ray_batch)
    fn_ref = ray.put(fn)
    step = max(1, int(chunksize))
    refs = [task.remote(fn_ref, items[k : k + step]) for k in range(0, len(items), step)]
    fetched = 0
    try:
        for ref in refs:
            yield from ray.get(ref)
            fetched += 1
    finally:
        _cancel(refs[fetched:])


def _cancel(refs) -> None:
    """Kills the tasks of `refs` that have not finished. A finished task is never
    cancelled: Ray 2.61 can abort the driver ('Tried to complete task that was not
    pending', task_manager.cc) when a task is cancelled as it completes."""
    import ray

    refs = list(refs)
    if not refs:
        return
    _, pending = ray.wait(refs, num_returns=len(refs), timeout=0)
    for ref in pending:
        ray.cancel(ref, force=True)

"""The Ray executor: the same units (and sweep cells, limit-search jobs) as tasks on a Ray
cluster. `ray` is imported only inside functions: only `--backend ray` needs it.

Layer: training.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterator

from rlsnac.training.backend_common import RunUnit, restart_or_fail, sigint_sets, trials_text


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
    quiet = quiet_ray_errors() if not os.environ.get(RAY_LOGS_ENV) else contextlib.nullcontext()
    with quiet:  # around the shutdown too: Ray's error listener prints until it is joined
        try:
            yield
        finally:
            ray.shutdown()


#: Set (to anything) to see Ray's own messages; by default a run prints only its own lines.
RAY_LOGS_ENV = "RLSNAC_RAY_LOGS"


@contextlib.contextmanager
def quiet_ray_errors() -> Iterator[None]:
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
    return (f"the Ray {what} of unit {unit_index} ({trials_text(trial_ids)}) died "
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
                        restart_or_fail(dead, [i], jobs, None if stop.is_set() else retry,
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

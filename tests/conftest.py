"""Fixtures shared by the test files.

`tests/mutants/` (the "test for the tests", `python -m tests.mutants`) is not part of the
suite: it runs the suite itself on mutated copies of the repository.
"""

import contextlib
import os
import secrets
import sys

import pytest

collect_ignore = ["mutants"]

# One BLAS/OpenMP thread a test process, and one rasterizer thread for Mesa's llvmpipe (set
# before numpy, torch, numba or GL is loaded; the test's subprocesses inherit it): under
# `-n` the xdist workers already fill the cores, and threads on top of them wait for each
# other (the limit's grid value iteration ran ~7x slower so on 2 busy cores; a render test
# used ~5 % more CPU with llvmpipe's two threads). A value the user set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# Bytecode caches on, in this process and the test's subprocesses, even where
# PYTHONDONTWRITEBYTECODE is set (as in many container images): the suite starts over a
# hundred Python processes, and without the caches each one compiled the package's sources
# again, and every test process re-rewrote the tests' asserts. They go to the repository's
# own (ignored) __pycache__ folders, beside numba's cache.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False

# Ray (2.61) authenticates every connection to a cluster with a token, and makes one in
# ~/.ray/auth_token on a bare `ray.init()`, logging a line the tests of one-line output
# would see; `ray start` refuses to start without one. One token for this test process and
# its subprocesses, in the environment: the tests neither read nor write the user's.
os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(32))

from _helpers import SIMS, ray_start_cluster, wait_until, warm_kernels  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _numba_cache_filled(tmp_path_factory):
    """Under xdist, the workers first compile (or load) the package's kernels between
    them, then start their tests: from a cold cache (a fresh clone) each worker would
    otherwise compile the kernels its first tests need, the same ones at once, each its
    own copy. Jobs: the first lock-step learner through the compiled kinematic loop, every
    lock-step learner step by step. A worker claims the next unclaimed job (a file made
    with O_EXCL in the run's temp folder, which the workers share), so the longest compile
    does not decide the split; then it waits until every job is done. A warm cache makes
    this a load."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers < 2 or not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    from rlsnac.learners.registry import LEARNERS

    lock_step = [algo for algo, e in LEARNERS.items() if e.trial_trainer is None]
    jobs = [(lock_step[0], True), *((a, False) for a in lock_step[1:]), (lock_step[0], False)]
    folder = tmp_path_factory.getbasetemp().parent / "kernels"  # pytest-N/, beside popen-gw*
    folder.mkdir(exist_ok=True)
    for i, (algo, kinematic) in enumerate(jobs):
        try:
            os.close(os.open(folder / f"{i}.claimed", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue  # another worker's
        try:
            warm_kernels(algo, kinematic)
        except Exception:  # noqa: BLE001 - only a cache filler: the tests report failures
            pass
        finally:
            (folder / f"{i}.done").touch()
    done = lambda: all((folder / f"{i}.done").exists() for i in range(len(jobs)))  # noqa: E731
    wait_until(done, "the other workers' kernels", 120, interval=0.05, fail=False)


@pytest.fixture(scope="session")
def gl():
    """Skips a rendering test only when offscreen GL was tried here and failed."""
    from rlsnac.sims.mujoco_camera import RenderError, check_gl

    try:
        check_gl()
    except RenderError as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")


@pytest.fixture(params=SIMS)
def sim(request):
    """Each simulator in turn (node ids `test[kinematic]`, `test[mujoco]`); a test that
    parametrizes `sim` itself overrides this."""
    return request.param


NO_RAY = "ray is not installed (pip install -e '.[ray]')"


class _SuiteRayCluster:
    """The suite's one two-node `ray start` cluster (1 CPU a node), this process connected
    to it: started for the first test that takes `ray_cluster`, stopped after the last test
    of a run of the xdist group "ray" (an idle cluster's monitors would go on using CPU until
    the session's end), started again if a later test takes it."""

    def __init__(self) -> None:
        self._stack: contextlib.ExitStack | None = None
        self.cluster = None

    def get(self):
        if self._stack is None:
            ray = pytest.importorskip("ray", reason=NO_RAY)
            stack = contextlib.ExitStack()
            self.cluster = stack.enter_context(ray_start_cluster(nodes=2, cpus=1))
            stack.callback(ray.shutdown)
            ray.init(address=self.cluster.address, log_to_driver=False)
            self._stack = stack
        return self.cluster

    def stop(self) -> None:
        if self._stack is not None:
            stack, self._stack, self.cluster = self._stack, None, None
            stack.close()  # every process of it is stopped (`ray_start_cluster`)


_SUITE_RAY = _SuiteRayCluster()


@pytest.fixture
def ray_cluster():
    """The suite's Ray cluster with both its nodes alive: one a test killed is replaced
    first. A test taking it is marked `xdist_group("ray")`: one such test at a time, all on
    one xdist worker, one after another."""
    import ray

    cluster = _SUITE_RAY.get()
    if len(cluster.raylets()) < 2:
        cluster.add_node()
    wait_until(lambda: len([n for n in ray.nodes() if n["Alive"]]) == 2, "two live Ray nodes", 60)
    return cluster


def _in_ray_group(item) -> bool:
    marker = item.get_closest_marker("xdist_group") if item is not None else None
    return marker is not None and "ray" in (*marker.args, *marker.kwargs.values())


def pytest_runtest_teardown(item, nextitem):
    """The suite's Ray cluster stops after the last test of a run of the "ray" group."""
    if _in_ray_group(item) and not _in_ray_group(nextitem):
        _SUITE_RAY.stop()


def pytest_sessionfinish(session):
    _SUITE_RAY.stop()

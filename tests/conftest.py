"""Fixtures shared by the test files.

`tests/mutants/` (the "test for the tests", `python -m tests.mutants`) is not part of the
suite: it runs the suite itself on mutated copies of the repository.
"""

import os
import sys

import pytest

collect_ignore = ["mutants"]

# One BLAS/OpenMP thread a test process (set before numpy, torch or numba is imported; the
# test's subprocesses inherit it): under `-n` the xdist workers already fill the cores, and
# BLAS threads on top of them wait for each other (the limit's grid value iteration ran
# ~7x slower so on 2 busy cores). A value the user set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# Bytecode caches on, in this process and the test's subprocesses, even where
# PYTHONDONTWRITEBYTECODE is set (as in many container images): the suite starts over a
# hundred Python processes, and without the caches each one compiled the package's sources
# again, and every test process re-rewrote the tests' asserts. They go to the repository's
# own (ignored) __pycache__ folders, beside numba's cache.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False

from _helpers import SIMS  # noqa: E402 - it imports numpy: after the thread settings


@pytest.fixture(scope="session")
def gl():
    """Skips a rendering test only when offscreen GL was tried here and failed."""
    from rlsnac.experiments import videos

    try:
        videos.check_gl()
    except videos.RenderError as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")


@pytest.fixture(params=SIMS)
def sim(request):
    """Each simulator in turn (node ids `test[kinematic]`, `test[mujoco]`); a test that
    parametrizes `sim` itself overrides this."""
    return request.param

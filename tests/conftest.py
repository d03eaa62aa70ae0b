"""Fixtures shared by the test files.

`tests/mutants/` (the "test for the tests", `python -m tests.mutants`) is not part of the
suite: it runs the suite itself on mutated copies of the repository.
"""

import pytest

collect_ignore = ["mutants"]


@pytest.fixture(scope="session")
def gl():
    """Skips a rendering test only when offscreen GL was tried here and failed."""
    from rlsnac.experiments import videos

    try:
        videos.check_gl()
    except videos.RenderError as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")

"""A test for the tests: plant known bugs in copies of the repository, the suite must catch them.

    python -m tests.mutants            # every mutant; exits 1 if one survives
    python tests/mutants/run.py --only sweep-ignores-grid --keep

Not part of the default pytest run (tests/conftest.py ignores this folder).
"""

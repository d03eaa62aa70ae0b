"""`scripts/limit.py`: the best achievable velocity of each simulator."""

from __future__ import annotations


def limit_main(argv: list[str] | None = None) -> int:
    """`scripts/limit.py`; returns the exit status."""
    from rlsnac.limit import main

    return main(argv)

"""`scripts/docs.py`: the docs' tables and numbers, regenerated from the committed data."""

from __future__ import annotations

import sys
from pathlib import Path

from rlsnac.cli.arguments import Parser
from rlsnac.core.errors import UsageError


def docs_main(argv: list[str] | None = None) -> int:
    """`scripts/docs.py`; returns the exit status (`--check`: 1 if anything is stale)."""
    from tools.docs.numbers import ROOT, check_pages, write_pages

    p = Parser(
        prog="docs.py",
        description="Write every generated table and number of README.md and docs/*.md from "
        "the committed data (renders/*.json, renders/*.csv, rlsnac/data/limits.json, "
        "renders/timings.json); see tools/docs/numbers.py for the markers.",
    )
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    p.add_argument("--root", type=Path, default=ROOT, help="the checkout (this one)")
    try:
        args = p.parse_args(argv)
        stale = check_pages(args.root) if args.check else write_pages(args.root)
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    except (KeyError, OSError, ValueError) as err:
        print(f"{p.prog}: error: a marker or a data file: {err}", file=sys.stderr)
        return 2
    for s in stale:
        word = "stale" if args.check else "updated"
        print(
            f"{s.page}: {word}: <!-- {s.marker} -->", file=sys.stderr if args.check else sys.stdout
        )
    if args.check and stale:
        print(f"{p.prog}: {len(stale)} stale; run python scripts/docs.py", file=sys.stderr)
        return 1
    return 0

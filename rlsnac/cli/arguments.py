"""What every command shares: the one-line argparse and the typed flag parsers.

Usage errors print one line on stderr (`<prog>: error: <what is wrong>`) and
exit with status 2, before anything is written.
"""

from __future__ import annotations

import argparse
import math
import os

from rlsnac.core.errors import UsageError

__all__ = ["Parser", "finite_float", "nonneg_int", "positive_int"]


class Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit 2."""

    def error(self, message: str):  # noqa: D401 - argparse's name
        raise UsageError(message)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def nonneg_int(text: str) -> int:
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative; expected an integer >= 0")
    return value


def positive_int(text: str) -> int:
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return value


def note_workers(asked: int | None, used: int, why: str) -> None:
    """One line on stderr when fewer processes than `--workers` asked for will run."""
    import sys

    if asked is not None and used < asked:
        print(f"note: --workers {asked} reduced to {used}: {why}", file=sys.stderr)


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def nonneg_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative; expected a number >= 0")
    return value


def add_backend_flags(p: argparse.ArgumentParser, what: str) -> None:
    """--backend local|ray and --address (for --backend ray)."""
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help=f"where the {what} run: local processes (default) or a Ray cluster; "
        "results do not depend on it",
    )
    p.add_argument(
        "--address",
        help="--backend ray: the cluster to join (default: $RAY_ADDRESS, else a local Ray "
        "instance started for this run)",
    )


def backend_address(args: argparse.Namespace) -> str | None:
    """The Ray address to join, or None (start a local instance); UsageError if misused."""
    if args.address is not None and args.backend != "ray":
        raise UsageError("--address applies to --backend ray")
    if args.backend != "ray":
        return None
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    try:
        import ray  # noqa: F401
    except ImportError:
        raise UsageError('--backend ray needs the ray package: pip install -e ".[ray]"') from None
    return address

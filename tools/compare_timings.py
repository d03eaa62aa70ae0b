"""`scripts/compare.py`: the package's comparison (`rlsnac.cli.compare`), plus `--write-timings`.

`--write-timings` records each trained learner's seconds per 100k trial-steps, after the
comparison has run and written its files, in the committed `renders/timings.json` (which
the docs quote), and copies the comparison's seconds into the package's
`rlsnac/data/compare_seconds.json`, from which `rlsnac.experiments.comparison` estimates a
comparison's duration (the package reads nothing of the checkout).
"""

from __future__ import annotations

import os
import sys

from rlsnac.cli.compare import compare_main as package_compare_main
from rlsnac.cli.compare import compare_parser
from rlsnac.core.atomic_files import write_json_atomic
from rlsnac.core.errors import UsageError
from rlsnac.core.result_files import read_results
from rlsnac.experiments.comparison import COMPARE_SECONDS, LEARNER_SET
from tools.timings import TIMINGS_FILE, read_timings, record_timings

__all__ = ["compare_main", "compare_seconds", "write_compare_seconds"]

_FLAG = "--write-timings"


def compare_seconds(timings: dict[str, dict]) -> dict:
    """The contents of `rlsnac/data/compare_seconds.json` for these timings entries: each
    `compare.<sim>.<key>` value (s per 100k trial-steps, or None), by sim and key."""
    out: dict = {
        "about": "Seconds per 100k trial-steps of each learner in a comparison, for "
        "scripts/compare.py's expected duration: the compare.<sim>.<key> values of the "
        "repository's renders/timings.json (written with them by scripts/compare.py "
        "--write-timings). A rough guide: taken on a shared 2-core machine.",
        "unit": "s per 100k trial-steps",
    }
    for key in sorted(timings):
        parts = key.split(".", 2)
        if len(parts) == 3 and parts[0] == "compare":
            out.setdefault(parts[1], {})[parts[2]] = timings[key].get("value")
    return out


def write_compare_seconds(
    timings_path: str | os.PathLike = TIMINGS_FILE, path: str | os.PathLike = COMPARE_SECONDS
) -> None:
    """Rewrites the package's copy of the comparison seconds from the timings file."""
    write_json_atomic(path, compare_seconds(read_timings(timings_path)))


def _record(args, argv: list[str]) -> None:
    """The trained learners' timings of the comparison `args` ran, from its written files."""
    meta = read_results(args.out / f"compare_{args.sim}.json")
    entries = {
        f"compare.{args.sim}.{k}": {
            "value": round(v["wall_s_per_100k"], 3), "unit": "s per 100k trial-steps",
            "what": f"{k} in a {args.sim} comparison: wall time of its run over its "
            f"trial-steps x 100k, {v['workers']} worker process(es)",
            "command": "python scripts/compare.py " + " ".join(argv),
        }
        for k, v in meta["learners"].items()
        # not the learners --merge kept from the existing files: their runs are older
        if k in (args.learners or LEARNER_SET)
        and v.get("run") in ("trained", "resumed") and "wall_s_per_100k" in v
    }  # fmt: skip
    record_timings(entries, TIMINGS_FILE)
    write_compare_seconds(TIMINGS_FILE, COMPARE_SECONDS)
    print(f"recorded {len(entries)} timings in {TIMINGS_FILE}")


def compare_main(argv: list[str] | None = None) -> int:
    """`scripts/compare.py`; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    p = compare_parser()
    p.add_argument(
        _FLAG, action="store_true",
        help="record each trained learner's seconds per 100k trial-steps in "
        "renders/timings.json (what the docs and the next comparison's ETA read)",
    )  # fmt: skip
    try:
        args = p.parse_args(argv)
        drawn = [f for f, on in (("--from-data", args.from_data is not None),
                                 ("--fig1", args.fig1 is not None),
                                 ("--regret", args.regret is not None)) if on]  # fmt: skip
        if args.write_timings and drawn:
            raise UsageError(f"{_FLAG} records a training run's timings; {drawn[0]} trains none")
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    command = "python scripts/compare.py " + " ".join(argv)  # an interrupted run's, all flags
    status = package_compare_main([a for a in argv if a != _FLAG], command=command)
    if status == 0 and args.write_timings:
        _record(args, argv)
    return status

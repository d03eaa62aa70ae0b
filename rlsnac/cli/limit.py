"""`rlsnac.cli.limit`: the committed limits replayed, and learned policies measured against them.

`--replay RUN_DIR...` plays trained policies under motor noise (and, with
`--update-limits`, raises the limit if one is faster); `--remeasure` plays the records on
file again under the installed engine (`rlsnac.experiments.limit.replay`). The searches
that made the limits are not part of the package: `scripts/limit.py` in the repository
runs them (tools/limit/), with these two modes as well.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rlsnac.cli.arguments import Parser, nonneg_int, positive_int
from rlsnac.core.errors import UsageError
from rlsnac.core.limits_file import LIMITS_FILE, RefusedUpdate, committed_entry
from rlsnac.sims.registry import SIMULATORS


def limit_parser() -> argparse.ArgumentParser:
    """The flags of the replays (the repository's searches add theirs to this parser)."""
    p = Parser(
        prog="limit.py",
        description="The best achievable average forward velocity (cm per control step) of "
        "the crawler in each simulator; see docs/robot.md for the methods.",
    )
    p.add_argument("--sim", choices=list(SIMULATORS), required=True, help="simulator")
    p.add_argument("--json", type=Path, default=None, help="write the full result here")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes (2)")
    p.add_argument(
        "--replay", nargs="+", type=Path, metavar="RUN_DIR",
        help="instead of the searches: replay every trial's final policy of these "
        "scripts/train.py runs under motor noise and re-measure the fastest "
        "(rlsnac/experiments/limit/replay.py); with --update-limits it raises the limit if faster",
    )  # fmt: skip
    p.add_argument(
        "--greedy", action="store_true",
        help="--replay: play each policy's most likely action instead of sampling it",
    )  # fmt: skip
    p.add_argument(
        "--remeasure", action="store_true",
        help="instead of the searches: replay every record on file that keeps its policy, "
        "over its own seeds, under the installed MuJoCo; print old and new values; with "
        "--update-limits store them (after an engine upgrade)",
    )  # fmt: skip
    p.add_argument(
        "--update-limits",
        action="store_true",
        help=f"store the result's summary under the sim's key in {LIMITS_FILE.name} "
        "(refused, exit status 1, if it would lower a value on record)",
    )
    return p


def check_measure_args(args: argparse.Namespace, search_flags: Sequence[str] = ()) -> None:
    """Refuses flag combinations of the replays that cannot work, before anything runs.
    `search_flags`: the flags of the repository's searches that are set (tools/limit/cli.py);
    `--remeasure` refuses them too."""
    if args.json is not None and args.json.is_dir():
        raise UsageError(f"--json {args.json} is a directory; expected a file path")
    if args.greedy and args.replay is None:
        raise UsageError("--greedy applies to --replay (the searches' policies are deterministic)")
    if args.remeasure:
        other = [f for f, on in (("--replay", args.replay is not None), ("--greedy", args.greedy),
                                 ("--json", args.json is not None)) if on]  # fmt: skip
        other += list(search_flags)
        if other:
            raise UsageError(f"--remeasure replays the records on file; drop {', '.join(other)}")
        if not SIMULATORS[args.sim].engines:
            raise UsageError(f"--remeasure: --sim {args.sim} has no engine release to change; "
                             "its records are remade by its search")  # fmt: skip
    if args.replay is not None:
        bad = [str(r) for r in args.replay if not r.is_dir()]
        if bad:
            raise UsageError(f"--replay {' '.join(bad)}: not a directory")
        # The one simulator whose limit is exact (value iteration over all its policies,
        # docs/robot.md): a fact of its limit, not of its entry in the registry.
        if args.update_limits and args.sim == "kinematic":
            raise UsageError(
                "--update-limits with --replay --sim kinematic: the kinematic limit is exact "
                "(value iteration over all policies); a replay cannot raise it"
            )


def _replay(args: argparse.Namespace, prog: str) -> int:
    """`--replay`: measure learned policies; print a table; store the best if asked."""
    from rlsnac.core.atomic_files import write_json_atomic
    from rlsnac.core.limits_file import known_limit
    from rlsnac.experiments.limit.replay import ReplaySettings, replay_runs, store_replay

    try:
        result = replay_runs(
            args.replay, args.sim, ReplaySettings(workers=args.workers, greedy=args.greedy),
            seed=args.seed, log=lambda m: print(m, file=sys.stderr, flush=True),
        )  # fmt: skip
    except (UsageError, ValueError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    limit = known_limit(args.sim)
    print("| run | algo | screening, per trial (cm/step) |\n| --- | --- | --- |")
    for run, r in result["runs"].items():
        print(f"| {run} | {r['algo']} | " + ", ".join(f"{v:.4f}" for v in r["per_trial"]) + " |")
    b = result["best"]
    print(f"best: {b['run']} trial {b['trial']} ({b['algo']}): {b['mean']:.4f} ± {b['se']:.4f} "
          f"over {len(b['per_seed'])} fresh seeds (screening {b['screening']:.4f}); "
          f"limit on file {limit if limit is None else f'{limit:.4f}'}")  # fmt: skip
    if args.json is not None:
        write_json_atomic(args.json, result)
    if args.update_limits:
        try:
            entry = store_replay(result)
        except RefusedUpdate as err:
            print(f"{prog}: refused: {err}", file=sys.stderr)
            return 1
        print(f"limits.json: {args.sim} limit {entry['limit']:.4f} ({entry['limit_source']})")
    return 0


def _remeasure(args: argparse.Namespace, prog: str) -> int:
    """`--remeasure`: the records on file played again; a table of old and new values."""
    from rlsnac.experiments.limit.replay import remeasure_records

    try:
        rows = remeasure_records(args.sim, write=args.update_limits)
    except UsageError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    print("| record | on file | now | made with |\n| --- | --- | --- | --- |")
    for r in rows:
        new = "dropped: no policy kept" if r["new"] is None else repr(r["new"])
        print(f"| {r['key']} | {r['old']!r} | {new} | {r['engine_was'] or 'not recorded'} |")
    if args.update_limits:
        entry = committed_entry(args.sim) or {}
        print(f"limits.json: {args.sim} limit {entry.get('limit')!r} "
              f"({entry.get('limit_source')})")  # fmt: skip
    return 0


def run_measure(args: argparse.Namespace, prog: str) -> int:
    """Runs `--remeasure` or `--replay` (checked by `check_measure_args`); the exit status."""
    return _remeasure(args, prog) if args.remeasure else _replay(args, prog)


def limit_main(argv: list[str] | None = None) -> int:
    """`rlsnac.cli.limit`: `--replay` or `--remeasure`; returns the exit status."""
    parser = limit_parser()
    try:
        args = parser.parse_args(argv)
        check_measure_args(args)
        if args.replay is None and not args.remeasure:
            raise UsageError(
                "give --replay RUN_DIR... or --remeasure; the limit searches are the "
                "repository's scripts/limit.py (tools/limit/), not part of the package"
            )
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    return run_measure(args, parser.prog)


def main(argv: list[str] | None = None) -> int:
    """The console script `rlsnac-limit` and `python -m rlsnac.cli.limit`: `limit_main`."""
    return limit_main(argv)


if __name__ == "__main__":
    sys.exit(main())

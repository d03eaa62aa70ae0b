"""`scripts/limit.py`: the best achievable velocity of each simulator.

The searches are `rlsnac.experiments.limit`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path

from rlsnac.cli._args import (
    Parser,
    UsageError,
    add_backend_flags,
    backend_address,
    nonneg_int,
    positive_int,
)
from rlsnac.core.limits_file import LIMITS_FILE, RefusedUpdate, committed_entry
from rlsnac.experiments.limit import SEARCHES
from rlsnac.sims.registry import SIMULATORS


def limit_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="limit.py",
        description="The best achievable average forward velocity (cm per control step) of "
        "the crawler in each simulator; see rlsnac/experiments/limit/ for the methods.",
    )
    p.add_argument("--sim", choices=list(SIMULATORS), required=True, help="simulator")
    p.add_argument("--json", type=Path, default=None, help="write the full result here")
    p.add_argument("--quick", action="store_true", help="coarse settings (a few seconds)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes (2)")
    p.add_argument(
        "--max-len",
        type=positive_int,
        default=None,
        help="mujoco: run every primitive cycle up to this length (8; 4 with --quick)",
    )
    p.add_argument(
        "--kinematic-json",
        type=Path,
        default=None,
        help="mujoco: take the logistic theta from this --sim kinematic --json file "
        "(default: the committed rlsnac/data/limits.json)",
    )
    add_backend_flags(p, "MuJoCo episodes")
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


def _check_args(args: argparse.Namespace) -> None:
    """Refuses flag combinations that cannot work, before anything runs."""
    if args.json is not None and args.json.is_dir():
        raise UsageError(f"--json {args.json} is a directory; expected a file path")
    if args.update_limits and args.quick:
        raise UsageError("--update-limits with --quick would store coarse values; drop one")
    if args.sim not in SEARCHES and args.replay is None:
        raise UsageError(
            f"--sim {args.sim} has no limit search (searches: {', '.join(SEARCHES)}); "
            "--replay RUN measures a trained policy on it"
        )
    if args.sim == "kinematic" and (args.max_len is not None or args.kinematic_json):
        bad = "--max-len" if args.max_len is not None else "--kinematic-json"
        raise UsageError(f"{bad} applies to --sim mujoco, not kinematic")
    if args.greedy and args.replay is None:
        raise UsageError("--greedy applies to --replay (the searches' policies are deterministic)")
    if args.remeasure:
        other = [f for f, on in (("--replay", args.replay is not None), ("--quick", args.quick),
                                 ("--greedy", args.greedy), ("--json", args.json is not None),
                                 ("--max-len", args.max_len is not None),
                                 ("--kinematic-json", args.kinematic_json is not None),
                                 ("--backend ray", args.backend != "local")) if on]  # fmt: skip
        if other:
            raise UsageError(f"--remeasure replays the records on file; drop {', '.join(other)}")
        if not SIMULATORS[args.sim].engines:
            raise UsageError(f"--remeasure: --sim {args.sim} has no engine release to change; "
                             "its records are remade by its search")  # fmt: skip
    if args.replay is not None:
        bad = [str(r) for r in args.replay if not r.is_dir()]
        if bad:
            raise UsageError(f"--replay {' '.join(bad)}: not a directory")
        if args.quick or args.max_len is not None or args.kinematic_json is not None:
            raise UsageError("--replay runs no search: drop --quick, --max-len, --kinematic-json")
        if args.backend != "local":
            raise UsageError("--replay runs in local processes; drop --backend ray")
        if args.update_limits and args.sim == "kinematic":
            raise UsageError(
                "--update-limits with --replay --sim kinematic: the kinematic limit is exact "
                "(value iteration over all policies); a replay cannot raise it"
            )
    if args.sim == "kinematic" and args.backend != "local":
        raise UsageError(
            "--backend ray applies to --sim mujoco (the kinematic search is vectorized "
            "in this process)"
        )
    args.address = backend_address(args)
    if args.kinematic_json is not None and not args.kinematic_json.is_file():
        raise UsageError(f"--kinematic-json {args.kinematic_json} is not a file")


def _run(args: argparse.Namespace) -> tuple[dict, str]:
    """Runs the search of `args.sim`; (the JSON-ready result, its text table)."""
    from rlsnac.experiments.limit.progress import Progress

    def write(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    progress = Progress(write, bars=sys.stderr.isatty())
    if args.sim == "kinematic":
        from rlsnac.experiments.limit.kinematic import (
            QUICK_KINEMATIC,
            KinematicSettings,
            kinematic_limits,
        )
        from rlsnac.experiments.limit.report import format_kinematic

        settings = QUICK_KINEMATIC if args.quick else KinematicSettings()
        settings = dataclasses.replace(settings, workers=args.workers)
        result = kinematic_limits(settings, seed=args.seed, log=progress)
        return result, format_kinematic(result)
    from rlsnac.experiments.limit.mujoco import QUICK_MUJOCO, MujocoSettings, mujoco_limits
    from rlsnac.experiments.limit.report import format_mujoco

    settings_m = QUICK_MUJOCO if args.quick else MujocoSettings()
    settings_m = dataclasses.replace(settings_m, workers=args.workers, backend=args.backend)
    if args.max_len is not None:
        settings_m = dataclasses.replace(settings_m, max_len=args.max_len)
    with contextlib.ExitStack() as stack:
        if args.backend == "ray":
            from rlsnac.training.backend_ray import ray_session

            stack.enter_context(ray_session(args.address))
        result = mujoco_limits(
            settings_m, seed=args.seed, kinematic_json=args.kinematic_json, log=progress
        )
    return result, format_mujoco(result)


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


def limit_main(argv: list[str] | None = None) -> int:
    """`scripts/limit.py`; returns the exit status."""
    parser = limit_parser()
    try:
        args = parser.parse_args(argv)
        _check_args(args)
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    from rlsnac.core.atomic_files import write_json_atomic
    from rlsnac.core.limits_file import update_limits_file

    if args.remeasure:
        return _remeasure(args, parser.prog)
    if args.replay is not None:
        return _replay(args, parser.prog)
    try:
        result, text = _run(args)
    except UsageError as err:  # the library refused an input (e.g. a bad --kinematic-json)
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    result["quick"] = bool(args.quick)
    print(text)
    if args.json is not None:
        write_json_atomic(args.json, result)
    if args.update_limits:
        try:
            update_limits_file(result)
        except RefusedUpdate as err:
            print(f"{parser.prog}: refused: {err}", file=sys.stderr)
            return 1
    return 0

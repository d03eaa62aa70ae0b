"""`scripts/limit.py`: the best achievable velocity of each simulator, searched.

The searches are `tools.limit`; `--replay` and `--remeasure` are the package's
(`rlsnac.cli.limit`), whose flags this command shares. `--update-limits` after a search
writes its summary into the committed `rlsnac/data/limits.json` (`tools.limit.store`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path

from rlsnac.cli.arguments import add_backend_flags, backend_address
from rlsnac.cli.limit import check_measure_args, run_measure
from rlsnac.cli.limit import limit_parser as measure_parser
from rlsnac.core.errors import UsageError
from rlsnac.core.limits_file import RefusedUpdate
from tools.limit.progress import Progress


def _kinematic(args: argparse.Namespace, progress: Progress) -> tuple[dict, str]:
    from tools.limit.kinematic import QUICK_KINEMATIC, KinematicSettings, kinematic_limits
    from tools.limit.report import format_kinematic

    settings = QUICK_KINEMATIC if args.quick else KinematicSettings()
    settings = dataclasses.replace(settings, workers=args.workers)
    result = kinematic_limits(settings, seed=args.seed, log=progress)
    return result, format_kinematic(result)


def _mujoco(args: argparse.Namespace, progress: Progress) -> tuple[dict, str]:
    from tools.limit.mujoco import QUICK_MUJOCO, MujocoSettings, mujoco_limits
    from tools.limit.report import format_mujoco

    settings = QUICK_MUJOCO if args.quick else MujocoSettings()
    settings = dataclasses.replace(settings, workers=args.workers, backend=args.backend)
    with contextlib.ExitStack() as stack:
        if args.backend == "ray":
            from rlsnac.training.backend_ray import ray_session

            stack.enter_context(ray_session(args.address))
        result = mujoco_limits(
            settings, seed=args.seed, kinematic_json=args.kinematic_json, log=progress
        )
    return result, format_mujoco(result)


@dataclasses.dataclass(frozen=True)
class Search:
    """A simulator's limit search (each is written for its simulator's dynamics)."""

    run: Callable[[argparse.Namespace, Progress], tuple[dict, str]]
    """(args, progress) -> (the JSON-ready result, its text table)."""
    ray: bool
    """Its episodes can run as Ray tasks (`--backend ray`)."""
    reads_kinematic: bool
    """It starts from the kinematic search's theta (`--kinematic-json`)."""
    why_local: str = ""
    """Why it runs in this process (when not `ray`)."""


#: The searches, by simulator: any other registered simulator is measured by `--replay`.
SEARCHES = {
    "kinematic": Search(_kinematic, ray=False, reads_kinematic=False,
                        why_local="the kinematic search is vectorized in this process"),
    "mujoco": Search(_mujoco, ray=True, reads_kinematic=True),
}  # fmt: skip


def limit_parser() -> argparse.ArgumentParser:
    """The package's replay flags and the searches' own."""
    p = measure_parser()
    p.add_argument("--quick", action="store_true", help="coarse settings (a few seconds)")
    p.add_argument(
        "--kinematic-json",
        type=Path,
        default=None,
        help="mujoco: take the logistic theta from this --sim kinematic --json file "
        "(default: the committed rlsnac/data/limits.json)",
    )
    add_backend_flags(p, "MuJoCo episodes")
    return p


def _search_flags(args: argparse.Namespace) -> list[str]:
    """The searches' flags that are set."""
    return [f for f, on in (("--quick", args.quick),
                            ("--kinematic-json", args.kinematic_json is not None),
                            ("--backend ray", args.backend != "local")) if on]  # fmt: skip


def _check_args(args: argparse.Namespace) -> None:
    """Refuses flag combinations that cannot work, before anything runs."""
    if args.update_limits and args.quick:
        raise UsageError("--update-limits with --quick would store coarse values; drop one")
    if args.sim not in SEARCHES and args.replay is None:
        raise UsageError(
            f"--sim {args.sim} has no limit search (searches: {', '.join(SEARCHES)}); "
            "--replay RUN measures a trained policy on it"
        )
    search = SEARCHES.get(args.sim)
    if args.kinematic_json is not None and search is not None and not search.reads_kinematic:
        users = [s for s, e in SEARCHES.items() if e.reads_kinematic]
        raise UsageError(f"--kinematic-json applies to --sim {', '.join(users)}, not {args.sim}")
    check_measure_args(args, _search_flags(args))
    if args.replay is not None:
        if args.quick or args.kinematic_json is not None:
            raise UsageError("--replay runs no search: drop --quick, --kinematic-json")
        if args.backend != "local":
            raise UsageError("--replay runs in local processes; drop --backend ray")
    if search is not None and not search.ray and args.backend != "local":
        users = [s for s, e in SEARCHES.items() if e.ray]
        raise UsageError(f"--backend ray applies to --sim {', '.join(users)} ({search.why_local})")
    args.address = backend_address(args)
    if args.kinematic_json is not None and not args.kinematic_json.is_file():
        raise UsageError(f"--kinematic-json {args.kinematic_json} is not a file")


def limit_main(argv: list[str] | None = None) -> int:
    """`scripts/limit.py`; returns the exit status."""
    parser = limit_parser()
    try:
        args = parser.parse_args(argv)
        _check_args(args)
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2
    if args.remeasure or args.replay is not None:
        return run_measure(args, parser.prog)
    from rlsnac.core.atomic_files import write_json_atomic
    from tools.limit.store import update_limits_file

    def write(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        result, text = SEARCHES[args.sim].run(args, Progress(write, bars=sys.stderr.isatty()))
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

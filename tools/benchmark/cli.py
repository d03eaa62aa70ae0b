"""`scripts/benchmark.py`: the speed table."""

from __future__ import annotations

import sys
from pathlib import Path

from rlsnac.cli.arguments import Parser, positive_int
from rlsnac.core.errors import UsageError
from tools.timings import TIMINGS_FILE


def benchmark_main(argv: list[str] | None = None) -> int:
    """`scripts/benchmark.py`: the speed table (and --json)."""
    from rlsnac.core.atomic_files import write_json_atomic
    from tools.benchmark.report import format_table
    from tools.benchmark.table import SECTIONS, run

    p = Parser(prog="benchmark.py", description="Speed of the simulators, learners and renderer.")
    p.add_argument("--quick", action="store_true", help="short measurements (a smoke test)")
    p.add_argument("--full", action="store_true", help="also time full Fig. 1 reproductions")
    p.add_argument("--repeats", type=positive_int, default=3, help="repeats per figure (3)")
    p.add_argument("--json", type=Path, help="also write the results here")
    p.add_argument(
        "--write-timings", nargs="?", type=Path, const=TIMINGS_FILE, metavar="FILE",
        help="record every row in the timings file the docs quote (default "
        "renders/timings.json), with this machine and today's date",
    )  # fmt: skip
    p.add_argument(
        "--only", nargs="+", choices=SECTIONS, metavar="SECTION",
        help=f"only these sections ({', '.join(SECTIONS)}; with what they need)",
    )  # fmt: skip
    try:
        args = p.parse_args(argv)
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    if args.json is not None and args.json.is_dir():
        print(f"{p.prog}: error: --json {args.json} is a directory; expected a file path",
              file=sys.stderr)  # fmt: skip
        return 2

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    result = run(quick=args.quick, full=args.full, repeats=args.repeats, log=log, only=args.only)
    print(format_table(result))
    if args.json is not None:
        write_json_atomic(args.json, result)
    if args.write_timings is not None:
        from tools.benchmark.report import timing_entries
        from tools.timings import record_timings

        if args.quick:
            print(f"{p.prog}: error: --write-timings with --quick would record smoke-test "
                  "numbers; drop one", file=sys.stderr)  # fmt: skip
            return 2
        cmd = "python scripts/benchmark.py" + (" --full" if args.full else "")
        entries, machine = timing_entries(result, cmd)
        record_timings(entries, args.write_timings, machine=machine)
        print(f"recorded {len(entries)} timings in {args.write_timings}")
    return 0

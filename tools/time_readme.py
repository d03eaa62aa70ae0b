"""`scripts/time_readme.py`: the README's two set-up commands, timed as a newcomer runs them.

Each run clones the checkout's last commit into a temporary folder, makes a new venv there
and runs the command read from README.md, timing its install part and its run part
separately (pip's cache and package index are whatever this machine has).
`--write-timings` records the medians in renders/timings.json (`commands.first_command`,
`commands.test_suite` and its pytest part, `commands.test_suite.pytest`), which the README
quotes, with the machine's speed measured before each run (the bare MuJoCo loop's control
steps/s, the benchmark's "mujoco raw mj_step loop" row): the same suite on a VM half as
fast takes about twice as long, so a time means little without it.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rlsnac.cli.arguments import Parser
from rlsnac.core.errors import UsageError
from tools import ROOT

#: The two commands, by what they do: the README's first and second `pip install` lines.
WHICH = ("demo", "test")
_KEYS = {"demo": "commands.first_command", "test": "commands.test_suite"}
_SETTING = "a clean clone and a new venv"
#: Control steps of the speed probe before each run (~3 s at 1,000 steps/s).
_PROBE_STEPS = 1500


def readme_commands(readme: str) -> dict[str, tuple[str, str]]:
    """{"demo" | "test": (install part, run part)} from the README's fenced `pip install
    -e ... && ...` lines, in the order they appear."""
    lines = re.findall(r"^```bash\n(pip install -e [^\n]*&&[^\n]*)\n```", readme, re.M)
    if len(lines) < 2:
        raise UsageError(
            f"README.md: {len(lines)} fenced `pip install -e ... && ...` lines; 2 needed"
        )
    pairs = zip(WHICH, lines[:2], strict=True)
    return {w: tuple(s.strip() for s in line.split("&&", 1)) for w, line in pairs}


def pytest_summary(output: str) -> tuple[int, int] | None:
    """(passed, failed or errors) from pytest's last summary line, or None if it has none."""
    lines = [ln for ln in output.splitlines() if re.search(r"\d+ passed|\d+ failed", ln)]
    if not lines:
        return None
    count = {
        k.rstrip("s"): int(n) for n, k in re.findall(r"(\d+) (passed|failed|errors?)", lines[-1])
    }
    return count.get("passed", 0), count.get("failed", 0) + count.get("error", 0)


def _timed(cmd: str, cwd: Path, env: dict[str, str], log) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True)
    log.write(f"$ {cmd}\n{p.stdout}{p.stderr}")
    return p.returncode, time.perf_counter() - t0, p.stdout + p.stderr


def time_once(install: str, run: str, root: Path, log) -> dict:
    """A clean clone of `root`'s last commit + a new venv + `install`, then `run`:
    {"install", "run", "total" (s; None after a failed install), "rc", "passed", "failed"}."""
    with tempfile.TemporaryDirectory(prefix="rlsnac-readme-") as tmp:
        clone = Path(tmp) / "rlsnac"
        subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(root), str(clone)], check=True)
        subprocess.run([sys.executable, "-m", "venv", str(clone / ".venv")], check=True)
        env = {**os.environ, "VIRTUAL_ENV": str(clone / ".venv")}
        env["PATH"] = f"{clone / '.venv' / 'bin'}{os.pathsep}{env['PATH']}"
        env.pop("PYTHONPATH", None)
        rc, t_install, _ = _timed(install, clone, env, log)
        if rc != 0:
            return {"rc": rc, "install": t_install, "run": None, "total": None}
        rc, t_run, out = _timed(run, clone, env, log)
    passed, failed = pytest_summary(out) or (None, None)
    return {"rc": rc, "install": t_install, "run": t_run, "total": t_install + t_run,
            "passed": passed, "failed": failed}  # fmt: skip


def machine_rate() -> float | None:
    """This machine's speed just before a run: the bare MuJoCo loop's control steps/s (the
    benchmark's row "mujoco raw mj_step loop"), or None where MuJoCo cannot load."""
    from tools.benchmark.table import raw_loop_rate

    try:
        return raw_loop_rate(_PROBE_STEPS)
    except Exception:  # noqa: BLE001 - a missing GL or MuJoCo: the timing stands without it
        return None


def _median_rate(runs: list[dict]) -> float | None:
    rates = [r["rate"] for r in runs if r.get("rate")]
    return statistics.median(rates) if rates else None


def machine_text(load: float, rate: float | None) -> str:
    """The timings' machine line: CPU, cores, Python, load, speed, setting."""
    from tools.timings import machine_line

    speed = f", its bare MuJoCo loop at {rate:.0f} control steps/s" if rate else ""
    return f"{machine_line()}, load average {load:.1f} at start{speed}, {_SETTING}"


def _entries(which: str, install: str, run: str, runs: list[dict], commit: str) -> dict[str, dict]:
    med = {k: statistics.median(r[k] for r in runs) for k in ("install", "run", "total")}
    span = {k: (min(r[k] for r in runs), max(r[k] for r in runs)) for k in med}
    base = {"unit": "s", "n": len(runs), "command": f"{install} && {run}"}
    base |= {"min": span["total"][0], "max": span["total"][1]}
    rate = _median_rate(runs)
    if rate:  # the machine's speed beside its time: a slower machine takes longer
        base["machine_rate"] = round(rate)
    of = f"median of {len(runs)}, commit {commit}"
    if which == "demo":
        what = (f"the README's first command in a clean clone with a new venv (install "
                f"{med['install']:.0f} s, training and the video {med['run']:.0f} s; "
                f"{of})")  # fmt: skip
        return {_KEYS[which]: {**base, "value": round(med["total"]), "what": what}}
    passed = runs[-1].get("passed")
    what = (f"{install} && {run} in a clean clone with a new venv, the whole suite "
            f"(install {med['install']:.0f} s, pytest {med['run']:.0f} s: {passed} passed; "
            f"{of})")  # fmt: skip
    pytest_what = (f"{run}, the README's test command after its install, in a clean clone "
                   f"with a new venv ({passed} passed; {of}; runs "
                   f"{span['run'][0]:.0f}–{span['run'][1]:.0f} s)")  # fmt: skip
    return {
        _KEYS[which]: {**base, "value": round(med["total"]), "what": what},
        f"{_KEYS[which]}.pytest": {
            **base,
            "command": run,
            "value": round(med["run"]),
            "min": span["run"][0],
            "max": span["run"][1],
            "what": pytest_what,
        },  # fmt: skip
    }


def time_readme_main(argv: list[str] | None = None) -> int:
    """`scripts/time_readme.py`; returns the exit status (1 if a command failed)."""
    from tools.timings import TIMINGS_FILE, read_timings, record_timings

    p = Parser(prog="time_readme.py", description="Time the README's two set-up commands, "
               "each in a clean clone of the last commit with a new venv.")  # fmt: skip
    p.add_argument("which", nargs="+", choices=WHICH, help="which command(s) to time")
    p.add_argument("--repeat", type=int, default=1, help="runs of each command (median)")
    p.add_argument("--write-timings", action="store_true", help=f"record in {TIMINGS_FILE.name}")
    p.add_argument("--log", type=Path, default=None, help="the commands' output (default: none)")
    try:
        args = p.parse_args(argv)
        if args.repeat < 1:
            raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
        commands = readme_commands((ROOT / "README.md").read_text())
    except UsageError as err:
        print(f"{p.prog}: error: {err}", file=sys.stderr)
        return 2
    status, entries, every_run = 0, {}, []
    load = os.getloadavg()[0]
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "-uno"],
                           capture_output=True, text=True).stdout  # fmt: skip
    if dirty:
        print(f"{p.prog}: note: uncommitted changes are not timed (a clone has the last commit)",
              file=sys.stderr)  # fmt: skip
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    known = read_timings()
    for which in args.which:
        last = (known.get(_KEYS[which]) or {}).get("value")
        about = f", about {last:.0f} s each when last measured" if last else ""
        print(
            f"{which}: {args.repeat} run(s) of `{' && '.join(commands[which])}`{about}", flush=True
        )
    with open(args.log or os.devnull, "w") as log:
        print(f"{'command':<6} {'run':>3} {'install s':>10} {'run s':>8} {'total s':>8} "
              f"{'steps/s':>8}  result")  # fmt: skip
        for which in args.which:
            runs = []
            for i in range(args.repeat):
                rate = machine_rate()
                r = time_once(*commands[which], ROOT, log) | {"rate": rate}
                result = f"rc {r['rc']}" + (f", {r['passed']} passed, {r['failed']} failed"
                                            if r.get("passed") is not None else "")  # fmt: skip
                cells = [
                    f"{r[k]:.0f}" if r[k] is not None else "-" for k in ("install", "run", "total")
                ]
                speed = f"{rate:.0f}" if rate else "-"
                print(f"{which:<6} {i + 1:>3} {cells[0]:>10} {cells[1]:>8} {cells[2]:>8} "
                      f"{speed:>8}  {result}", flush=True)  # fmt: skip
                if r["rc"] != 0 or r.get("failed"):
                    status = 1
                runs.append(r)
            every_run += runs
            entries.update(_entries(which, *commands[which], runs, commit) if status == 0 else {})
    if args.write_timings and status:
        print(f"{p.prog}: a command failed; {TIMINGS_FILE.name} not changed", file=sys.stderr)
    elif args.write_timings:
        record_timings(entries, machine=machine_text(load, _median_rate(every_run)))
        print(f"recorded {', '.join(entries)} in {TIMINGS_FILE}")
    return status

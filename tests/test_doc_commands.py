"""Every command shown in the docs runs: at small sizes here, or whole in the slow tier.

The commands are found, not listed: every line of a shell code block (```` ```bash ````,
```` ```sh ````, ```` ```shell ````, ```` ```console ````, an untagged fence, or a block
indented by 4 spaces outside a list) of README.md and docs/*.md (not the history,
`docs/history*.md`, nor files starting with `_`), its `\\` continuations joined, a leading
`$ ` dropped, split at `&&`, `||` and `;` (of a pipe `a | b` only `a` is a command; `b`
filters its output). A test id is the command's `page:line` (`#k`: its k-th part).

**What each command is** (`KINDS`, by its first words; the reasons are in `KINDS`):

* `python scripts/X.py`, `rlsnac-X`, `python -m rlsnac.…`: run (below);
* `pip …`, `python -m pytest …`, `ruff …`, `bash .ci/run`: covered by CI (`.ci/run`
  installs `-e ".[test]"`, every extra, in a new venv, lints and runs pytest);
* `python -m tests.mutants …`: not run (the suite once per planted bug, hours;
  tests/test_mutant_anchors.py checks that each still applies);
* `tensorboard …`, `ray …`, `export NAME=…`, `cmp`/`diff`: not run (a server, a
  cluster's node, an environment setting, a check of files the commands above wrote);
* `python -m rl_zoo3.…`, `python -c "…rl_zoo3…"`: covered by tests/test_clients_doc.py,
  on the page it reads (its `PAGE`); on another page, a failure (move it there);
* `ls`, `cat`, `head`, `tail`, `wc`, `du`, `jq`, `tree`, `file`, `grep`, `python -c …`:
  a read of what the commands above wrote: run as shown (a shell, in the copy, in page
  order); it must exit 0 and print;
* anything else: a failure (add a kind).

**How a command runs.** In a copy of the checkout (its tracked and untracked, not ignored
files, and numba's caches) in a temporary folder, with the copy first on PYTHONPATH: so
`--out renders`, `--update-limits`, `--write-timings` and the default `runs/…` folders
write into the copy, and a later command reads what an earlier one on the same page wrote
(`--resume runs/mj`, `--policy runs/showcase`), as on a reader's machine. The checkout's
`git status --porcelain` must be the same after. The default tier runs a page's commands
in page order in one Python process (each through `runpy`, as `python scripts/X.py` would,
its output to its own files; a shell read in a shell), so it pays the interpreter's and the
imports' start once a page; one copy serves every page, its runs/ and tmp/ emptied before
each page (a page reads only what its own commands wrote). A page's commands run on first
use: `-k PAGE` runs that page's only.

**The default tier** (a test per command):

* every command: its CLI's parser accepts it as shown (argparse's `parse_args`, including
  the checks before it, such as a learner flag foreign to `--algo`); nothing runs;
* every command not marked long and not on Ray: a real run, shrunk by `SHRINK`; it exits 0,
  prints no traceback, writes its `--out`/`--json` (or prints something), and takes under
  `SMALL_SECONDS`.

**Long.** A command that regenerates committed data (`--out renders…`, `--update-limits`,
`--write-timings`) or whose size no rule shrinks must be marked on its page by a comment
that starts with `long` (`python scripts/compare.py --sim mujoco --out renders  # long:
hours`); an unmarked one fails here, naming what makes it long. **The slow tier**
(`python -m pytest -m slow tests/test_doc_commands.py`) runs every page in a fresh copy
(a git repository of one commit), a process a command: the long commands whole, the
`--backend ray` ones shrunk (a local Ray instance), and the others shrunk, for what later
commands read. A long command that writes into renders/ or rlsnac/data/ must leave every
committed file as it was (`git status` of the copy; renders/timings.json excepted for
`--write-timings`): the regeneration reproduces the committed data.

**SHRINK**, per CLI (`+`: added if absent; a value already smaller stays), and why:

* train, fig1: `--trials` + 2: trial k does not depend on the number of trials (one
  SeedSequence child each); 2 still runs a pool of trials.
* train, fig1, sweep, compare, ablation `--fig1`: `--steps` + 320: a few hundred steps run
  every part of a run (learner, checkpoints, report); 320 is a multiple of most `--n-envs`
  (SB3's batched trials need one; a command's `--n-envs N` rounds it to a multiple of N).
* train: `--video-steps` 2 (+ with `--video` or a preset that films): the film's code is
  the same for any length.
* train, render: `--watch-delay` 0 (+ with `--watch`): it only sleeps; results do not
  change. A `--watch` run serves the viewer (on the first free port from 8080, 127.0.0.1)
  while it trains or replays, and exits at its end, so it runs here like any other.
* train, fig1, sweep, compare: `--workers` at most 2: this machine's cores.
* compare: `--trials` + 1, `--sb3-trials` 1, `--learners` + its first 2 (default `nac
  sga`): every learner goes through the same loop, and each has its own tests.
* sweep: `--trials` + 1; `--grid`, `--lams`, `--alphas`: the first 2 values of each (the
  parse check reads them all; two a name still run a product).
* render: `--steps` + 5, `--width` 64, `--height` 48, `--frames-per-step` 1: pixels and
  frames do not change the code that runs.
* ablation: only `--fig1` shrinks (as train); the ablation table has no size flag for its
  kinematic columns: long.
* train `--resume DIR`: as shown (it continues the shrunk run in DIR, at its sizes).
* limit: `--quick` + (the same searches, coarse); `--replay` (a run's policies, on fixed
  seeds) and `--remeasure` (every record on file) have no size flag: long.
* benchmark: `--quick` +, `--only simulators` +: the sections share one harness;
  `--full`: long.
* docs: as shown (it rewrites the copy's generated parts).
* time_readme, and a CLI with no rules: long (it clones and installs in new venvs).
* any CLI: an argument under `/tmp/` goes into the copy (`tmp/…`), so nothing is written
  outside it.

Commands of the future pages are found as the pages change; the page set is whatever
README.md and docs/ hold when the test runs.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

#: One xdist worker runs this module's tests: they share one run of the pages' commands.
pytestmark = pytest.mark.xdist_group("doc_commands")

ROOT = Path(__file__).resolve().parents[1]
SHELL_LANGS = {"", "bash", "sh", "shell", "console", "zsh"}
EXEMPT = re.compile(r"(^|/)_[^/]*$|^docs/history(-[^/]*)?\.md$")
#: A shrunk run that takes longer misses a size rule.
SMALL_SECONDS = 60.0
#: The parts of a checkout that are data a long command may regenerate.
COMMITTED_DATA = ("renders/", "rlsnac/data/")


# --- finding the commands ---------------------------------------------------------------


@dataclass(frozen=True)
class Shown:
    """One command as a page shows it."""

    page: str
    line: int
    part: int  # its place in the line's `&&`/`;` chain
    text: str  # as shown, continuations joined, without its comment
    comment: str
    argv: tuple[str, ...]
    env: tuple[tuple[str, str], ...] = ()

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}" + (f"#{self.part}" if self.part else "")

    @property
    def long(self) -> bool:
        """Marked long on its page: a comment that starts with `long`."""
        return re.match(r"long\b", self.comment.strip(), re.I) is not None


def pages(root: Path = ROOT) -> list[Path]:
    """README.md and docs/*.md, without the history and `_` files."""
    found = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    return [p for p in found if p.is_file() and not EXEMPT.search(_name(p, root))]


def _name(path: Path, root: Path = ROOT) -> str:
    return path.resolve().relative_to(root).as_posix()


_LIST_ITEM = re.compile(r"^\s*(?:[*+-]|\d+[.)])\s")


def code_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of every line of the shell code blocks of a page."""
    out: list[tuple[int, str]] = []
    lines = text.split("\n")
    fence: str | None = None  # the open fence's marker
    shell = False
    in_indented = False
    context = ""  # the last non-blank line outside a code block
    for n, line in enumerate(lines, 1):
        if fence is not None:
            if line.strip().startswith(fence) and not line.strip()[len(fence) :].strip():
                fence = None
            elif shell:
                out.append((n, line))
            continue
        m = re.match(r"^\s*(`{3,}|~{3,})\s*([\w+-]*)", line)
        if m:
            fence, shell, in_indented = m[1], m[2].lower() in SHELL_LANGS, False
            continue
        if not line.strip():
            continue
        indented = line.startswith(("    ", "\t"))
        after_blank = n > 1 and not lines[n - 2].strip()
        if indented and (in_indented or (after_blank and not _in_list(context))):
            in_indented = True
            out.append((n, line))
            continue
        in_indented = False
        context = line
    return out


def _in_list(line: str) -> bool:
    return bool(_LIST_ITEM.match(line) or line.startswith((" ", "\t")))


def _split(line: str) -> tuple[list[str], str]:
    """The parts of a shell line (split at unquoted `&&`, `||`, `;`; of a pipe only its
    first command) and its comment (after an unquoted `#` that starts a word)."""
    parts, cur, quote, i = [], "", None, 0
    piped = False
    while i < len(line):
        c = line[i]
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "\\" and i + 1 < len(line):
            cur += line[i : i + 2]
            i += 2
            continue
        elif c == "#" and (not cur or cur[-1].isspace()):
            parts.append(cur)
            return [p.strip() for p in parts if p.strip()], line[i + 1 :].strip()
        elif line.startswith(("&&", "||"), i) or c == ";":
            parts.append(cur)
            cur, piped = "", False
            i += 1 if c == ";" else 2
            continue
        elif c == "|":
            piped = True  # the rest until the next && or ; filters the output
        if not piped:
            cur += c
        i += 1
    parts.append(cur)
    return [p.strip() for p in parts if p.strip()], ""


def shown_commands(text: str, page: str) -> list[Shown]:
    """The commands of one page's text, in page order."""
    out: list[Shown] = []
    joined: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for n, line in code_lines(text):
        if pending is not None:
            pending = (pending[0], pending[1] + " " + line.strip())
        else:
            pending = (n, line.strip())
        if pending[1].endswith("\\"):
            pending = (pending[0], pending[1][:-1].rstrip())
            continue
        joined.append(pending)
        pending = None
    if pending is not None:
        joined.append(pending)
    for n, line in joined:
        line = re.sub(r"^\$\s+", "", line)
        if not line or line.startswith("#"):
            continue
        parts, comment = _split(line)
        for k, part in enumerate(parts):
            argv = shlex.split(part)
            env = []
            while argv and re.match(r"^[A-Za-z_]\w*=", argv[0]):
                name, _, value = argv.pop(0).partition("=")
                env.append((name, value))
            if argv:
                out.append(Shown(page, n, k, part, comment, tuple(argv), tuple(env)))
    return out


def all_commands(root: Path = ROOT) -> list[Shown]:
    return [c for p in pages(root) for c in shown_commands(p.read_text(), _name(p, root))]


# --- what each command is ---------------------------------------------------------------


@dataclass(frozen=True)
class Kind:
    name: str  # "run", "ci", "elsewhere", "not run"
    reason: str
    how: tuple[str, str] = ("", "")  # run: ("path", scripts/X.py) | ("module", M) | ("entry", E)
    cli: str = ""  # run: the CLI's name in SHRINK


CI = ".ci/run (CI) installs -e '.[test]' (every extra) in a new venv, lints and runs pytest"
KINDS: list[tuple[str, str, str]] = [
    # (name, regex over the command's words joined by spaces, reason)
    ("ci", r"^(?:pip|pip3|python -m pip) ", f"covered by CI: {CI}"),
    ("ci", r"^python -m pytest\b", f"covered by CI: {CI}"),
    ("ci", r"^ruff (?:check|format)\b", f"covered by CI: {CI}"),
    ("ci", r"^bash \.ci/run$", "it is CI"),
    (
        "not run",
        r"^python -m tests\.mutants\b",
        "runs the whole suite once per planted bug (hours); tests/test_mutant_anchors.py"
        " checks that each still applies",
    ),
    (
        "not run",
        r"^ray \w",
        "Ray's own command, for a cluster on the reader's machines; tests/test_ray.py starts"
        " a `ray start` cluster and runs the backend on it",
    ),
    ("not run", r"^export \w+=", "sets the environment of the reader's shell, no command"),
    (
        "not run",
        r"^(?:cmp|diff) ",
        "a check of files the commands above wrote (their tests check what it compares;"
        " Ray against local: tests/test_ray.py)",
    ),
    (
        "not run",
        r"^tensorboard\b",
        "TensorBoard's server, until Ctrl-C; tests/test_tensorboard.py reads the logs it shows",
    ),
    (
        "elsewhere",
        r"^python (?:-m rl_zoo3\.|-c .*rl_zoo3)",
        "RL Zoo's commands (rl_zoo3): tests/test_clients_doc.py runs its page's block, small"
        " (slow tier)",
    ),
    (
        "shell",
        r"^(?:ls|cat|head|tail|wc|du|jq|tree|file|grep|python3? -c) ",
        "a shell command that reads what the commands above it wrote: run as shown, in the"
        " copy, in page order",
    ),
]

_CLI_NAMES = {"reproduce_fig1": "fig1"}


def kind(argv: tuple[str, ...]) -> Kind | None:
    """What a command is (`KINDS`, or a run of the package's or the checkout's CLIs);
    None: unknown."""
    words = " ".join(argv)
    for name, pattern, reason in KINDS:
        if re.search(pattern, words):
            return Kind(name, reason, ("shell", "") if name == "shell" else ("", ""))
    if len(argv) >= 2 and argv[0] == "python":
        if m := re.fullmatch(r"scripts/(\w+)\.py", argv[1]):
            return Kind("run", "", ("path", argv[1]), _CLI_NAMES.get(m[1], m[1]))
        if argv[1] == "-m" and len(argv) >= 3 and re.match(r"rlsnac(\.|$)", argv[2]):
            name = argv[2].rsplit(".", 1)[-1] if argv[2].startswith("rlsnac.cli.") else ""
            return Kind("run", "", ("module", argv[2]), name)
    if m := re.fullmatch(r"rlsnac-(\w+)", argv[0]):
        return Kind("run", "", ("entry", argv[0]), m[1])
    return None


def args_of(argv: tuple[str, ...], k: Kind) -> list[str]:
    """The command's arguments after the program (`python scripts/x.py`, `rlsnac-x`, ...)."""
    skip = {"path": 2, "module": 3, "entry": 1}[k.how[0]]
    out: list[str] = []
    for a in argv[skip:]:  # --flag=value as --flag value: the same to argparse
        out += a.split("=", 1) if re.match(r"--[\w-]+=", a) else [a]
    return out


# --- shrinking --------------------------------------------------------------------------


def _index(args: list[str], flag: str) -> int | None:
    for i, a in enumerate(args):
        if a == flag or a.startswith(flag + "="):
            return i
    return None


def _has(args: list[str], flag: str) -> bool:
    return _index(args, flag) is not None


def _values(args: list[str], flag: str) -> tuple[int, int] | None:
    """(start, end) of the values after `flag` (until the next `-`-word)."""
    i = _index(args, flag)
    if i is None:
        return None
    if "=" in args[i]:
        return i, i + 1
    j = i + 1
    while j < len(args) and not re.match(r"-[-a-zA-Z]", args[j]):
        j += 1
    return i + 1, j


def _cap(args: list[str], flag: str, small: float, add: bool = True) -> None:
    """`flag`'s value to at most `small` (added if absent and `add`)."""
    i = _index(args, flag)
    if i is None:
        if add:
            args += [flag, _num(small)]
        return
    if "=" in args[i]:
        name, _, value = args[i].partition("=")
        args[i : i + 1] = [name, value]
    try:
        if float(args[i + 1]) > small:
            args[i + 1] = _num(small)
    except (IndexError, ValueError):
        pass  # the parse check names a bad value


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def _first(args: list[str], flag: str, n: int = 2) -> None:
    """Keep the first `n` values of `flag` (a grid's NAME=V1,V2,...: the first `n` of each)."""
    span = _values(args, flag)
    if span is None:
        return
    a, b = span
    kept = args[a:b][:n] if flag != "--grid" else args[a:b]
    if flag == "--grid":
        kept = [re.sub(r"=(.*)", lambda m: "=" + ",".join(m[1].split(",")[:n]), v) for v in kept]
    args[a:b] = kept


def _steps(args: list[str], small: int = 320) -> None:
    span = _values(args, "--n-envs")
    if span and span[1] > span[0]:
        try:
            n = int(args[span[0]])
            small = max(n, small // n * n)
        except ValueError:
            pass
    _cap(args, "--steps", small)


def _films(args: list[str]) -> bool:
    """Whether the command's `--preset` films a trial at the end (train.py's PRESETS)."""
    from rlsnac.cli.train import PRESETS

    span = _values(args, "--preset")
    name = args[span[0]] if span and span[1] > span[0] else None
    return bool(PRESETS.get(name, ({}, ""))[0].get("video"))


def _regenerates(args: list[str]) -> str | None:
    """What makes a command write committed data, or None."""
    span = _values(args, "--out")
    if span and span[1] > span[0]:
        out = args[span[0]].removeprefix("./")
        if out == "renders" or out.startswith("renders/"):
            return f"--out {out} writes the committed renders/"
    for flag in ("--update-limits", "--write-timings"):
        if _has(args, flag):
            return f"{flag} writes committed data"
    return None


def shrink(cli: str, args: list[str]) -> list[str] | None:
    """The command's arguments at small sizes (`SHRINK` in the module's docstring), or
    None: no rule makes it small."""
    a = list(args)
    if cli == "train" and _has(a, "--resume"):
        pass  # it continues the (shrunk) run of its directory, with that run's sizes
    elif cli == "train":
        _cap(a, "--trials", 2)
        _steps(a)
        if _has(a, "--video") or _films(a):
            _cap(a, "--video-steps", 2)
        if _has(a, "--watch"):
            _cap(a, "--watch-delay", 0)
        _cap(a, "--workers", 2, add=False)
    elif cli == "fig1":
        if not _has(a, "--from-data"):
            _cap(a, "--trials", 2)
            _steps(a)
            _cap(a, "--smooth", 50, add=False)
        _cap(a, "--workers", 2, add=False)
    elif cli == "compare":
        if not any(_has(a, f) for f in ("--fig1", "--regret", "--from-data")):
            _cap(a, "--trials", 1)
            _cap(a, "--sb3-trials", 1, add=False)
            _steps(a)
            if _has(a, "--learners"):
                _first(a, "--learners")
            else:
                a += ["--learners", "nac", "sga"]
        _cap(a, "--workers", 2, add=False)
    elif cli == "sweep":
        _cap(a, "--trials", 1)
        _steps(a)
        for flag in ("--grid", "--lams", "--alphas"):
            _first(a, flag)
        _cap(a, "--workers", 2, add=False)
    elif cli == "render":
        _cap(a, "--steps", 5)
        _cap(a, "--width", 64, add=False)
        _cap(a, "--height", 48, add=False)
        _cap(a, "--frames-per-step", 1, add=False)
        if _has(a, "--watch"):
            _cap(a, "--watch-delay", 0)
    elif cli == "ablation":
        if not _has(a, "--fig1"):
            return None  # the table's kinematic columns have no size flag
        _cap(a, "--trials", 2)
        _steps(a)
        _cap(a, "--workers", 2, add=False)
    elif cli == "limit":
        if _has(a, "--remeasure") or _has(a, "--replay"):
            return None  # replays every record on file, or a run's policies: no size flag
        if not _has(a, "--quick"):
            a.append("--quick")
    elif cli == "benchmark":
        if _has(a, "--full"):
            return None
        if not _has(a, "--quick"):
            a.append("--quick")
        if not _has(a, "--only"):
            a += ["--only", "simulators"]
    elif cli == "docs":
        pass
    else:
        return None  # time_readme, or a CLI without rules
    return a


@dataclass
class Plan:
    """What the tests do with one shown command."""

    shown: Shown
    kind: Kind | None
    args: list[str] = field(default_factory=list)  # as shown, after the program
    small: list[str] | None = None  # shrunk; None: no rule
    long_because: str | None = None  # why it must be marked long
    ray: bool = False

    @property
    def runs_here(self) -> bool:
        """Run (shrunk) in the default tier."""
        if self.kind is not None and self.kind.name == "shell":
            return not self.shown.long
        return (
            self.kind is not None
            and self.kind.name == "run"
            and not self.shown.long
            and not self.ray
            and self.long_because is None
        )


def plan(c: Shown) -> Plan:
    k = kind(c.argv)
    p = Plan(c, k)
    if k is None or k.name != "run":
        return p
    p.args = args_of(c.argv, k)
    p.small = shrink(k.cli, p.args)
    p.long_because = _regenerates(p.args) or (
        None if p.small is not None else f"no rule shrinks {k.cli}'s command"
    )
    span = _values(p.args, "--backend")
    p.ray = bool(span and span[1] > span[0] and p.args[span[0]] == "ray")
    return p


# --- running: a copy of the checkout, one process a page --------------------------------


def copy_checkout(dest: Path, git: bool = False) -> Path:
    """The checkout's tracked and untracked (not ignored) files, and numba's caches
    (their times kept, so the copy loads them), in `dest`; a git repository of one commit
    if `git`."""
    files = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split("\0")  # fmt: skip
    files += [p.relative_to(ROOT).as_posix() for p in ROOT.glob("rlsnac/**/__pycache__/*.nb[ic]")]
    for f in files:
        if f and (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)
    if git:
        run = lambda *a: subprocess.run(["git", *a], cwd=dest, check=True, capture_output=True)  # noqa: E731
        run("init", "-q")
        run("add", "-A")
        run("-c", "user.name=docs", "-c", "user.email=docs@localhost", "commit", "-qm", "copy")
    return dest


def _env(copy: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(copy), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _porcelain(where: Path, tracked_only: bool = False) -> str:
    extra = ["--untracked-files=no"] if tracked_only else []
    return subprocess.run(["git", "status", "--porcelain", *extra], cwd=where,
                          capture_output=True, text=True, check=True).stdout  # fmt: skip


def run_jobs(jobs: list[dict], copy: Path, logs: Path, timeout: float) -> dict[str, dict]:
    """Runs `jobs` in one Python process in `copy` (`_runner`); its results by job id."""
    logs.mkdir(parents=True, exist_ok=True)
    spec, results = logs / "jobs.json", logs / "results.json"
    spec.write_text(json.dumps(jobs))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--run", str(spec), str(results)]
    try:
        proc = subprocess.run(cmd, cwd=copy, env=_env(copy), capture_output=True, text=True,
                              timeout=timeout)  # fmt: skip
        tail = proc.stderr[-3000:]
    except subprocess.TimeoutExpired:
        tail = f"the page's process ran over {timeout:.0f} s"
    done = json.loads(results.read_text()) if results.is_file() else {}
    for job in jobs:  # a job the process did not reach (it died, or ran over)
        done.setdefault(job["id"], {"rc": None, "error": f"not reached: {tail}"})
    return done


class _Parsed(BaseException):
    """The parse check's stop, after the CLI's parser accepted the command line."""


def _run_one(job: dict, log: Path) -> dict:
    """One job, in this process: its output to `log`.{out,err}."""
    import argparse
    import runpy

    how, target = job["how"]
    sys.argv = [target, *job["args"]]
    original = argparse.ArgumentParser.parse_args
    if job["parse_only"]:

        def parse_args(self, args=None, namespace=None):
            original(self, args, namespace)
            raise _Parsed

        argparse.ArgumentParser.parse_args = parse_args
    env_before = dict(os.environ)
    os.environ.update(dict(job["env"]))
    saved = os.dup(1), os.dup(2)
    rc, error, start = 0, "", time.perf_counter()
    with open(f"{log}.out", "w") as out, open(f"{log}.err", "w") as err:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(out.fileno(), 1), os.dup2(err.fileno(), 2)
        try:
            if how == "shell":
                command = re.sub(r"^python3? ", f"{shlex.quote(sys.executable)} ", target)
                rc = subprocess.run(command, shell=True, check=False).returncode
            elif how == "path":
                runpy.run_path(target, run_name="__main__")
            elif how == "module":
                runpy.run_module(target, run_name="__main__", alter_sys=True)
            else:
                from importlib.metadata import entry_points

                (ep,) = entry_points(group="console_scripts", name=target)
                rc = ep.load()() or 0
        except _Parsed:
            rc = 0
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        except BaseException as e:  # noqa: BLE001 - a job's failure is its result
            import traceback

            rc, error = 1, "".join(traceback.format_exception(e))[-3000:]
        finally:
            sys.stdout.flush(), sys.stderr.flush()
            os.dup2(saved[0], 1), os.dup2(saved[1], 2)
            argparse.ArgumentParser.parse_args = original
            os.environ.clear()
            os.environ.update(env_before)
    os.close(saved[0]), os.close(saved[1])
    return {
        "rc": rc, "seconds": time.perf_counter() - start, "error": error,
        "out": Path(f"{log}.out").read_text()[-4000:],
        "err": Path(f"{log}.err").read_text()[-4000:],
    }  # fmt: skip


def _runner(spec: Path, results: Path) -> None:
    jobs = json.loads(spec.read_text())
    sys.path.insert(0, str(Path.cwd()))
    if any(re.search(r"\b(ppo|a2c|dqn)\b", " ".join(j["args"])) for j in jobs) or any(
        j["cli"] == "compare" for j in jobs
    ):
        with contextlib.suppress(ImportError):
            import torch  # noqa: F401 - before any EGL context in this process (else a segfault)
    done: dict[str, dict] = {}
    for i, job in enumerate(jobs):
        done[job["id"]] = _run_one(job, spec.parent / f"{i:03d}")
        results.write_text(json.dumps(done))


# --- the tests --------------------------------------------------------------------------

PLANS = [plan(c) for c in all_commands()]
RUNS = [p for p in PLANS if p.kind is not None and p.kind.name == "run"]
#: What the default and slow tiers run, in page order: the CLIs' runs and the shell reads.
SEQUENCE = [p for p in PLANS if p.kind is not None and p.kind.name in ("run", "shell")]


def _inside(args: list[str]) -> list[str]:
    """`args` with every `/tmp/…` path moved into the copy (`tmp/…`)."""
    return [re.sub(r"^(--[\w-]+=)?/tmp/", r"\1tmp/", a) for a in args]


def _job(p: Plan, parse_only: bool, whole: bool = False) -> dict:
    if p.kind.name == "shell":
        return {"id": p.shown.id, "how": ["shell", p.shown.text], "cli": "", "args": [],
                "parse_only": False, "env": list(p.shown.env)}  # fmt: skip
    args = _inside(p.args if (parse_only or whole) else p.small)
    return {
        "id": ("parse " if parse_only else "") + p.shown.id, "how": list(p.kind.how),
        "cli": p.kind.cli, "args": args, "parse_only": parse_only, "env": list(p.shown.env),
    }  # fmt: skip


class _Pages:
    """The results of each page's commands, run on first use (so `-k PAGE` runs only that
    page's): `tier(page)` -> results by id."""

    def __init__(self, run):
        self._run, self._done = run, {}

    def __call__(self, page: str) -> dict[str, dict]:
        if page not in self._done:
            self._done[page] = self._run(page)
        return self._done[page]


@pytest.fixture(scope="module")
def default_tier(tmp_path_factory):
    """A page's commands parsed, and those run here run shrunk, in one process, in one
    copy of the checkout for every page (its runs/ and tmp/ emptied before each page, so a
    page reads only what its own commands wrote; numba's caches filled once)."""
    base = tmp_path_factory.mktemp("doc_commands")
    copy = copy_checkout(base / "checkout")

    def run(page: str) -> dict[str, dict]:
        for scratch in ("runs", "tmp"):
            shutil.rmtree(copy / scratch, ignore_errors=True)
        jobs = [_job(p, parse_only=True) for p in RUNS if p.shown.page == page]
        jobs += [
            _job(p, parse_only=False) for p in SEQUENCE if p.shown.page == page and p.runs_here
        ]
        done = run_jobs(jobs, copy, base / re.sub(r"\W", "_", page), timeout=600)
        for job in jobs:
            done[job["id"]]["args"] = job["args"]
            if not job["parse_only"]:  # what the checks read, before the next page's run
                done[job["id"]]["wrote"] = {
                    flag: (copy / v).exists() for flag, v in _outputs(job["args"]).items()
                }
        return done

    return _Pages(run)


@pytest.fixture(scope="module")
def checkout_unchanged():
    """Asserts, when called, that the checkout's `git status` is as at the start."""
    before = _porcelain(ROOT)
    return lambda: _porcelain(ROOT) == before


def _outputs(args: list[str]) -> dict[str, str]:
    """The command's --out and --json paths."""
    out = {}
    for flag in ("--out", "--json"):
        span = _values(args, flag)
        if span and span[1] > span[0]:
            out[flag] = args[span[0]]
    return out


def test_commands_are_found():
    """The README's commands are found, with their kinds; a `\\` continuation is joined."""
    ids = {p.shown.id: p for p in PLANS}
    readme = [p for p in PLANS if p.shown.page == "README.md"]
    assert any(p.kind and p.kind.cli == "train" for p in readme)
    assert all(p.kind is not None for p in PLANS), [p.shown.id for p in PLANS if p.kind is None]
    assert ids, "no commands found"


def test_the_extraction_follows_the_shell():
    """Blocks, continuations, chains, pipes, comments, prompts and env prefixes."""
    page = (
        "Text `python scripts/train.py --inline` not a block.\n\n"
        "```bash\n"
        "$ pip install -e . && python scripts/train.py --preset demo  # the demo\n"
        "python scripts/sweep.py --grid alpha=1,2,3 \\\n"
        "    --trials 4 | tail -3; MUJOCO_GL=egl rlsnac-render --gait crawl\n"
        "python scripts/compare.py --sim mujoco --out renders   # long: hours\n"
        "```\n\n"
        "```python\nimport os  # python scripts/nope.py\n```\n\n"
        "    python -m rlsnac.cli.fig1 --sim kinematic\n\n"
        "* a list item\n\n"
        "    python scripts/not_code.py\n"
    )
    got = [(c.line, c.part, c.argv, c.comment, c.long, c.env) for c in shown_commands(page, "p")]
    assert got == [
        (4, 0, ("pip", "install", "-e", "."), "the demo", False, ()),
        (4, 1, ("python", "scripts/train.py", "--preset", "demo"), "the demo", False, ()),
        (5, 0, ("python", "scripts/sweep.py", "--grid", "alpha=1,2,3", "--trials", "4"), "",
         False, ()),
        (5, 1, ("rlsnac-render", "--gait", "crawl"), "", False, (("MUJOCO_GL", "egl"),)),
        (7, 0, ("python", "scripts/compare.py", "--sim", "mujoco", "--out", "renders"),
         "long: hours", True, ()),
        (14, 0, ("python", "-m", "rlsnac.cli.fig1", "--sim", "kinematic"), "", False, ()),
    ]  # fmt: skip


def test_the_rules_shrink_and_name_long_commands():
    """Each rule's effect on a command; a regenerator and an unshrinkable one are long."""
    s = lambda cli, line: shrink(cli, line.split())  # noqa: E731
    assert s("train", "--sim mujoco --trials 10 --steps 20000 --watch --watch-delay 0.05") == (
        "--sim mujoco --trials 2 --steps 320 --watch --watch-delay 0".split()
    )
    assert s("train", "--algo dqn --n-envs 8 --steps 50000") == (
        "--algo dqn --n-envs 8 --steps 320 --trials 2".split()
    )
    assert (
        s("train", "--preset demo")
        == "--preset demo --trials 2 --steps 320 --video-steps 2".split()
    )
    assert s("train", "--trials 1 --steps 100") == "--trials 1 --steps 100".split()
    assert s("sweep", "--grid alpha=0.001,0.003,0.01 trace=0.5,0.9 --name x") == (
        "--grid alpha=0.001,0.003 trace=0.5,0.9 --name x --trials 1 --steps 320".split()
    )
    assert s("compare", "--sim kinematic") == (
        "--sim kinematic --trials 1 --steps 320 --learners nac sga".split()
    )
    assert (
        s("compare", "--fig1 a.npz b.npz --out renders")
        == "--fig1 a.npz b.npz --out renders".split()
    )
    assert s("render", "--policy r --steps 27 --width 320 --height 240 --out x.gif") == (
        "--policy r --steps 5 --width 64 --height 48 --out x.gif".split()
    )
    assert s("limit", "--sim kinematic") == "--sim kinematic --quick".split()
    assert s("ablation", "--out renders") is None and s("time_readme", "demo test") is None
    assert _regenerates("--sim mujoco --out renders".split()) is not None
    assert _regenerates("--sim mujoco --out runs/x".split()) is None
    assert _regenerates("--remeasure --update-limits".split()) is not None
    k = kind(("python", "scripts/train.py", "--out=renders/x", "--steps=20000"))
    assert args_of(("python", "scripts/train.py", "--out=renders/x"), k) == ["--out", "renders/x"]
    assert _regenerates(args_of(("python", "scripts/train.py", "--out=renders/x"), k))


def zoo_page() -> str:
    """The page whose RL Zoo commands tests/test_clients_doc.py runs (its `PAGE`)."""
    text = (ROOT / "tests" / "test_clients_doc.py").read_text()
    m = re.search(r"^PAGE = ROOT((?: / \"[^\"]+\")+)", text, re.M)
    return "/".join(re.findall(r'"([^"]+)"', m[1])) if m else ""


@pytest.mark.parametrize("p", PLANS, ids=[p.shown.id for p in PLANS])
def test_each_command_is_known(p):
    """Every shown command is of a known kind (`KINDS`) or a run of a CLI; an RL Zoo
    command is on the page whose block tests/test_clients_doc.py runs."""
    assert p.kind is not None, f"{p.shown.id}: {p.shown.text!r}: no rule says what it is"
    if "rl_zoo3" in p.kind.reason and p.shown.page != zoo_page():
        pytest.fail(f"{p.shown.id}: {p.shown.text}\n  tests/test_clients_doc.py runs the RL Zoo"
                    f" commands of {zoo_page()} only: move it there", pytrace=False)  # fmt: skip


@pytest.mark.parametrize("p", RUNS, ids=[p.shown.id for p in RUNS])
def test_a_long_command_is_marked_long(p):
    """A command that regenerates committed data or that no rule shrinks says so."""
    if p.long_because and not p.shown.long:
        pytest.fail(f"{p.shown.id}: {p.shown.text}\n  {p.long_because}: mark it `# long`",
                    pytrace=False)  # fmt: skip


def _failure(p: Plan, r: dict, what: str) -> str:
    return (
        f"{p.shown.id}: {p.shown.text}\n  {what}: exit {r.get('rc')}"
        f"\n  {r.get('error') or ''}{(r.get('err') or '')[-1500:]}"
    )


@pytest.mark.parametrize("p", RUNS, ids=[p.shown.id for p in RUNS])
def test_the_cli_parses_each_command_as_shown(p, default_tier):
    """The CLI's parser accepts the command as the page shows it."""
    r = default_tier(p.shown.page)["parse " + p.shown.id]
    if r.get("rc") != 0:
        pytest.fail(_failure(p, r, "the parser refused it"), pytrace=False)


SMALL = [p for p in SEQUENCE if p.runs_here]


@pytest.mark.parametrize("p", SMALL, ids=[p.shown.id for p in SMALL])
def test_each_command_runs_small(p, default_tier, checkout_unchanged):
    """The command, shrunk, exits 0 without a traceback, writes its --out/--json or prints,
    in under SMALL_SECONDS; the checkout is as it was."""
    r = default_tier(p.shown.page)[p.shown.id]
    if r.get("rc") != 0 or "Traceback" in (r.get("err") or ""):
        how = "as shown" if p.kind.name == "shell" else f"shrunk to {shlex.join(r['args'])}"
        pytest.fail(_failure(p, r, how), pytrace=False)
    missing = [f"{flag} {path}" for flag, path in _outputs(r["args"]).items()
               if not r["wrote"][flag]]  # fmt: skip
    assert not missing, f"{p.shown.id}: not written: {missing}"
    if not r["wrote"] and p.kind.cli not in SILENT:
        assert (r["out"] + r["err"]).strip(), f"{p.shown.id}: printed nothing"
    assert r["seconds"] < SMALL_SECONDS, f"{p.shown.id}: {r['seconds']:.0f} s: a rule misses"
    assert checkout_unchanged(), "the command changed the checkout, not only its copy"


#: CLIs silent on success: docs.py rewrites the stale parts (tests/test_docs.py checks them).
SILENT = {"docs"}


def test_the_checks_catch_what_they_claim(tmp_path):
    """The parse check refuses an unknown flag and a flag foreign to --algo and accepts a
    good command without running it; a whole regeneration in a git copy leaves the
    committed data as it was (Fig. 1 on the kinematic model, 2 s), and a smaller one is
    seen to change it."""
    before = _porcelain(ROOT)
    copy = copy_checkout(tmp_path / "checkout", git=True)
    train = {"how": ["path", "scripts/train.py"], "cli": "train", "env": []}
    jobs = [
        {**train, "id": "bad", "args": ["--trials", "2", "--bogus"], "parse_only": True},
        {**train, "id": "foreign", "args": ["--algo", "sga", "--lam", "0.9"], "parse_only": True},
        {**train, "id": "good", "args": ["--out", "runs/x", "--trials", "2"], "parse_only": True},
    ]
    shell = {"how": ["shell", ""], "cli": "", "env": [], "args": [], "parse_only": False}
    where = "python -c 'import rlsnac; print(rlsnac.__file__)'"
    jobs += [{**shell, "id": "ls", "how": ["shell", "ls scripts"]},
             {**shell, "id": "ls nothing", "how": ["shell", "ls runs/nothing"]},
             {**shell, "id": "py", "how": ["shell", where]}]  # fmt: skip
    r = run_jobs(jobs, copy, tmp_path / "logs", timeout=120)
    assert r["ls"]["rc"] == 0 and "train.py" in r["ls"]["out"]
    assert r["ls nothing"]["rc"] != 0
    assert r["py"]["out"].strip() == str(copy / "rlsnac" / "__init__.py")
    assert r["bad"]["rc"] == 2 and "--bogus" in r["bad"]["err"]
    assert r["foreign"]["rc"] == 2 and "--lam" in r["foreign"]["err"]
    assert r["good"]["rc"] == 0 and not (copy / "runs").exists()
    fig1 = {"how": ["path", "scripts/reproduce_fig1.py"], "cli": "fig1", "env": []}
    whole = {**fig1, "id": "whole", "parse_only": False,
             "args": ["--sim", "kinematic", "--out", "renders", "--quiet"]}  # fmt: skip
    r = run_jobs([whole], copy, tmp_path / "logs2", timeout=300)
    assert r["whole"]["rc"] == 0, r["whole"]["err"]
    assert _porcelain(copy, tracked_only=True) == ""
    small = {**whole, "id": "small", "args": [*whole["args"], "--steps", "300"]}
    r = run_jobs([small], copy, tmp_path / "logs3", timeout=300)
    assert "renders/fig1_kinematic.json" in _porcelain(copy, tracked_only=True)
    assert _porcelain(ROOT) == before  # all of it in the copy


# --- the slow tier: long commands whole, Ray ones shrunk --------------------------------

SLOW = [p for p in RUNS if p.shown.long or p.ray]


@pytest.fixture(scope="module")
def slow_tier(tmp_path_factory):
    """A page in a fresh git copy, a process a command: the long ones whole, the others
    shrunk (a Ray one on Ray; the rest for what later commands read), each one's changes
    to the copy's committed files recorded, then undone."""

    def run(page: str) -> dict[str, dict]:
        base = tmp_path_factory.mktemp("slow_" + re.sub(r"\W", "_", page))
        copy = copy_checkout(base / "checkout", git=True)
        results: dict[str, dict] = {}
        for i, p in enumerate(p for p in SEQUENCE if p.shown.page == page):
            if p.kind.name == "run" and not p.shown.long and p.small is None:
                continue  # unmarked and long: test_a_long_command_is_marked_long fails
            job = _job(p, parse_only=False, whole=p.shown.long)
            r = run_jobs([job], copy, base / f"logs{i:03d}", timeout=24 * 3600)
            r[job["id"]]["changed"] = _porcelain(copy, tracked_only=True)
            results.update(r)
            subprocess.run(["git", "checkout", "-q", "--", "."], cwd=copy, check=True)
        return results

    return _Pages(run)


@pytest.mark.slow
@pytest.mark.parametrize("p", SLOW, ids=[p.shown.id for p in SLOW])
def test_each_long_command_runs_whole(p, slow_tier):
    """A long command runs whole (a Ray one shrunk); one that writes committed data
    leaves it as committed."""
    r = slow_tier(p.shown.page)[p.shown.id]
    if r.get("rc") != 0:
        pytest.fail(_failure(p, r, "whole" if p.shown.long else "shrunk"), pytrace=False)
    changed = [
        line[3:]
        for line in r["changed"].splitlines()
        if line[3:].startswith(COMMITTED_DATA)
        and not (line[3:] == "renders/timings.json" and "--write-timings" in p.args)
    ]
    assert not changed, f"{p.shown.id}: regenerating changed committed data: {changed}"


def main(argv: list[str]) -> int:
    """`python tests/test_doc_commands.py [PAGE...]`: each shown command, its kind and what
    the tests do with it (its shrunk form, or why it must be long)."""
    wanted = {Path(a).resolve() for a in argv}
    counts: dict[str, int] = {}
    for p in PLANS:
        if wanted and (ROOT / p.shown.page).resolve() not in wanted:
            continue
        k = p.kind
        if k is None:
            what = "UNKNOWN: no kind"
        elif k.name != "run":
            what = f"{k.name}: {k.reason}"
        elif p.long_because and not p.shown.long:
            what = f"MUST BE MARKED LONG: {p.long_because}"
        elif p.shown.long or p.ray:
            what = "slow tier: " + ("whole" if p.shown.long else f"shrunk: {shlex.join(p.small)}")
        else:
            what = f"runs as: {shlex.join(p.small)}"
        tag = what.split(":")[0]
        counts[tag] = counts.get(tag, 0) + 1
        print(f"{p.shown.id}: {p.shown.text}\n    {what}")
    print("\n" + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--run"]:
        _runner(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit(main(sys.argv[1:]))

"""Bad input anywhere a user can type it: one line on stderr naming the value, exit 2,
no traceback, and an existing run left exactly as it was."""

import hashlib
import subprocess
import warnings
from pathlib import Path

import pytest
from _helpers import script as script_cmd

from rlsnac.cli.fig1 import fig1_main
from rlsnac.cli.render import render_main
from rlsnac.cli.sweep import sweep_main
from rlsnac.cli.train import train_main
from tools.time_readme import time_readme_main

# (script, argv, text the message must contain); {run} is a finished run, {empty} an
# empty folder.
CASES = [
    ("train", ["--sim", "bullet"], "bullet"),
    ("train", ["--algo", "trpo"], "trpo"),
    ("train", ["--algo", "ppo", "--learning-rate", "0"], "learning_rate=0.0"),
    ("train", ["--algo", "ppo", "--lam", "0.9"], "--lam"),
    ("train", ["--algo", "dqn", "--n-steps", "8"], "--n-steps"),
    # too big for this machine: refused before a run directory exists
    # (a run directory streams the rewards to disk: many steps need disk, not memory)
    ("train", ["--trials", "2", "--steps", "100000000000"], "of disk"),
    ("train", ["--trials", "1000000000", "--steps", "10"], "of memory"),
    ("sweep", ["--trials", "2", "--steps", "100000000000"], "of memory"),
    # SB3 trials checkpoint but are not restarted: --max-restarts is refused, not ignored
    ("train", ["--algo", "dqn", "--max-restarts", "1"], "--max-restarts"),
    # --steps counts the env steps over all --n-envs envs
    ("train", ["--algo", "ppo", "--n-envs", "3", "--steps", "100"], "--n-envs 3"),
    (
        "render",
        ["--gait", "crawl", "--sim", "kinematic", "--camera", "fixed", "--out", "{empty}/v.mp4"],
        "camera='fixed'",
    ),
    ("train", ["--algo", "dqn", "--exploration-fraction", "0"], "exploration_fraction=0.0"),
    ("train", ["--algo", "qlearn", "--alpha", "1.5"], "alpha=1.5"),
    ("train", ["--algo", "qlearn", "--bins", "0"], "bins=0"),
    ("train", ["--algo", "qlearn", "--epsilon", "2"], "epsilon=2.0"),
    ("train", ["--trials", "0"], "'0'"),
    ("train", ["--trials", "abc"], "'abc'"),
    ("train", ["--steps", "-5"], "'-5'"),
    ("train", ["--steps", "1.5"], "'1.5'"),
    ("train", ["--workers", "0"], "'0'"),
    ("train", ["--seed", "-1"], "'-1'"),
    ("train", ["--checkpoint-every", "-1"], "'-1'"),
    ("train", ["--checkpoint-seconds", "-1"], "'-1'"),
    ("train", ["--max-restarts", "-1"], "'-1'"),
    ("train", ["--address", "127.0.0.1:1"], "--address applies to --backend ray"),
    ("train", ["--alpha", "0"], "alpha=0.0"),
    ("train", ["--alpha", "-1"], "alpha=-1.0"),
    ("train", ["--alpha", "nan"], "'nan'"),
    ("train", ["--beta", "0"], "beta=0.0"),
    ("train", ["--beta", "1.5"], "beta=1.5"),
    ("train", ["--gamma", "1"], "gamma=1.0"),
    ("train", ["--gamma", "0"], "gamma=0.0"),
    ("train", ["--lam", "-0.1"], "lam=-0.1"),
    ("train", ["--lam", "1.1"], "lam=1.1"),
    ("train", ["--delta", "0"], "delta=0.0"),
    ("train", ["--delta", "inf"], "'inf'"),
    ("train", ["--bound", "0"], "bound=0.0"),
    ("train", ["--algo", "sga", "--lam", "0.9"], "--lam"),
    ("train", ["--algo", "sga", "--trace", "1"], "trace=1.0"),
    ("train", ["--algo", "sga", "--baseline-rate", "0"], "baseline_rate=0.0"),
    ("train", ["--algo", "nac-robust", "--rbf", "1"], "rbf=1"),
    ("train", ["--algo", "nac-robust", "--reg", "2"], "reg=2.0"),
    ("train", ["--algo", "nac-robust", "--max-step", "-1"], "max_step=-1.0"),
    ("train", ["--algo", "nac", "--rbf", "3"], "--rbf"),
    ("time_readme", ["lint"], "'lint'"),
    ("time_readme", ["test", "--repeat", "0"], "--repeat must be >= 1, got 0"),
    ("train", ["--out", "{run}"], "{run}"),
    ("train", ["--resume", "{empty}"], "{empty}"),
    ("train", ["--resume", "{run}", "--steps", "99"], "--steps"),
    ("train", ["--resume", "{run}", "--overwrite"], "--overwrite"),
    ("render", ["--policy", "{empty}", "--out", "{empty}/v.mp4"], "policy.npz"),
    ("render", ["--policy", "{run}", "--trial", "7", "--out", "{empty}/v.mp4"], "trial=7"),
    ("render", ["--gait", "crawl", "--out", "{empty}/v.avi"], ".avi"),
    ("render", ["--gait", "crawl", "--out", "{empty}/v.mp4", "--width", "321"], "321"),
    ("render", ["--gait", "moonwalk", "--out", "{empty}/v.mp4"], "moonwalk"),
    ("reproduce_fig1", ["--trials", "0"], "'0'"),
    ("reproduce_fig1", ["--from-data", "{empty}/none.npz"], "none.npz"),
    ("sweep", ["--alphas", "-1"], "alpha=-1.0"),
    ("sweep", ["--lams", "2"], "lam=2.0"),
    ("sweep", ["--backend", "dask"], "dask"),
]


def _snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    base = tmp_path_factory.mktemp("bad")
    run, empty = base / "run", base / "empty"
    empty.mkdir()
    assert train_main(["--trials", "2", "--steps", "50", "--out", str(run), "--quiet"]) == 0
    return run, empty


def _fill(argv, needle, run, empty):
    fill = {"{run}": str(run), "{empty}": str(empty)}
    for k, v in fill.items():
        argv = [a.replace(k, v) for a in argv]
        needle = needle.replace(k, v)
    return argv, needle


def _in_process(script, argv, capsys) -> tuple[int, str]:
    """(exit status, stderr) of `scripts/<script>.py ARGV` called in this process: the
    script's main, with the warnings Python shows by default added to stderr."""
    main = {"train": train_main, "render": render_main, "reproduce_fig1": fig1_main,
            "sweep": sweep_main, "time_readme": time_readme_main}[script]  # fmt: skip
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for hidden in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                       ResourceWarning):  # fmt: skip
            warnings.filterwarnings("ignore", category=hidden)
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse
            code = stop.code
    err = capsys.readouterr().err + "".join(
        warnings.formatwarning(w.message, w.category, w.filename, w.lineno) for w in caught
    )
    return code, err


def _check(code, err, needle, run, empty, before):
    err = err.strip()
    assert code == 2, (code, err)
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert needle in err, err
    assert _snapshot(run) == before
    assert not [p for p in empty.rglob("*") if p.is_file()]


@pytest.mark.parametrize("script,argv,needle", CASES, ids=[" ".join(c[1]) for c in CASES])
def test_bad_input(dirs, script, argv, needle, capsys, monkeypatch):
    """Each case called in this process (a fresh interpreter for each of ~80 cases cost
    ~1.5 s of CPU apiece); `test_bad_input_from_the_script` runs one case a script as a
    process of its own."""
    run, empty = dirs
    argv, needle = _fill(argv, needle, run, empty)
    before = _snapshot(run)
    monkeypatch.chdir(empty)  # nothing may be written into the project by a failed call
    code, err = _in_process(script, argv, capsys)
    _check(code, err, needle, run, empty, before)


#: The first case of each script, run as `python scripts/<script>.py ARGV`.
FIRST = list({c[0]: c for c in reversed(CASES)}.values())[::-1]


@pytest.mark.parametrize("script,argv,needle", FIRST, ids=[c[0] for c in FIRST])
def test_bad_input_from_the_script(dirs, script, argv, needle):
    run, empty = dirs
    argv, needle = _fill(argv, needle, run, empty)
    before = _snapshot(run)
    proc = subprocess.run(
        [*script_cmd(script), *argv],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=empty,  # nothing may be written into the project by a failed call
    )
    _check(proc.returncode, proc.stderr, needle, run, empty, before)


def test_fewer_workers_than_asked_is_said(tmp_path, capsys):
    """No silent change of what was asked: each command says when --workers is reduced."""

    argv = ["--grid", "alpha=0.001,0.002", "--steps", "50", "--trials", "2", "--workers", "5",
            "--out", str(tmp_path)]  # fmt: skip
    assert sweep_main(argv) == 0
    assert "note: --workers 5 reduced to 2: one process per grid cell" in capsys.readouterr().err
    argv = ["--steps", "50", "--trials", "2", "--workers", "3", "--out", str(tmp_path), "--quiet"]
    assert fig1_main(argv) == 0
    assert "note: --workers 3 reduced to 1" in capsys.readouterr().err

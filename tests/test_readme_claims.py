"""README claims, each checked: the headline results, run files, flags, import side effects."""

import importlib.metadata as md
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _helpers import ROOT

from rlsnac.cli.train import train_main
from rlsnac.core.state_files import read_state
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.sga import SGAConfig
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_stats import velocity_stats
from rlsnac.training.trainer import train

LIMITS = json.loads((ROOT / "rlsnac" / "data" / "limits.json").read_text())


def test_readme_kinematic_results_table():
    """README, Results: kinematic, 10 trials x 20,000 steps, seed 0, last 1,000 steps,
    to the printed 3 decimals (and the % of the limit column)."""
    common = dict(sim="kinematic", trials=10, steps=20_000, seed=0)
    rows = {
        "RLS-NAC, paper's parameters (lambda = 0.5)": (
            TrainConfig(algo="nac", learner=NACConfig(), **common), "0.354 ± 0.135", 20),
        "RLS-NAC, lambda = 0.9": (
            TrainConfig(algo="nac", learner=NACConfig(lam=0.9), **common), "1.588 ± 0.040", 91),
        "SGA, our tuned defaults": (
            TrainConfig(algo="sga", learner=SGAConfig(), **common), "1.489 ± 0.021", 85),
    }  # fmt: skip
    limit = LIMITS["kinematic"]["limit"]
    assert f"{limit:.3f}" == "1.742"
    for name, (cfg, printed, percent) in rows.items():
        res = train(cfg)
        st = velocity_stats(res.rewards, 1000)
        assert st["trials_ok"] == 10 and not res.events, name
        assert f"{st['mean']:.3f} ± {st['std']:.3f}" == printed, name
        assert round(100 * st["mean"] / limit) == percent, name


def _run(tmp_path: Path, name: str, *argv: str) -> tuple[Path, dict]:
    out = tmp_path / name
    assert train_main([*argv, "--out", str(out), "--quiet", "--workers", "1"]) == 0
    return out, json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
def test_summary_limit_and_config_versions(sim, tmp_path):
    steps = "1200" if sim == "kinematic" else "40"
    out, summary = _run(tmp_path, "run", "--sim", sim, "--trials", "2", "--steps", steps)
    assert summary["velocity_limit"] == LIMITS[sim]["limit"]  # the committed noisy limit
    assert summary["final_velocity_fraction_of_limit"] == (
        summary["final_velocity_mean"] / LIMITS[sim]["limit"]
    )
    config = json.loads((out / "config.json").read_text())
    for pkg in ("numba", "dm-control", "mujoco", "numpy"):
        assert config["versions"][pkg] == md.version(pkg), pkg
    git = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10
    )
    expected = git.stdout.strip() if git.returncode == 0 else None  # None outside a checkout
    assert config["git_commit"] == expected


def test_no_noise_flag(tmp_path):
    argv = ("--trials", "2", "--steps", "1100", "--seed", "5")
    quiet_out, summary = _run(tmp_path, "quiet", *argv, "--no-noise")
    noisy_out, _ = _run(tmp_path, "noisy", *argv)
    quiet, noisy = (np.load(p / "rewards.npy") for p in (quiet_out, noisy_out))
    assert not np.array_equal(quiet, noisy)
    direct = train(TrainConfig(trials=2, steps=1100, seed=5, noise=False))
    np.testing.assert_array_equal(quiet, direct.rewards)
    assert json.loads((quiet_out / "config.json").read_text())["config"]["noise"] is False
    assert summary["velocity_limit"] == LIMITS["kinematic"]["limit_noise_free"]


def test_window_flag(tmp_path):
    out, summary = _run(tmp_path, "w", "--trials", "3", "--steps", "900", "--window", "250")
    rewards = np.load(out / "rewards.npy")
    assert summary["window"] == 250
    assert summary["final_velocity"] == list(rewards[:, -250:].mean(axis=1))
    assert summary["final_velocity_mean"] == pytest.approx(rewards[:, -250:].mean(), rel=1e-12)


def test_checkpoint_every(tmp_path, monkeypatch):
    """--checkpoint-every 0 writes only the final checkpoint; the results do not change."""
    saved = []
    replace = os.replace

    def spy(src, dst, *args, **kwargs):  # every atomic write ends in os.replace
        if Path(dst).name.startswith("state-"):
            saved.append(int(read_state(src)["t"]))
        return replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", spy)
    argv = ("--trials", "2", "--steps", "700", "--seed", "1")
    runs = {}
    for every in ("0", "200", "1000"):
        out, _ = _run(tmp_path, f"every{every}", *argv, "--checkpoint-every", every)
        runs[every] = (list(saved), (out / "rewards.npy").read_bytes())
        saved.clear()
    assert runs["0"][0] == [700]
    assert runs["200"][0] == [200, 400, 600, 700]
    assert runs["1000"][0] == [700]  # none before the end here
    assert runs["0"][1] == runs["200"][1] == runs["1000"][1]


@pytest.mark.parametrize("preset", [None, "glfw"])
def test_import_rlsnac_sets_mujoco_gl_default(preset):
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    if preset is not None:
        env["MUJOCO_GL"] = preset
    env["PYTHONPATH"] = str(ROOT)
    code = "import os, rlsnac; print(os.environ['MUJOCO_GL'])"
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == (preset or "egl")


def test_ci_runs_the_readmes_test_command_and_its_timing_is_of_it():
    """`.ci/run` runs the README's test command, `scripts/time_readme.py` times that same
    command, and the README's quoted times were taken of it."""
    from tools.time_readme import pytest_summary, readme_commands
    from tools.timings import read_timings

    cmds = readme_commands((ROOT / "README.md").read_text())
    assert cmds["demo"] == ("pip install -e .", "python scripts/train.py --preset demo")
    install, run = cmds["test"]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert run in ci and any(ln.endswith(f"-e {install.split(' -e ', 1)[1]}") for ln in ci)
    t = read_timings()
    assert t["commands.test_suite"]["command"] == f"{install} && {run}"
    assert t["commands.test_suite.pytest"]["command"] == run
    assert pytest_summary("603 passed, 2 warnings in 190.22s") == (603, 0)
    assert pytest_summary("1 failed, 602 passed, 2 errors in 3.0s") == (602, 3)


def test_time_readme_records_the_medians_and_the_pytest_part_apart():
    """Medians and spans of the runs, the pytest part apart, and beside both the machine's
    speed before the runs (the median of its probes; a failed probe is left out)."""
    from tools.time_readme import _entries, machine_text

    runs = [{"install": i, "run": r, "total": i + r, "passed": 605, "rate": rate}
            for i, r, rate in ((90, 160, 1200.4), (80, 150, None), (85, 170, 1900.0))]  # fmt: skip
    e = _entries("test", 'pip install -e ".[test]"', "python -m pytest -q -n logical", runs,
                 "abc1234")  # fmt: skip
    whole, part = e["commands.test_suite"], e["commands.test_suite.pytest"]
    assert (whole["value"], whole["min"], whole["max"], whole["n"]) == (250, 230, 255, 3)
    assert (part["value"], part["min"], part["max"]) == (160, 150, 170)
    assert "install 85 s, pytest 160 s: 605 passed" in whole["what"] and "abc1234" in part["what"]
    assert whole["machine_rate"] == part["machine_rate"] == 1550
    text = machine_text(0.3, 1550.2)
    assert "load average 0.3 at start, its bare MuJoCo loop at 1550 control steps/s" in text
    assert "MuJoCo" not in machine_text(0.3, None)

"""scripts/compare.py: the table's numbers, the files, the redraw, and the committed result."""

import json
import signal
import subprocess
import time

import numpy as np
import pytest
from _helpers import ROOT, ScriptProcess, run_script, wait_until

from rlsnac.core.limits_file import known_limit
from rlsnac.experiments import comparison


def test_row_stats_steps_to_target():
    steps = 6000
    r = np.zeros((3, steps))
    r[0, 2000:] = 1.0  # trailing 1000-step mean reaches 0.9 at step 2900
    r[1, :] = 1.0  # reaches it from the start, counted once a full window exists: 1000
    r[2, 3000:] = np.nan  # stopped, never reaches it
    st = comparison.row_stats(r, limit=1.0, wall=6.0, failed=1)
    assert st["steps_to_90pct"]["per_trial"] == [2900, 1000, None]
    assert st["steps_to_90pct"]["reached"] == 2 and st["steps_to_90pct"]["median"] == 1950
    assert (
        st["at"]["5000"]["per_trial"][:2] == [1.0, 1.0] and st["at"]["5000"]["per_trial"][2] is None
    )
    assert "20000" not in st["at"]
    assert st["wall_s_per_100k"] == pytest.approx(6.0 * 100_000 / (3 * steps))


def test_compare_writes_and_redraws(tmp_path):
    meta = comparison.compare("kinematic", tmp_path, trials=2, steps=1500,
                           learners=["sga", "qlearn"])  # fmt: skip
    assert list(meta["learners"]) == ["sga", "qlearn"]
    assert "engine_versions" not in meta  # the kinematic model has no engine release
    for ext in ("png", "md", "npz", "json"):
        assert (tmp_path / f"compare_kinematic.{ext}").is_file()
    with np.load(tmp_path / "compare_kinematic.npz") as f:
        assert f["sga"].shape == (2, 1500 // comparison.CURVE_EVERY)
    # merge adds a learner and keeps the others; the order is the table's
    comparison.compare("kinematic", tmp_path, trials=2, steps=1500, learners=["nac"], merge=True)
    meta = json.loads((tmp_path / "compare_kinematic.json").read_text())
    assert list(meta["learners"]) == ["nac", "sga", "qlearn"]
    md = (tmp_path / "compare_kinematic.md").read_text()
    # --from-data writes where --out says, and leaves the data's folder alone
    proc = run_script("compare", "--from-data", str(tmp_path / "compare_kinematic.npz"),
                      "--out", str(tmp_path / "redrawn"))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "redrawn" / "compare_kinematic.md").read_text() == md
    assert (tmp_path / "redrawn" / "compare_kinematic.png").is_file()
    assert sorted(p.name for p in (tmp_path / "redrawn").iterdir()) == [
        "compare_kinematic.md",
        "compare_kinematic.png",
    ]
    # the Fig. 1-style figure draws the learners it is given, from the same data
    npz = tmp_path / "compare_kinematic.npz"
    a = comparison.draw_fig1_learners([npz], tmp_path / "a.png").read_bytes()
    b = comparison.draw_fig1_learners([npz], tmp_path / "b.png", keys=("nac",)).read_bytes()
    assert a[:8] == b"\x89PNG\r\n\x1a\n" and a != b
    with pytest.raises(ValueError, match="none of the learners"):
        comparison.draw_fig1_learners([npz], tmp_path / "c.png", keys=("ppo",))


def test_learner_runs_are_run_dirs_reused_when_finished(tmp_path):
    runs = tmp_path / "runs"
    kw = {"trials": 2, "steps": 1200, "learners": ["sga"]}
    mem = comparison.compare("kinematic", tmp_path / "mem", **kw)
    first = comparison.compare("kinematic", tmp_path / "a", runs_dir=runs, **kw)
    assert first["learners"]["sga"]["run"] == "trained"
    for name in ("config.json", "rewards.npy", "policy.npz", "summary.json"):
        assert (runs / "sga" / name).is_file()
    assert first["learners"]["sga"]["final_per_trial"] == mem["learners"]["sga"]["final_per_trial"]
    # a second comparison takes the finished run's rewards instead of training again
    r = np.load(runs / "sga" / "rewards.npy")
    np.save(runs / "sga" / "rewards.npy", r + 1.0)
    again = comparison.compare("kinematic", tmp_path / "b", runs_dir=runs, **kw)
    assert again["learners"]["sga"]["run"] == "reused"
    assert again["learners"]["sga"]["final_per_trial"] == pytest.approx(
        [v + 1.0 for v in mem["learners"]["sga"]["final_per_trial"]]
    )
    # another config in the same folder is refused, and the finished run is kept
    with pytest.raises(ValueError, match="holds another run"):
        comparison.compare("kinematic", tmp_path / "c", runs_dir=runs, trials=3, steps=1200,
                        learners=["sga"])  # fmt: skip
    assert (runs / "sga" / "summary.json").is_file()


def test_ctrl_c_is_one_line_and_the_same_command_resumes_sb3_bit_for_bit(tmp_path):
    """SIGINT: one line naming the runs and the command, exit 130; SB3's trial checkpointed
    itself on the way out, and the same command resumes it (not started again) to the
    rewards of an uninterrupted comparison."""
    pytest.importorskip("stable_baselines3")
    runs, out = tmp_path / "runs", tmp_path / "out"
    argv = ["--sim", "kinematic", "--learners", "ppo", "--trials", "1", "--steps", "8192",
            "--runs", str(runs), "--out", str(out), "--quiet"]  # fmt: skip
    proc = ScriptProcess("compare", *argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        wait_until(lambda: (runs / "ppo" / "config.json").is_file(), "the run", proc=proc)
        time.sleep(0.5)  # into train(), whose handler turns SIGINT into a stop
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=300)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"the runs are in {runs}" in err and f"python scripts/compare.py {argv[0]}" in err
    assert not (runs / "ppo" / "summary.json").exists()
    from rlsnac.cli.compare import compare_main  # the same command again, in this process

    assert compare_main(argv) == 0
    resumed = json.loads((runs / "ppo" / "summary.json").read_text())["resumed_from_step"]
    assert 0 < resumed[0] < 8192, resumed
    comparison.compare("kinematic", tmp_path / "ref", trials=1, steps=8192, learners=["ppo"],
                       runs_dir=tmp_path / "ref-runs")  # fmt: skip
    uninterrupted = np.load(tmp_path / "ref-runs" / "ppo" / "rewards.npy")
    assert np.load(runs / "ppo" / "rewards.npy").tobytes() == uninterrupted.tobytes()


def test_bad_learner_name_is_one_line(tmp_path):
    proc = run_script("compare", "--learners", "trpo", "--out", str(tmp_path))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "trpo" in proc.stderr


#: Sampling noise of a 1,000-step mean at the optimum (kinematic: the optimal policy's
#: 128 x 20,000-step check, 1.74241 +- 0.00020 for the mean, is a std of ~0.010 for one
#: 1,000-step window; docs/robot.md). A curve has ~100 independent windows per trial
#: per 100k steps, whose maximum is ~3 stds above their mean: 5 stds bound it.
WINDOW_NOISE = 5 * 0.010


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
def test_committed_comparison_never_beats_the_limit(sim):
    """The limit is a limit: no learner of the committed comparison is faster than the
    best achievable velocity on file (rlsnac/data/limits.json): its mean over trials,
    at every point of its curve, is at most the limit plus 5 stds of that mean's noise,
    no single trial's 1,000-step window is more than 5 window stds above it, and the
    mean final velocity is at most the limit."""
    path = ROOT / "renders" / f"compare_{sim}.json"
    if not path.is_file():
        pytest.skip(f"{path.name} not committed")
    meta = json.loads(path.read_text())
    limit = known_limit(sim)
    with np.load(path.with_suffix(".npz")) as f:
        curves = {k: f[k] for k in f.files}
    for key, v in meta["learners"].items():
        sm = curves[key]
        # A batched trial's 1,000-sample window spans 1000 / n_envs control steps of its
        # envs, which move in step (the same start, one policy): its noise is that of a
        # window n_envs times shorter, sqrt(n_envs) times the one-env noise.
        noise = WINDOW_NOISE * np.sqrt(v["config"]["config"]["learner"].get("n_envs", 1))
        assert np.nanmax(sm) <= limit + noise, (key, np.nanmax(sm), limit)
        mean = np.nanmean(sm, axis=0)
        assert np.nanmax(mean) <= limit + noise / np.sqrt(sm.shape[0]), (key, limit)
        finals = [x for x in v["final_per_trial"] if x is not None]
        assert np.mean(finals) <= limit, (key, finals, limit)


def test_short_run_table_shows_the_final_velocity():
    """A try shorter than the first checkpoint (5k) still shows its final velocity."""
    from rlsnac.experiments.comparison import table

    rewards = np.full((2, 3000), 0.5)
    st = comparison.row_stats(rewards, 1.742, 1.0, 0)
    meta = {"sim": "kinematic", "steps": 3000, "seed": 0, "window": 1000, "limit": 1.742,
            "learners": {"nac": {"label": "RLS-NAC", **st}}}  # fmt: skip
    text = table(meta)
    assert "| final (3,000) |" in text and "| RLS-NAC | 2 | 0.500 ± 0.000 (29 %) |" in text


def test_expected_duration_comes_from_the_packaged_seconds():
    from rlsnac.experiments.comparison import expected_seconds

    seconds = {"ppo": 400.0, "sga": None}
    got = expected_seconds("kinematic", ["ppo", "sga", "dqn"], {"ppo": 2, "sga": 10, "dqn": 1},
                           50_000, seconds)  # fmt: skip
    assert got == {"ppo": 400.0, "sga": None, "dqn": None}
    # By default the package's copy of the committed timings, which must equal them.
    from tools.compare_timings import compare_seconds
    from tools.timings import read_timings

    committed = compare_seconds(read_timings())["mujoco"]
    got = expected_seconds("mujoco", ["ppo", "nac"], {"ppo": 10, "nac": 10}, 100_000)
    assert got == {k: committed[k] * 10 for k in ("ppo", "nac")}
    from rlsnac.experiments.comparison import COMPARE_SECONDS

    assert json.loads(COMPARE_SECONDS.read_text()) == compare_seconds(read_timings())


def test_write_timings_records_the_trained_learners_and_the_packaged_copy(
    tmp_path, monkeypatch, capsys
):
    """`scripts/compare.py --write-timings` (tools/): after the package's comparison, each
    trained learner's seconds per 100k trial-steps go into the timings file and the
    package's copy; a redraw, which trains nothing, is refused in one line."""
    import shutil

    import tools.compare_timings as ct
    from rlsnac.core.result_files import read_results

    timings, seconds = tmp_path / "timings.json", tmp_path / "compare_seconds.json"
    shutil.copy(ROOT / "renders" / "timings.json", timings)
    monkeypatch.setattr(ct, "TIMINGS_FILE", timings)
    monkeypatch.setattr(ct, "COMPARE_SECONDS", seconds)
    before = json.loads(timings.read_text())["entries"]
    argv = [
        "--sim",
        "kinematic",
        "--learners",
        "sga",
        "--trials",
        "1",
        "--steps",
        "2000",
        "--out",
        str(tmp_path / "out"),
        "--runs",
        "none",
        "--quiet",
        "--write-timings",
    ]
    assert ct.compare_main(argv) == 0
    assert f"recorded 1 timings in {timings}" in capsys.readouterr().out
    after = json.loads(timings.read_text())["entries"]
    meta = read_results(tmp_path / "out" / "compare_kinematic.json")
    entry = after.pop("compare.kinematic.sga")
    assert entry["value"] == round(meta["learners"]["sga"]["wall_s_per_100k"], 3) > 0
    assert entry["command"] == "python scripts/compare.py " + " ".join(argv)
    assert after == {k: v for k, v in before.items() if k != "compare.kinematic.sga"}
    packaged = json.loads(seconds.read_text())
    assert packaged["kinematic"]["sga"] == entry["value"]
    assert packaged["mujoco"] == {k.split(".", 2)[2]: v["value"] for k, v in after.items()
                                  if k.startswith("compare.mujoco.")}  # fmt: skip
    assert ct.compare_main(["--from-data", "x.npz", "--write-timings"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--from-data trains none" in err
    assert json.loads(timings.read_text())["entries"]["compare.kinematic.sga"] == entry


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
def test_committed_comparison_redraws_byte_for_byte(sim, tmp_path):
    """`--from-data` on the committed comparison gives back its table and figure
    exactly (no sidecar needed: the results file is all it reads)."""
    import shutil

    for ext in ("npz", "json"):
        shutil.copy(ROOT / "renders" / f"compare_{sim}.{ext}", tmp_path)
    png, md = comparison.draw(tmp_path / f"compare_{sim}.npz")
    assert md.read_bytes() == (ROOT / "renders" / f"compare_{sim}.md").read_bytes()
    assert png.read_bytes() == (ROOT / "renders" / f"compare_{sim}.png").read_bytes()


def test_the_committed_regret_figure_redraws_byte_for_byte(tmp_path):
    """renders/regret.png (the README links it) is what `--regret` draws from the committed
    comparisons: stale data or a stale figure fails here."""
    npz = [ROOT / "renders" / f"compare_{sim}.npz" for sim in ("kinematic", "mujoco")]
    png = comparison.draw_regret(npz, tmp_path / "regret.png")
    assert png.read_bytes() == (ROOT / "renders" / "regret.png").read_bytes()


def test_regret_from_the_curves_equals_the_sum_over_the_raw_rewards():
    """Regret read off the saved curves is Σ (limit − r_t) over the raw rewards."""
    from rlsnac.experiments.comparison import (
        CURVE_EVERY,
        REGRET_STEPS,
        WINDOW,
        regret_curves,
        regret_stats,
    )
    from rlsnac.experiments.plots import trailing_mean

    rng = np.random.default_rng(3)
    rewards = rng.uniform(0.0, 3.0, (4, 25_000))
    limit = 1.742
    curves = trailing_mean(rewards, WINDOW)[:, CURVE_EVERY - 1 :: CURVE_EVERY]
    direct = (limit * REGRET_STEPS - rewards[:, :REGRET_STEPS].sum(axis=1)) / 100.0
    stats = regret_stats(curves, limit, CURVE_EVERY, WINDOW)
    assert np.allclose(stats["per_trial"], direct, rtol=0, atol=1e-9)
    every_window = regret_curves(curves, limit, CURVE_EVERY, WINDOW)
    assert every_window.shape == (4, 25)
    t = 7_000  # any multiple of the window
    expect = (limit * t - rewards[:, :t].sum(axis=1)) / 100.0
    assert np.allclose(every_window[:, t // WINDOW - 1], expect, rtol=0, atol=1e-9)


def test_the_committed_comparisons_have_a_regret_column():
    for sim in ("kinematic", "mujoco"):
        meta = json.loads((ROOT / "renders" / f"compare_{sim}.json").read_text())
        md = (ROOT / "renders" / f"compare_{sim}.md").read_text()
        assert "regret, first 20k steps (m)" in md
        for v in meta["learners"].values():
            g = v["regret_20k"]
            assert 0 < g["mean"] < meta["limit"] * 200  # metres lost over 20k steps
            assert f"| {g['mean']:.1f} ± {g['std']:.1f} |" in md


def test_a_mujoco_comparison_names_its_engine_and_merges_only_with_the_same(tmp_path):
    """A MuJoCo comparison records the MuJoCo and dm_control it ran on; `--merge` into a
    file made with other releases is refused (one table would mix two physics)."""
    from rlsnac.core.errors import UsageError
    from rlsnac.sims.registry import engine_versions

    kw = {"trials": 1, "steps": 200}
    comparison.compare("mujoco", tmp_path, learners=["sga"], **kw)
    path = tmp_path / "compare_mujoco.json"
    data = json.loads(path.read_text())
    assert data["engine_versions"] == engine_versions("mujoco") != {}
    data["engine_versions"] = {"mujoco": "0.0.1", "dm-control": "0.0.1"}
    path.write_text(json.dumps(data))
    before = path.read_bytes()
    with pytest.raises(UsageError, match="cannot mix"):
        comparison.compare("mujoco", tmp_path, learners=["nac"], merge=True, **kw)
    assert path.read_bytes() == before

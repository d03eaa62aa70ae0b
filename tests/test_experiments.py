"""Fig. 1 and the sensitivity table: files, contents, redraw from data."""

import csv
import json

import numpy as np
import pytest

from rlsnac.cli.fig1 import fig1_main
from rlsnac.cli.sweep import sweep_main
from rlsnac.experiments.plots import curve_stats, t95, trailing_mean


def test_trailing_mean_equals_obvious_loop():
    x = np.random.default_rng(0).normal(size=(3, 50))
    got = trailing_mean(x, 7)
    for t in range(50):
        np.testing.assert_allclose(got[:, t], x[:, max(0, t - 6) : t + 1].mean(axis=1))


def test_curve_stats_band():
    x = np.random.default_rng(1).normal(size=(10, 30))
    st = curve_stats(x, 5)
    sm = trailing_mean(x, 5)
    np.testing.assert_allclose(st["std"], sm.std(axis=0, ddof=1))
    np.testing.assert_allclose(st["ci95"], t95(9) * sm.std(axis=0, ddof=1) / np.sqrt(10))
    assert t95(9) == pytest.approx(2.262)


def test_fig1_writes_png_and_data_and_redraws(tmp_path, capsys):
    argv = ["--sim", "kinematic", "--trials", "3", "--steps", "600", "--smooth", "50",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert fig1_main(argv) == 0
    png, npz, meta = (tmp_path / f"fig1_kinematic.{e}" for e in ("png", "npz", "json"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(npz) as f:
        assert f["rewards_nac"].shape == (3, 600) and f["rewards_sga"].shape == (3, 600)
        nac = f["rewards_nac"]
    info = json.loads(meta.read_text())
    assert info["configs"]["nac"]["config"]["learner"]["lam"] == 0.5  # the paper's
    assert "engine_versions" not in info  # the kinematic model has no engine release
    assert info["final_velocity"]["nac"]["mean"] == pytest.approx(nac[:, -600:].mean())
    out = capsys.readouterr().out
    assert f"{info['final_velocity']['sga']['mean']:.3f}" in out
    png.unlink()
    assert fig1_main(["--from-data", str(npz)]) == 0
    assert png.exists() and png.stat().st_size > 10_000


def test_a_mujoco_fig1_names_the_engine_it_ran_on(tmp_path):
    from rlsnac.sims.registry import engine_versions

    argv = ["--sim", "mujoco", "--trials", "1", "--steps", "60", "--smooth", "10",
            "--out", str(tmp_path), "--quiet"]  # fmt: skip
    assert fig1_main(argv) == 0
    info = json.loads((tmp_path / "fig1_mujoco.json").read_text())
    assert info["engine_versions"] == engine_versions("mujoco") != {}


def test_fig1_redraw_without_data_is_a_clear_error(tmp_path, capsys):
    assert fig1_main(["--from-data", str(tmp_path / "none.npz")]) == 2
    assert "none.npz" in capsys.readouterr().err


def test_sweep_table(tmp_path):
    argv = ["--trials", "2", "--steps", "300", "--lams", "0.5", "0.9", "--alphas", "0.0003",
            "--out", str(tmp_path), "--workers", "1"]  # fmt: skip
    assert sweep_main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "sweep_nac_kinematic.csv")))
    assert [(float(r["lam"]), float(r["alpha"])) for r in rows] == [(0.5, 3e-4), (0.9, 3e-4)]
    md = (tmp_path / "sweep_nac_kinematic.md").read_text()
    assert md.count("\n") == 4 and f"{float(rows[1]['final_velocity_mean']):.3f}" in md
    assert (tmp_path / "sweep_nac_kinematic.png").stat().st_size > 5_000


def test_sweep_rejects_bad_grid_value(tmp_path, capsys):
    assert sweep_main(["--lams", "1.5", "--out", str(tmp_path)]) == 2
    assert "lam=1.5" in capsys.readouterr().err


def test_sweep_generic_grid_for_sga(tmp_path):
    argv = ["--algo", "sga", "--grid", "alpha=0.01,0.02", "trace=0.9", "--trials", "2",
            "--steps", "200", "--out", str(tmp_path), "--workers", "1"]  # fmt: skip
    assert sweep_main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "sweep_sga_kinematic_alpha_trace.csv")))
    assert [(float(r["alpha"]), float(r["trace"])) for r in rows] == [(0.01, 0.9), (0.02, 0.9)]
    assert sweep_main(["--algo", "sga", "--grid", "lam=0.5", "--out", str(tmp_path)]) == 2


def test_fig1_tag_with_a_dot_keeps_the_whole_name(tmp_path):
    argv = ["--trials", "2", "--steps", "100", "--smooth", "10", "--lam", "0.9",
            "--tag", "_lam0.9", "--out", str(tmp_path), "--quiet", "--workers", "1"]  # fmt: skip
    assert fig1_main(argv) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    # .meta.json: the volatile metadata beside the results (rlsnac/core/result_files.py)
    assert names == [f"fig1_kinematic_lam0.9.{e}" for e in ("json", "meta.json", "npz", "png")]


def _direct_velocity(config) -> dict:
    from rlsnac.training.run_stats import velocity_stats
    from rlsnac.training.trainer import train

    return velocity_stats(train(config, workers=1).rewards, config.window)


def test_sweep_cells_are_direct_runs_of_their_configs():
    """Each cell's numbers are those of `train` on that cell's config (the grid is used)."""
    from rlsnac.experiments.sweep import grid_configs, sweep
    from rlsnac.learners.sga import SGAConfig
    from rlsnac.training.run_config import TrainConfig

    base = TrainConfig(algo="sga", trials=2, steps=400, seed=1, learner=SGAConfig())
    grid = {"alpha": [0.005, 0.05], "trace": [0.5, 0.95]}
    rows = sweep(base, grid, workers=1)
    configs = grid_configs(base, grid)
    assert len(rows) == len(configs) == 4
    means = []
    for row, cfg in zip(rows, configs, strict=True):
        assert (row["alpha"], row["trace"]) == (cfg.learner.alpha, cfg.learner.trace)
        st = _direct_velocity(cfg)
        assert row["final_velocity_mean"] == st["mean"] and row["final_velocity_std"] == st["std"]
        means.append(st["mean"])
    assert len(set(means)) == 4  # the cells really differ


def test_sweep_with_two_workers_equals_one(tmp_path):
    from rlsnac.experiments.sweep import sweep
    from rlsnac.learners.nac import NACConfig
    from rlsnac.training.run_config import TrainConfig

    base = TrainConfig(algo="nac", trials=2, steps=300, seed=2, learner=NACConfig())
    grid = {"lam": [0.5, 0.9], "alpha": [3e-4, 1e-3]}
    one = sweep(base, grid, workers=1)
    two = sweep(base, grid, workers=2)
    assert one == two


def test_fig1_curves_are_direct_runs_of_both_configs(tmp_path):
    """Fig. 1's two curves are RLS-NAC with --lam and SGA with its defaults, not one learner
    twice: the saved per-trial rewards equal direct `train` runs (steps > the 1,000 window)."""
    from rlsnac.learners.nac import NACConfig
    from rlsnac.learners.sga import SGAConfig
    from rlsnac.training.run_config import TrainConfig
    from rlsnac.training.trainer import train

    argv = ["--trials", "2", "--steps", "1200", "--smooth", "50", "--lam", "0.9", "--seed", "3",
            "--out", str(tmp_path), "--quiet", "--workers", "1"]  # fmt: skip
    assert fig1_main(argv) == 0
    common = dict(sim="kinematic", trials=2, steps=1200, seed=3)
    direct = {
        "nac": train(TrainConfig(algo="nac", learner=NACConfig(lam=0.9), **common)).rewards,
        "sga": train(TrainConfig(algo="sga", learner=SGAConfig(), **common)).rewards,
    }
    with np.load(tmp_path / "fig1_kinematic.npz") as f:
        for algo, rewards in direct.items():
            np.testing.assert_array_equal(f[f"rewards_{algo}"], rewards, err_msg=algo)
    assert not np.array_equal(direct["nac"], direct["sga"])
    info = json.loads((tmp_path / "fig1_kinematic.json").read_text())
    assert info["configs"]["sga"]["config"]["algo"] == "sga"
    for algo, rewards in direct.items():
        fv = rewards[:, -1000:].mean(axis=1)
        assert info["final_velocity"][algo]["per_trial"] == list(fv)
        assert info["final_velocity"][algo]["mean"] == pytest.approx(fv.mean(), rel=1e-12)


def test_trying_a_command_writes_under_runs_not_renders(tmp_path, monkeypatch):
    """Without --out, the commands that regenerate committed files write under runs/:
    trying one never overwrites renders/ (docs/reproduction.md)."""
    from rlsnac.cli.compare import compare_main

    monkeypatch.chdir(tmp_path)
    tiny = ["--trials", "2", "--steps", "100", "--workers", "1"]
    assert fig1_main([*tiny, "--smooth", "10", "--quiet"]) == 0
    assert sweep_main([*tiny, "--lams", "0.5", "--alphas", "3e-4"]) == 0
    assert compare_main(["--learners", "sga", "--runs", "none", "--quiet", *tiny]) == 0
    assert not (tmp_path / "renders").exists()
    written = {p.parent.name for p in (tmp_path / "runs").rglob("*.json")}
    assert {"fig1", "compare"} <= written and (tmp_path / "runs" / "sweep").is_dir()


def test_identical_results_rewrite_identical_bytes(tmp_path):
    """The volatile metadata (commit, versions, wall times) goes to the .meta.json
    sidecar: rerunning the same experiment leaves the result file byte for byte as it
    was, so regenerating renders/ leaves `git status` clean; the sidecar changes."""
    argv = ["--trials", "2", "--steps", "100", "--smooth", "10", "--out", str(tmp_path),
            "--quiet", "--workers", "1"]  # fmt: skip
    assert fig1_main(argv) == 0
    first = (tmp_path / "fig1_kinematic.json").read_bytes()
    side = json.loads((tmp_path / "fig1_kinematic.meta.json").read_text())
    assert "wall_time_s" in side and "versions" in json.dumps(side)
    assert b"wall_time_s" not in first and b"git_commit" not in first
    assert fig1_main(argv) == 0
    assert (tmp_path / "fig1_kinematic.json").read_bytes() == first

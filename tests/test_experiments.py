"""Fig. 1 and the sensitivity table: files, contents, redraw from data."""

import csv
import json

import numpy as np
import pytest

from rlsnac.cli import fig1_main, sweep_main
from rlsnac.plots import curve_stats, t95, trailing_mean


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
    assert info["final_velocity"]["nac"]["mean"] == pytest.approx(nac[:, -600:].mean())
    out = capsys.readouterr().out
    assert f"{info['final_velocity']['sga']['mean']:.3f}" in out
    png.unlink()
    assert fig1_main(["--from-data", str(npz)]) == 0
    assert png.exists() and png.stat().st_size > 10_000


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
    assert names == [f"fig1_kinematic_lam0.9.{e}" for e in ("json", "npz", "png")]

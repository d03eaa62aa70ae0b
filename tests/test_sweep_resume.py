"""A killed sweep rerun with the same command computes only the cells it had not finished."""

import signal
import subprocess

from _helpers import ScriptProcess, wait_until

from rlsnac.cli.sweep import sweep_main
from rlsnac.experiments import sweep as sweep_mod

# 6 cells of ~0.25 s each on an idle core: slow enough to kill the sweep between cells
# (the wait polls every 10 ms).
ARGV = [
    "--grid", "alpha=0.0001,0.0003,0.001", "lam=0.8,0.9", "--trials", "4", "--steps", "30000",
    "--workers", "1", "--name", "s",
]  # fmt: skip


def test_killed_sweep_recomputes_only_unfinished_cells(tmp_path, monkeypatch, capsys):
    ref, run = tmp_path / "ref", tmp_path / "run"
    assert sweep_main([*ARGV, "--out", str(ref)]) == 0
    cells = run / "s.cells"
    proc = ScriptProcess("sweep", *ARGV, "--out", str(run), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)  # fmt: skip
    wait_until(lambda: len(list(cells.glob("cell-*.json"))) >= 2, "2 cells", proc=proc,
               interval=0.01)  # fmt: skip
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "s.csv").exists()  # it died mid-sweep
    before = {f.name: f.stat().st_mtime_ns for f in cells.glob("cell-*.json")}
    assert 2 <= len(before) < 6

    calls = []
    run_one = sweep_mod._run_one
    monkeypatch.setattr(sweep_mod, "_run_one", lambda args: calls.append(args) or run_one(args))
    capsys.readouterr()
    assert sweep_main([*ARGV, "--out", str(run)]) == 0
    assert len(calls) == 6 - len(before)
    assert f"{len(before)} of 6 cells already done" in capsys.readouterr().err
    for name, mtime in before.items():  # finished cells were not rewritten
        assert (cells / name).stat().st_mtime_ns == mtime
    for ext in (".csv", ".md"):
        assert (ref / f"s{ext}").read_bytes() == (run / f"s{ext}").read_bytes()


def test_fresh_recomputes_every_cell(tmp_path, monkeypatch):
    argv = ["--grid", "alpha=0.0003,0.001", "lam=0.8,0.9", "--trials", "2", "--steps", "500",
            "--workers", "1", "--name", "s", "--out", str(tmp_path)]  # fmt: skip
    assert sweep_main(argv) == 0
    first = (tmp_path / "s.csv").read_bytes()
    calls = []
    run_one = sweep_mod._run_one
    monkeypatch.setattr(sweep_mod, "_run_one", lambda args: calls.append(args) or run_one(args))
    assert sweep_main(argv) == 0
    assert calls == []  # every cell was done
    assert sweep_main([*argv, "--fresh"]) == 0
    assert len(calls) == 4
    assert (tmp_path / "s.csv").read_bytes() == first


def test_a_cell_of_another_config_is_not_reused(tmp_path):
    from rlsnac.training.run_config import TrainConfig

    base = TrainConfig(trials=2, steps=300)
    grid = {"alpha": [0.001, 0.002]}
    rows = sweep_mod.sweep(base, grid, workers=1, cells_dir=tmp_path)
    other = sweep_mod.sweep(
        TrainConfig(trials=2, steps=300, seed=1), grid, workers=1, cells_dir=tmp_path
    )
    assert rows != other and len(list(tmp_path.glob("cell-*.json"))) == 4
    assert sweep_mod.sweep(base, grid, workers=1, cells_dir=tmp_path) == rows

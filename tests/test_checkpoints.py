"""Checkpoints that cannot run code, two generations to fall back to, O(new steps) each."""

import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _helpers import mujoco_or_skip

from rlsnac.cli import train_main
from rlsnac.core.state_files import StateFileError, read_state, state_bytes, write_state
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import generations
from rlsnac.training.trainer import train


def test_state_file_round_trips_rng_states_bit_for_bit(tmp_path):
    pcg = np.random.Generator(np.random.PCG64(np.random.SeedSequence(5)))
    pcg.random(3)
    mt = np.random.RandomState(np.random.MT19937(np.random.SeedSequence(6)))
    mt.standard_normal()  # has_gauss / gauss set
    tree = {
        "pcg": pcg.bit_generator.state,
        "mt": mt.get_state(legacy=False),
        "floats": [float("nan"), float("inf"), -0.0, 1 / 3],
        "big": 2**127 + 1,
        "tuple": (1, "a", None, True),
        "scalar": np.float64(2.5),
        "int_scalar": np.int64(7),
        "zero_d": np.array(4),
        "bools": np.array([True, False]),
        "u32": np.arange(5, dtype=np.uint32),
    }
    write_state(tmp_path / "s.npz", tree)
    back = read_state(tmp_path / "s.npz")
    assert back["big"] == 2**127 + 1 and back["tuple"] == (1, "a", None, True)
    assert back["scalar"] == 2.5 and isinstance(back["scalar"], np.float64)
    assert back["zero_d"].shape == () and back["u32"].dtype == np.uint32
    assert np.isnan(back["floats"][0]) and back["floats"][1:] == [float("inf"), -0.0, 1 / 3]
    pcg2 = np.random.Generator(np.random.PCG64())
    pcg2.bit_generator.state = back["pcg"]
    mt2 = np.random.RandomState(np.random.MT19937())
    mt2.set_state(back["mt"])
    np.testing.assert_array_equal(pcg.random(10), pcg2.random(10))
    np.testing.assert_array_equal(mt.standard_normal(10), mt2.standard_normal(10))


def test_state_file_refuses_what_it_cannot_hold_safely(tmp_path):
    with pytest.raises(TypeError):
        state_bytes({"f": open})  # a callable
    with pytest.raises(TypeError):
        state_bytes({"o": np.array([object()])})  # an object array
    data = state_bytes({"a": np.ones(50)})
    for cut in (len(data) // 2, len(data) - 5):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with pytest.raises(StateFileError):
            read_state(tmp_path / "cut.npz")
    flipped = bytearray(data)
    flipped[data.index(np.ones(50).tobytes()) + 3] ^= 0x10  # inside the array's bytes
    (tmp_path / "flip.npz").write_bytes(bytes(flipped))
    with pytest.raises(StateFileError, match="CRC|cannot be read"):
        read_state(tmp_path / "flip.npz")


class _Plant:
    """Unpickling this creates `path`: what a crafted checkpoint could do."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _object_npy(payload) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.array([payload], dtype=object), allow_pickle=True)
    return buf.getvalue()


ARGS = ["--trials", "2", "--steps", "1000", "--checkpoint-every", "100", "--quiet", "--seed", "2"]
SIMS = {
    "kinematic": ["--sim", "kinematic"],
    "mujoco": ["--sim", "mujoco", "--steps", "300", "--workers", "1"],
}


def _reference(tmp_path, sim) -> tuple[Path, list[str]]:
    if sim == "mujoco":
        mujoco_or_skip()
    args = [*ARGS, *SIMS[sim]]
    ref = tmp_path / "ref"
    assert train_main([*args, "--out", str(ref)]) == 0
    return ref, args


def _as_killed(ref: Path, run: Path) -> Path:
    """A copy of a finished run as a killed one would look (no summary.json)."""
    shutil.copytree(ref, run)
    (run / "summary.json").unlink()
    (run / "rewards.npy").unlink()
    return run / "checkpoints" / "unit-000"


@pytest.mark.parametrize("sim", list(SIMS))
@pytest.mark.parametrize("damage", ["truncate", "flip-chunk"])
def test_corrupt_newest_generation_falls_back_bit_identical(sim, damage, tmp_path, capsys):
    ref, _ = _reference(tmp_path, sim)
    folder = _as_killed(ref, tmp_path / "run")
    gens = generations(folder)
    assert len(gens) == 2  # the newest and the one before; older ones are removed
    newest, older = gens
    if damage == "truncate":
        newest.write_bytes(newest.read_bytes()[:-40])
    else:  # the reward chunk only the newest generation lists
        chunk = folder / read_state(newest)["chunks"][-1][2]
        data = bytearray(chunk.read_bytes())
        data[-3] ^= 0x01
        chunk.write_bytes(bytes(data))
    capsys.readouterr()
    assert train_main(["--resume", str(tmp_path / "run"), "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: checkpoint") and newest.name in err[0]
    assert (ref / "rewards.npy").read_bytes() == (tmp_path / "run" / "rewards.npy").read_bytes()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["resumed_from_step"] == [int(read_state(older)["t"])] * 2


def test_nothing_to_fall_back_to_is_one_line_exit_2(tmp_path, capsys):
    ref, _ = _reference(tmp_path, "kinematic")
    folder = _as_killed(ref, tmp_path / "run")
    for gen in generations(folder):
        gen.write_bytes(gen.read_bytes()[:100])
    capsys.readouterr()
    assert train_main(["--resume", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("train.py: error: --resume") and "no usable checkpoint" in err
    assert not (tmp_path / "run" / "rewards.npy").exists()


@pytest.mark.parametrize("where", ["old-pickle", "as-generation", "object-array", "chunk"])
def test_crafted_checkpoint_never_runs_code(where, tmp_path, capsys):
    ref, _ = _reference(tmp_path, "kinematic")
    folder = _as_killed(ref, tmp_path / "run")
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_Plant(marker))
    pickle.loads(payload)  # the payload works ...
    assert marker.exists()
    marker.unlink()  # ... and resume must never run it
    gens = generations(folder)
    if where == "old-pickle":
        shutil.rmtree(folder)
        (folder.parent / "unit-000.pkl").write_bytes(payload)
    elif where == "as-generation":
        for gen in gens:
            gen.write_bytes(payload)
    elif where == "object-array":
        for gen in gens:
            with zipfile.ZipFile(gen, "a") as zf:
                zf.writestr("evil.npy", _object_npy(_Plant(marker)))
    else:  # every chunk an object array
        for chunk in folder.glob("rewards-*.npy"):
            chunk.write_bytes(_object_npy(_Plant(marker)))
    capsys.readouterr()
    assert train_main(["--resume", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    if where == "old-pickle":
        assert "pickle" in err and "can run code" in err
    assert not marker.exists()


def test_checkpoint_writes_only_the_new_steps(tmp_path, monkeypatch):
    """Each checkpoint writes a reward chunk of the steps since the last one: O(new data)."""
    written = []
    replace = os.replace

    def spy(src, dst, *args, **kwargs):
        written.append((Path(dst).name, os.path.getsize(src)))
        return replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", spy)
    cfg = TrainConfig(trials=3, steps=3000, seed=1)
    res = train(cfg, run_dir=tmp_path, checkpoint_every=250)
    chunks = [size for name, size in written if name.startswith("rewards-")]
    states = [size for name, size in written if name.startswith("state-")]
    assert len(chunks) == len(states) == 12
    assert len(set(chunks)) == 1  # the last chunk is as large as the first
    # the generation grows only by its list of chunks (a line each), not with the rewards
    assert (max(states) - min(states)) / (len(states) - 1) < 100
    np.testing.assert_array_equal(res.rewards, train(cfg).rewards)


def test_wall_time_checkpoints_do_not_change_results(tmp_path):
    cfg = TrainConfig(trials=2, steps=2000, seed=4)
    timed = train(cfg, run_dir=tmp_path, checkpoint_seconds=1e-9)  # at every 64-step poll
    np.testing.assert_array_equal(timed.rewards, train(cfg).rewards)
    state = read_state(generations(tmp_path / "checkpoints" / "unit-000")[0])
    assert len(state["chunks"]) > 20

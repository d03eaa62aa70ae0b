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

from rlsnac.cli.train import train_main
from rlsnac.core.state_files import StateFileError, read_state, state_bytes, write_state
from rlsnac.learners.sga import SGAConfig
from rlsnac.training.checkpoints import generations
from rlsnac.training.run_config import TrainConfig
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


# --- Rewards stream to disk: memory bounded by a chunk, not by the run ----------------------


def _spy_buffers(monkeypatch) -> list[tuple[int, int, int, int]]:
    """(buffer width, first step it holds, t_a, t_b) of every `_Unit.advance` call."""
    from rlsnac.training import trainer

    seen = []
    advance = trainer._Unit.advance

    def spy(self, t_a, t_b):
        seen.append((self.rewards.shape[1], self.offset, t_a, t_b))
        return advance(self, t_a, t_b)

    monkeypatch.setattr(trainer._Unit, "advance", spy)
    return seen


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "step-by-step"])
def test_a_full_buffer_forces_a_checkpoint_and_rewards_stay_bit_identical(
    compiled, tmp_path, monkeypatch
):
    """With a run directory a unit holds at most a chunk of rewards: a chunk of 100 steps
    (3 trials, 300 values) over 1,050 steps forces 10 checkpoints, and rewards.npy,
    streamed together from 11 chunks, is the in-memory run's rewards bit for bit."""
    from rlsnac.training import checkpoints

    cfg = TrainConfig(trials=3, steps=1050, seed=3, algo="sga", learner=SGAConfig())
    plain = train(cfg, compiled=compiled)  # in memory: no run directory
    monkeypatch.setattr(checkpoints, "CHUNK_VALUES", 3 * 100)
    seen = _spy_buffers(monkeypatch)
    res = train(cfg, run_dir=tmp_path, compiled=compiled)  # no checkpoint_every / seconds
    assert {w for w, _, _, _ in seen} == {100}  # the buffer never exceeds its chunk
    assert all(off <= a < b <= off + w for w, off, a, b in seen)
    state = read_state(generations(tmp_path / "checkpoints" / "unit-000")[0])
    assert [c[:2] for c in state["chunks"]] == [
        [a, min(a + 100, 1050)] for a in range(0, 1050, 100)
    ]
    # the result is rewards.npy, memory-mapped read-only, equal to the in-memory run's
    assert isinstance(res.rewards, np.memmap) and not res.rewards.flags.writeable
    assert Path(res.rewards.filename) == (tmp_path / "rewards.npy").resolve()
    assert res.rewards.tobytes() == plain.rewards.tobytes()
    import io

    buf = io.BytesIO()
    np.save(buf, plain.rewards)
    assert (tmp_path / "rewards.npy").read_bytes() == buf.getvalue()  # as np.save writes it
    assert np.load(tmp_path / "rewards.npy").tobytes() == plain.rewards.tobytes()
    assert not list(tmp_path.glob(".rewards.npy.*"))  # no temp file left


def test_resume_streams_the_chunks_and_is_bit_identical(tmp_path, monkeypatch):
    """A run stopped after 4 forced checkpoints (as if killed in its 5th) resumes without
    loading its rewards: the unit's buffer is still one chunk, starting at the resumed
    step, and rewards.npy is the uninterrupted run's bit for bit."""
    from rlsnac.training import checkpoints, trainer

    cfg = TrainConfig(trials=2, steps=1000, seed=6, algo="sga", learner=SGAConfig())
    plain = train(cfg)
    monkeypatch.setattr(checkpoints, "CHUNK_VALUES", 2 * 150)
    save, calls = trainer.save_checkpoint, []

    def killed_in_the_fifth(folder, state, rewards, chunks):
        calls.append(int(state["t"]))
        if len(calls) == 5:
            raise KeyboardInterrupt("killed")
        return save(folder, state, rewards, chunks)

    monkeypatch.setattr(trainer, "save_checkpoint", killed_in_the_fifth)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, run_dir=tmp_path)
    monkeypatch.setattr(trainer, "save_checkpoint", save)
    newest = generations(tmp_path / "checkpoints" / "unit-000")[0]
    assert "rewards" not in checkpoints.load_checkpoint(newest)  # checked, not loaded
    seen = _spy_buffers(monkeypatch)
    res = train(cfg, run_dir=tmp_path, resume=True)
    assert res.resumed_from_step == [600, 600]
    assert {w for w, _, _, _ in seen} == {150} and seen[0][1:3] == (600, 600)
    assert res.rewards.tobytes() == plain.rewards.tobytes()
    assert np.load(tmp_path / "rewards.npy").tobytes() == plain.rewards.tobytes()


def test_a_chunk_corrupted_before_the_end_stops_the_assembly(tmp_path, monkeypatch):
    """rewards.npy is assembled only from chunks whose CRC-32 matches: no file otherwise."""
    from rlsnac.training import checkpoints, trainer

    monkeypatch.setattr(checkpoints, "CHUNK_VALUES", 2 * 100)
    save = trainer.save_checkpoint

    def flip_the_first_chunk(folder, state, rewards, chunks):
        save(folder, state, rewards, chunks)
        if int(state["t"]) == 500:  # long after the first chunk was written
            first = Path(folder) / chunks[0][2]
            data = bytearray(first.read_bytes())
            data[-9] ^= 0x01
            first.write_bytes(bytes(data))

    monkeypatch.setattr(trainer, "save_checkpoint", flip_the_first_chunk)
    with pytest.raises(
        checkpoints.CheckpointError, match="rewards-000000000000-000000000100.npy is corrupt"
    ):
        train(TrainConfig(trials=2, steps=600, seed=1), run_dir=tmp_path)
    assert not list(tmp_path.glob("*rewards.npy*"))


def test_units_send_back_no_rewards_with_a_run_directory(tmp_path):
    """A pool worker's or Ray task's result names its chunks; the rewards stay on disk."""
    from rlsnac.training.trainer import Job, run_unit

    cfg = TrainConfig(trials=2, steps=300, seed=2)
    out = run_unit(Job(cfg, [0, 1], str(tmp_path / "unit-000"), 0, None, chunk=128))
    assert "rewards" not in out and [c[:2] for c in out["chunks"]] == [
        [0, 128],
        [128, 256],
        [256, 300],
    ]
    assert "chunks" not in run_unit(Job(cfg, [0, 1], None, 0, None))


def test_write_run_keeps_an_assembled_rewards_npy_and_copies_it_elsewhere(tmp_path, monkeypatch):
    from rlsnac.training.run_dir import summarize, write_run

    cfg = TrainConfig(trials=2, steps=500, seed=8)
    res = train(cfg, run_dir=tmp_path / "run")
    before = (tmp_path / "run" / "rewards.npy").stat()
    written = []
    replace = os.replace
    monkeypatch.setattr(os, "replace", lambda s, d: (written.append(Path(d).name), replace(s, d)))
    summary = write_run(res, tmp_path / "run")
    assert "rewards.npy" not in written and "summary.json" in written
    after = (tmp_path / "run" / "rewards.npy").stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert summary["final_velocity"] == summarize(train(cfg))["final_velocity"]
    write_run(res, tmp_path / "copy")  # another directory: a copy of the file
    assert (tmp_path / "copy" / "rewards.npy").read_bytes() == (
        tmp_path / "run" / "rewards.npy"
    ).read_bytes()

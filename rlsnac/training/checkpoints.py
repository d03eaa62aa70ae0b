"""The checkpoint format: a unit's generations and its CRC'd reward chunks.

    <run>/checkpoints/    units.json (the trial grouping) and one folder per unit:
        unit-XXX/state-<t>.npz           a generation: every state needed to continue from
                                         step t, no pickle (`rlsnac.core.state_files`); the newest
                                         two are kept
        unit-XXX/rewards-<a>-<b>.npy     the rewards of steps a <= t < b, written once
                                         (a checkpoint costs O(new steps), not O(t))

Every file is written atomically (temp file + rename). A generation lists its reward
chunks with their CRC-32; `select_checkpoint` takes the newest generation that reads
back whole and falls back to the one before (with a warning) when it does not.

Memory. With a run directory a unit holds only the rewards since its last checkpoint,
at most `chunk_steps(trials in the unit)` steps (`CHUNK_VALUES` floats, 64 MB): when
that buffer is full the unit checkpoints. Checking a generation streams through its
chunks (CRC-32 in pieces, never the whole rewards in memory), and at the end
`assemble_rewards` streams the chunks into rewards.npy (atomically), which the result
then holds as a read-only memory map. So a run's memory does not grow with its steps.

The other files of a run directory are `rlsnac.training.run_dir`'s. Layer: training.
"""

from __future__ import annotations

import io
import os
import zlib
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_stream_atomic
from rlsnac.core.errors import UsageError
from rlsnac.core.state_files import StateFileError, read_state, write_state

#: The folder of a run directory that holds the checkpoints.
CHECKPOINT_DIR = "checkpoints"
#: The checkpoint format's version, stored in every checkpoint and checked on load.
CKPT_VERSION = 2
#: Generations of a unit's checkpoint kept on disk (the newest, and one to fall back to).
GENERATIONS = 2
#: The most rewards (float64 values, 64 MB) a unit holds in memory with a run directory.
CHUNK_VALUES = 2**23
#: Bytes read or written at once when a chunk or rewards.npy is streamed.
PIECE = 2**23


class CheckpointError(UsageError):
    """A run directory whose checkpoints cannot be used (corrupt, foreign, or pickles)."""


def unit_dir(run_dir: Path | None, unit_index: int) -> str | None:
    """The folder of unit `unit_index`'s checkpoint generations and reward chunks."""
    if run_dir is None:
        return None
    return str(Path(run_dir) / CHECKPOINT_DIR / f"unit-{unit_index:03d}")


def generation_name(t: int) -> str:
    """The file name of a unit's checkpoint generation at step t."""
    return f"state-{t:012d}.npz"


def generation_step(path: str | Path) -> int:
    """The step t of a checkpoint generation, read from its file name (`generation_name`)."""
    return int(Path(path).name[len("state-") : -len(".npz")])


def generations(folder: str | Path) -> list[Path]:
    """The unit's checkpoint generations, newest first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(folder.glob("state-*.npz"), reverse=True)


def _crc(data: bytes) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


def chunk_steps(num_trials: int) -> int:
    """Steps of rewards a unit of `num_trials` trials holds at most before it checkpoints."""
    return max(1, CHUNK_VALUES // max(1, int(num_trials)))


def npy_header(shape: tuple[int, ...]) -> bytes:
    """The .npy header np.save writes for a C-ordered float64 array of `shape` (also how
    `rlsnac.training.run_dir` tells that an array is the whole of a .npy file)."""
    buf = io.BytesIO()
    descr = np.lib.format.dtype_to_descr(np.dtype(np.float64))
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": tuple(int(k) for k in shape)}
    )
    return buf.getvalue()


def _write_rows(f, rows: np.ndarray) -> int:
    """Writes float64 `rows` (n, m) to `f` as np.save would, a row at a time (no copy of a
    C-ordered buffer's rows); returns the CRC-32 of the bytes written."""
    header = npy_header(rows.shape)
    f.write(header)
    crc = _crc(header)
    for row in rows:
        data = np.ascontiguousarray(row, dtype=np.float64)
        f.write(data)
        crc = zlib.crc32(data, crc) & 0xFFFFFFFF
    return crc


def save_checkpoint(folder: str | Path, state: dict, rewards: np.ndarray, chunks: list) -> None:
    """Writes one generation of a unit at step `state["t"]`.

    `rewards` (n, t - a) holds the unit's rewards of the steps a <= t' < t since its last
    chunk (a = the end of the last chunk, 0 without one); `chunks` ([a, b, file, crc], in
    step order, updated in place) the chunks already on disk. Those steps are written as a
    new chunk; then the generation; then generations beyond the newest GENERATIONS and
    chunks that no kept generation lists are removed.
    """
    folder = Path(folder)
    t = int(state["t"])
    a = chunks[-1][1] if chunks else 0
    if rewards.shape[1] != t - a:
        raise ValueError(f"rewards of {rewards.shape[1]} steps; expected steps {a} to {t}")
    if t > a:
        name = f"rewards-{a:012d}-{t:012d}.npy"
        crc = []
        # Streamed a row at a time: no copy of the chunk in memory.
        write_stream_atomic(folder / name, lambda f: crc.append(_write_rows(f, rewards)),
                            fsync=False)  # fmt: skip
        chunks.append([a, t, name, crc[0]])
    write_state(folder / generation_name(t), {**state, "chunks": [list(c) for c in chunks]})
    for old in generations(folder)[GENERATIONS:]:
        old.unlink(missing_ok=True)
    # The kept generations list prefixes of `chunks`; any other chunk is stale (written
    # past a generation that a resume fell back from, or by a killed writer).
    listed = {name for _, _, name, _ in chunks}
    for f in folder.glob("rewards-*.npy"):
        if f.name not in listed:
            f.unlink(missing_ok=True)


def _chunk_header(f, chunk: Path, n: int, m: int) -> int:
    """Checks that the open chunk `f` is a float64 (n, m) C-ordered .npy of exactly that
    size (never unpickling); returns its header's length."""
    try:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"npy version {version}")
    except (ValueError, OSError, EOFError, SyntaxError) as err:
        raise CheckpointError(f"{chunk}: not a plain numpy array ({err})") from None
    if dtype != np.float64 or fortran or shape != (n, m):
        raise CheckpointError(
            f"{chunk} has shape {shape} and dtype {dtype}; expected {(n, m)} float64"
        )
    header = f.tell()
    if os.fstat(f.fileno()).st_size != header + 8 * n * m:
        raise CheckpointError(f"{chunk} is truncated or too long")
    return header


def _check_chunk(chunk: Path, n: int, m: int, crc: int | None) -> int:
    """Streams through a chunk: its CRC-32 (unless `crc` is None), then its header and
    size; returns the header's length. CheckpointError if it does not read back whole."""
    try:
        with open(chunk, "rb") as f:
            if crc is not None:
                got = 0
                while block := f.read(PIECE):
                    got = zlib.crc32(block, got) & 0xFFFFFFFF
                if got != crc:
                    raise CheckpointError(f"{chunk} is corrupt (CRC-32 mismatch)")
                f.seek(0)
            return _chunk_header(f, chunk, n, m)
    except OSError as err:
        raise CheckpointError(f"{chunk} cannot be read ({err})") from None


def load_checkpoint(path: str | Path, verify: bool = True) -> dict:
    """One generation, its reward chunks checked but not loaded; never unpickles.

    Each chunk listed must be contiguous with the one before, read back whole (its CRC-32,
    streamed: memory does not grow with the run; skipped when `verify` is False) and hold
    (n, b - a) float64. Raises CheckpointError if the generation or a chunk does not.
    """
    path = Path(path)
    try:
        state = read_state(path)
    except StateFileError as err:
        raise CheckpointError(str(err)) from None
    if not isinstance(state, dict) or state.get("version") != CKPT_VERSION:
        raise CheckpointError(f"{path} is not a version-{CKPT_VERSION} rlsnac checkpoint")
    try:
        t, chunks, n = int(state["t"]), state["chunks"], len(state["trial_ids"])
        end = 0
        for a, b, name, crc in chunks:
            if a != end or b <= a or "/" in name or "\\" in name:
                raise CheckpointError(f"{path}: its reward chunks are not contiguous")
            _check_chunk(path.parent / name, n, b - a, int(crc) if verify else None)
            end = b
        if end != t:
            raise CheckpointError(f"{path}: its reward chunks end at {end}, not at step {t}")
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, CheckpointError):
            raise
        raise CheckpointError(f"{path} is not a valid rlsnac checkpoint ({err})") from None
    return state


def assemble_rewards(path: str | Path, trials: int, steps: int, units: list) -> np.memmap:
    """Streams the units' reward chunks into the .npy `path` (trials, steps) and returns it
    opened read-only as a memory map.

    `units`: (folder, trial_ids, chunks) per unit, its chunks covering steps 0..steps. The
    file is written row after row in pieces of at most `PIECE` bytes (memory does not grow
    with the run) to a temp name in the same folder, fsynced and renamed; each chunk's
    CRC-32 is checked on the way (CheckpointError and no file if one does not match).
    """
    path = Path(path)
    where: dict[int, tuple[int, int]] = {}
    plan = []
    for u, (folder, ids, chunks) in enumerate(units):
        ends = [0] + [int(b) for _, b, _, _ in chunks]
        if [int(a) for a, _, _, _ in chunks] != ends[:-1] or ends[-1] != steps:
            raise CheckpointError(f"{folder}: its reward chunks do not cover steps 0..{steps}")
        # Rows read in file order (ids ascending, as `units_for` makes them) let each chunk's
        # CRC-32 be checked while it is copied; otherwise a first pass checks them.
        in_order = list(ids) == sorted(ids)
        parts = []
        for a, b, name, crc in chunks:
            chunk = Path(folder) / name
            header = _check_chunk(chunk, len(ids), b - a, None if in_order else int(crc))
            parts.append([chunk, b - a, header, int(crc), None])
        plan.append((parts, in_order))
        for r, k in enumerate(ids):
            where[int(k)] = (u, r)
    if sorted(where) != list(range(trials)):
        raise CheckpointError(f"the units' trials do not cover 0..{trials - 1}")
    buf = bytearray(min(PIECE, 8 * max(1, steps)))

    def write(f) -> None:
        f.write(npy_header((trials, steps)))
        for k in range(trials):
            u, r = where[k]
            parts, in_order = plan[u]
            for part in parts:
                chunk, m, header, _, _ = part
                with open(chunk, "rb") as src:
                    if in_order and r == 0:
                        part[4] = _crc(src.read(header))
                    src.seek(header + 8 * m * r)
                    left = 8 * m
                    while left:
                        view = memoryview(buf)[: min(left, len(buf))]
                        if src.readinto(view) != len(view):
                            raise CheckpointError(f"{chunk} is truncated")
                        if in_order:
                            part[4] = zlib.crc32(view, part[4]) & 0xFFFFFFFF
                        f.write(view)
                        left -= len(view)
        for parts, in_order in plan:
            for chunk, _, _, crc, got in parts:
                if in_order and got != crc:
                    raise CheckpointError(f"{chunk} is corrupt (CRC-32 mismatch)")

    write_stream_atomic(path, write)
    return np.load(path, mmap_mode="r", allow_pickle=False)


def refuse_pickles(run_dir: Path) -> None:
    """Old runs' checkpoints were pickles, which can run code when loaded: refused."""
    old = sorted((Path(run_dir) / CHECKPOINT_DIR).glob("unit-*.pkl"))
    if old:
        raise CheckpointError(
            f"{old[0]} is a pickle checkpoint of an older rlsnac; pickles can run code when "
            "loaded, so they are not read any more: train the run again"
        )


def select_checkpoint(folder: str | None, warn=None) -> str | None:
    """The newest generation in `folder` that reads back whole (None if there is none).

    A generation that does not read back is renamed `*.corrupt` and the one before it
    is tried, with one line to `warn`; CheckpointError if none reads back.
    """
    if folder is None:
        return None
    gens = generations(folder)
    bad = []
    for gen in gens:
        try:
            ck = load_checkpoint(gen)
        except CheckpointError as err:
            bad.append((gen, err))
            continue
        for g, err in bad:
            g.replace(g.with_name(g.name + ".corrupt"))
            if warn is not None:
                warn(
                    f"warning: checkpoint {g} cannot be used ({err}); continuing from the "
                    f"previous generation, step {int(ck['t'])} (same results)"
                )
        return str(gen)
    if bad:
        raise CheckpointError(
            f"no usable checkpoint in {folder}: {bad[0][1]}"
            + ("" if len(bad) < 2 else f" (and {len(bad) - 1} older generation(s) too)")
        )
    return None


def checkpoint_step(folder: str | Path) -> int:
    """The step of a unit's newest generation (0 if it has none)."""
    gens = generations(folder)
    return generation_step(gens[0]) if gens else 0

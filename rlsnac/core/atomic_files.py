"""Atomic result files: write to a temporary file in the same folder, then rename.

A reader (or a crash) sees either the old file or the new one, never half a file.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


def write_bytes_atomic(path: str | os.PathLike, data: bytes, fsync: bool = True) -> None:
    """Atomic replace of `path` by `data`. `fsync=False` still survives a killed process
    (the rename is atomic) but not a power cut; checkpoints use it to stay cheap."""
    write_stream_atomic(path, lambda f: f.write(data), fsync)


def write_stream_atomic(path: str | os.PathLike, write, fsync: bool = True) -> None:
    """Atomic replace of `path` by what `write(file)` writes (no copy in memory).

    Either `path` holds all of the new data, or it is as it was (a full disk, an I/O error
    or a kill leaves the old file in place). A failed write raises OSError naming `path`.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise _naming(err, path) from err
    try:
        # mkstemp makes the file 0600; give results the usual permissions.
        os.chmod(tmp, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _naming(err, path) from err
        raise


def _naming(err: OSError, path: Path) -> OSError:
    """The same error, naming the file that could not be written (a failed `write()` on a
    file object names none)."""
    if err.filename is not None and str(err.filename) == str(path):
        return err
    return OSError(err.errno, err.strerror or str(err), str(path))


def write_json_atomic(path: str | os.PathLike, obj: object) -> None:
    text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=True) + "\n"
    write_bytes_atomic(path, text.encode())


def write_npy_atomic(path: str | os.PathLike, array: np.ndarray) -> None:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    write_bytes_atomic(path, buf.getvalue())


def write_npz_atomic(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_bytes_atomic(path, buf.getvalue())

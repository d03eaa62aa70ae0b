"""State files that cannot run code: nested state as JSON plus numpy arrays, no pickle.

    write_state(path, {"t": 10, "rng": gen.bit_generator.state, "w": np.zeros((2, 3))})
    state = read_state(path)      # the same tree back, arrays bit for bit

A state tree is made of dicts with str keys, lists, tuples, str, bool, int (any size:
PCG64's 128-bit words), float (NaN and infinities included), None and numpy arrays or
scalars of a numeric or bool dtype. It is written as one `.npz` (a zip archive): the
member `__tree__.json` holds the tree with every array replaced by a reference, the
other members are the arrays, each written by `np.lib.format.write_array(...,
allow_pickle=False)`. Reading never unpickles: the archive's members are read whole
(which checks each member's CRC-32, so a truncated or bit-flipped file is noticed),
arrays are parsed with `allow_pickle=False` (an object array is refused), the tree with
`json.loads`. Anything else is a `StateFileError`.

Layer: base.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_bytes_atomic

_TREE = "__tree__.json"
_ARRAY, _SCALAR, _TUPLE = "__array__", "__scalar__", "__tuple__"
_MARKERS = (_ARRAY, _SCALAR, _TUPLE)


class StateFileError(ValueError):
    """A state file that is missing, truncated, corrupt, or not a state file."""


def _check_dtype(a: np.ndarray) -> None:
    if a.dtype.kind not in "biufc" or a.dtype.hasobject:
        raise TypeError(f"array of dtype {a.dtype} cannot go into a state file")


def encode(tree) -> tuple[object, dict[str, np.ndarray]]:
    """(JSON-able tree with array references, {name: array})."""
    arrays: dict[str, np.ndarray] = {}

    def enc(x):
        if isinstance(x, np.ndarray | np.generic):
            a = np.asarray(x)
            _check_dtype(a)
            name = f"a{len(arrays)}"
            arrays[name] = a
            return {_SCALAR if isinstance(x, np.generic) else _ARRAY: name}
        if x is None or isinstance(x, bool | int | float | str):
            return x
        if isinstance(x, dict):
            out = {}
            for k, v in x.items():
                if not isinstance(k, str):
                    raise TypeError(f"state dict key {k!r} is not a str")
                if k in _MARKERS:
                    raise TypeError(f"state dict key {k!r} is reserved")
                out[k] = enc(v)
            return out
        if isinstance(x, tuple):
            return {_TUPLE: [enc(v) for v in x]}
        if isinstance(x, list):
            return [enc(v) for v in x]
        raise TypeError(f"{type(x).__name__} cannot go into a state file")

    return enc(tree), arrays


def decode(tree, arrays: dict[str, np.ndarray]):
    """The inverse of `encode`."""

    def dec(x):
        if isinstance(x, dict):
            if len(x) == 1 and next(iter(x)) in _MARKERS:
                ((kind, value),) = x.items()
                if kind == _TUPLE:
                    return tuple(dec(v) for v in value)
                if not isinstance(value, str) or value not in arrays:
                    raise StateFileError(f"reference to a missing array {value!r}")
                a = arrays[value]
                return a[()] if kind == _SCALAR else a
            return {k: dec(v) for k, v in x.items()}
        if isinstance(x, list):
            return [dec(v) for v in x]
        return x

    return dec(tree)


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return buf.getvalue()


def state_bytes(tree) -> bytes:
    """The bytes of the state file of `tree`."""
    encoded, arrays = encode(tree)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        zf.writestr(_TREE, json.dumps(encoded, allow_nan=True))
        for name, a in arrays.items():
            zf.writestr(f"{name}.npy", _npy_bytes(a))
    return buf.getvalue()


def write_state(path: str | Path, tree, fsync: bool = False) -> None:
    """Atomically writes `tree` to `path` (see the module docstring)."""
    write_bytes_atomic(path, state_bytes(tree), fsync=fsync)


def parse_npy(data: bytes, what: str) -> np.ndarray:
    """An array from .npy bytes, never unpickling (an object array is an error)."""
    try:
        a = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise StateFileError(f"{what}: not a plain numpy array ({err})") from None
    if a.dtype.hasobject or a.dtype.kind not in "biufc":
        raise StateFileError(f"{what}: array of dtype {a.dtype} refused")
    return a


def read_state(path: str | Path):
    """The tree written by `write_state`; `StateFileError` for anything else."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            if _TREE not in names:
                raise StateFileError(f"{path} is not an rlsnac state file (no {_TREE})")
            members = {n: zf.read(n) for n in names}  # read whole: checks each CRC-32
    except StateFileError:
        raise
    except (OSError, zipfile.BadZipFile, zlib.error, EOFError, ValueError) as err:
        raise StateFileError(f"{path} cannot be read ({type(err).__name__}: {err})") from None
    arrays = {}
    for name, data in members.items():
        if name == _TREE:
            continue
        if not name.endswith(".npy"):
            raise StateFileError(f"{path}: unexpected member {name!r}")
        arrays[name[: -len(".npy")]] = parse_npy(data, f"{path}:{name}")
    try:
        tree = json.loads(members[_TREE].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise StateFileError(f"{path}: its {_TREE} is not JSON ({err})") from None
    return decode(tree, arrays)

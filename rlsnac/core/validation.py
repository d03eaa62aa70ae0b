"""Checks for config fields: each raises `UsageError` (a ValueError) naming the field,
the value and what is allowed, in one line. Base layer: imports only `rlsnac.core.errors`."""

from __future__ import annotations

import math

from rlsnac.core.errors import UsageError


def finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UsageError(f"{name}={value!r} is not a number")
    if not math.isfinite(value):
        raise UsageError(f"{name}={value!r} is not finite; expected a finite number")
    return float(value)


def in_range(name: str, value: float, lo: float, hi: float, lo_open: bool, hi_open: bool):
    value = finite(name, value)
    ok_lo = value > lo if lo_open else value >= lo
    ok_hi = value < hi if hi_open else value <= hi
    if not (ok_lo and ok_hi):
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise UsageError(f"{name}={value!r} is outside {interval}")


def positive(name: str, value: float) -> None:
    in_range(name, value, 0.0, math.inf, True, True)


def positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UsageError(f"{name}={value!r} is not a positive integer")


def nonneg_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise UsageError(f"{name}={value!r} is not a non-negative integer")

"""The committed timings: `renders/timings.json`, the only source of the docs' timing claims.

Each entry is one measurement, written by the command that measured it, with the machine
and the date:

    {"value": 0.43, "unit": "s", "what": "...", "command": "...",
     "machine": "Intel Xeon ..., 2 cores, Python 3.11.7", "date": "2026-12-17"}

`value` may be null: a placeholder for a measurement not yet taken; the docs render it as
"not yet measured". Writers: `scripts/benchmark.py --write-timings`, `scripts/compare.py
--write-timings`. Readers: `scripts/docs.py` (the docs' numbers) and `scripts/compare.py`
(its expected duration).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform

from tools import ROOT

__all__ = ["TIMINGS_FILE", "machine_line", "read_timings", "record_timings"]

#: The committed timings, in the checkout's renders/ folder.
TIMINGS_FILE = ROOT / "renders" / "timings.json"


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), or what `platform` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_line() -> str:
    """This machine in one line: CPU model, cores, Python."""
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def read_timings(path: str | os.PathLike = TIMINGS_FILE) -> dict[str, dict]:
    """The entries (key -> entry); {} if the file is missing."""
    try:
        with open(path) as f:
            return json.load(f).get("entries", {})
    except FileNotFoundError:
        return {}


def record_timings(
    entries: dict[str, dict],
    path: str | os.PathLike = TIMINGS_FILE,
    machine: str | None = None,
    date: str | None = None,
) -> None:
    """Adds or replaces `entries` (key -> {"value", "unit", "what", "command", ...}) in
    `path`, each stamped with `machine` (this one) and `date` (today, UTC); atomically."""
    from rlsnac.core.atomic_files import write_json_atomic

    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        data = {"about": "Timings the docs quote, each written by the command that measured "
                "it (tools/timings.py); value null = not yet measured.",
                "entries": {}}  # fmt: skip
    machine = machine or machine_line()
    date = date or _dt.datetime.now(_dt.UTC).date().isoformat()
    for key, e in entries.items():
        data["entries"][key] = {**e, "machine": machine, "date": date}
    data["entries"] = dict(sorted(data["entries"].items()))
    write_json_atomic(path, data)

"""The speed table of `tools.benchmark.table.run` printed, and its rows as entries of
the committed timings file (renders/timings.json), which the docs quote."""

from __future__ import annotations


def _slug(name: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in name.lower()).split())


def timing_entries(result: dict, command: str) -> tuple[dict[str, dict], str]:
    """({"benchmark.<row slug>": entry}, machine line) of a `run()` result, for
    `tools.timings.record_timings` (the docs quote them from there)."""
    m = result["machine"]
    machine = (
        f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, "
        f"numba {m.get('numba', '?')}, load average {m.get('load', '?')} at start"
    )
    entries = {}
    for r in result["rows"]:
        note = " ".join(x for x in (r["target"], r["note"]) if x)
        entries[f"benchmark.{_slug(r['name'])}"] = {
            "value": r["median"], "min": r["min"], "max": r["max"], "n": r.get("n"),
            "unit": r["unit"], "what": r["name"] + (f" ({note})" if note else ""),
            "command": command,
        }  # fmt: skip
    return entries, machine


def format_table(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, "
        f"numba {m.get('numba', '?')}",
        f"{'measurement':38s} {'median':>12s} {'min':>10s} {'max':>10s}  {'unit':14s} "
        "target / note",
    ]
    for r in result["rows"]:

        def fmt(v):
            return "" if v is None else f"{v:.4g}"

        note = " ".join(x for x in (r["target"], r["note"]) if x)
        lines.append(
            f"{r['name']:38s} {fmt(r['median']):>12s} {fmt(r['min']):>10s} {fmt(r['max']):>10s}"
            f"  {r['unit']:14s} {note}"
        )
    return "\n".join(lines)

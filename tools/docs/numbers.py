"""Every results table and headline number of README.md and docs/*.md, from the data.

    python scripts/docs.py            # rewrites the generated parts of the pages
    python scripts/docs.py --check    # exit 1, naming each stale part

The data are the committed files only (never a local `.meta.json` sidecar):
`renders/compare_<sim>.json` (+ `.npz`), `renders/fig1_*.json`,
`renders/ablation_nac-robust.json`, `renders/sweep_*.csv`, `rlsnac/data/limits.json` and
`renders/timings.json`. A page marks what is generated:

* a block, on lines of their own:

      <!-- generated: NAME ARG... -->
      ...
      <!-- /generated -->

  NAME is one of `BLOCKS` (a table, or `data-line`: the date and commit of the page's data);
* a number inside a sentence: `<!-- n: PATH#FORMAT -->1.911<!-- /n -->` (`#`, not `|`,
  so that a marker may sit in a table cell). PATH walks the
  data with `/` (`limits/mujoco/limit`, `compare/kinematic/learners/ppo/at/100000`,
  `timings/commands.test_suite`) or names a computed value (`calc/...`, `CALCS`); FORMAT
  is one of `FORMATS` (`f3`: 3 decimals, `pm3`: mean ± std, `pct:kinematic`: % of that
  limit, `k`: thousands, `t`: a timing or "not yet measured", ...).

Part of the workshop (tools/). It reads the data files, and imports the package's
`comparison` and `ablation` for their table formats, so a committed table and its page
cannot disagree.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tools import ROOT
from tools.docs import stats
from tools.docs.blocks import BLOCKS, NOT_MEASURED, curves, timing

__all__ = ["BLOCKS", "CALCS", "FORMATS", "Stale", "check_pages", "load_data", "render_page"]
__all__ += ["doc_pages", "write_pages", "ROOT"]

BLOCK_RE = re.compile(r"(<!-- generated: (.+?) -->\n)(.*?)(<!-- /generated -->)", re.S)
INLINE_RE = re.compile(r"(<!-- n: (.+?) -->)(.*?)(<!-- /n -->)")


def doc_pages(root: Path = ROOT) -> list[Path]:
    """README.md and docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def _json(path: Path):
    return json.loads(path.read_text())


def load_data(root: Path = ROOT) -> dict:
    """The committed data, as one tree (the inline markers' paths walk it)."""
    r = root / "renders"
    data = {
        "root": root,
        "limits": _json(root / "rlsnac" / "data" / "limits.json"),
        "timings": _json(r / "timings.json")["entries"] if (r / "timings.json").is_file() else {},
        "compare": {p.stem.removeprefix("compare_"): _json(p)
                    for p in sorted(r.glob("compare_*.json")) if not p.name.endswith(".meta.json")},
        "fig1": {p.stem.removeprefix("fig1_"): _json(p)
                 for p in sorted(r.glob("fig1_*.json")) if not p.name.endswith(".meta.json")},
        "ablation": _json(r / "ablation_nac-robust.json"),
        "sweep": {},
    }  # fmt: skip
    for p in sorted(r.glob("sweep_*.csv")):
        with open(p, newline="") as f:
            data["sweep"][p.stem.removeprefix("sweep_")] = list(csv.DictReader(f))
    data["config"], data["robot"] = _config_defaults(), _robot_constants()
    data["presets"] = _presets()
    # The comparatives' interval (tools.docs.stats): its level, in percent.
    data["comparatives"] = {"level_pct": 100 * stats.LEVEL, "reps": stats.REPS}
    return data


def _presets() -> dict:
    """train.py's presets: name -> the flag values it sets (`rlsnac.cli.train.PRESETS`)."""
    from rlsnac.cli.train import PRESETS

    return {name: flags for name, (flags, _) in PRESETS.items()}


def _config_defaults() -> dict:
    """{algo: {field: default}} of every learner's config (`LEARNERS`), and "train":
    `TrainConfig`'s plain fields: the one home of the defaults the pages quote."""
    import dataclasses

    from rlsnac.learners.registry import LEARNERS
    from rlsnac.training.run_config import TrainConfig

    def plain(cls) -> dict:
        return {f.name: f.default for f in dataclasses.fields(cls)
                if f.default is not dataclasses.MISSING}  # fmt: skip

    return {"train": plain(TrainConfig)} | {k: plain(e.config) for k, e in LEARNERS.items()}


def _robot_constants() -> dict:
    """The robot's numbers (`rlsnac.core.robot`, upper-case names), arrays as lists."""
    from rlsnac.core import robot

    out = {}
    for name, v in vars(robot).items():
        if name.isupper() and isinstance(v, int | float | tuple | np.ndarray):
            out[name] = list(np.asarray(v).tolist()) if not isinstance(v, int | float) else v
    return out


# --- values -----------------------------------------------------------------------------


def _walk(data: dict, path: str):
    node = data
    for part in path.split("/"):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit():
            node = node[int(part)]
        else:
            raise KeyError(f"no {part!r} in {path}")
    return node


def _dec(n: int) -> Callable[[object, dict], str]:
    return lambda x, _d: f"{_mean(x):.{n}f}"


def _pm(n: int) -> Callable[[object, dict], str]:
    def fmt(x, _d):
        mean = x["mean"] if "mean" in x else x["noisy"]
        std = x.get("std", x.get("noisy_se"))
        return f"{mean:.{n}f}" if std is None else f"{mean:.{n}f} ± {std:.{n}f}"

    return fmt


def _mean(x) -> float:
    return float(x["mean"] if isinstance(x, dict) else x)


def _timing_when(x, _d) -> str:
    if x.get("value") is None:
        return NOT_MEASURED
    return f"{x['date']}, {x['machine']}"


#: FORMAT -> (value, data) -> text.
FORMATS: dict[str, Callable[[object, dict], str]] = {
    **{f"f{n}": _dec(n) for n in range(6)},
    **{f"pm{n}": _pm(n) for n in range(2, 5)},
    "mean3": lambda x, _d: f"{_mean(x):.3f}",
    "mean4": lambda x, _d: f"{_mean(x):.4f}",
    "k": lambda x, _d: f"{float(x) / 1000:.1f}k",
    "int": lambda x, _d: f"{float(x):,.0f}",
    "str": lambda x, _d: str(x),
    "g": lambda x, _d: f"{float(x):g}",
    "t": timing,
    "tu": lambda x, d: timing(x, d) + ("" if x.get("value") is None else f" {x['unit']}"),
    "list2": lambda x, _d: ", ".join("stopped" if v is None else f"{v:.2f}" for v in x),
    "when": _timing_when,
}


def _fmt_pct(x, d: dict, sim: str) -> str:
    return f"{100 * _mean(x) / d['limits'][sim]['limit']:.0f}"


def _span(vals: list[float], digits: int) -> str:
    lo, hi = min(vals), max(vals)
    return f"{lo:.{digits}f}–{hi:.{digits}f}"


def _calc_cost_range(d: dict, sim: str, keys: str, digits: str = "2") -> str:
    """min–max of the comparison's s per 100k of `keys` (comma-separated)."""
    vals = [d["timings"][f"compare.{sim}.{k}"]["value"] for k in keys.split(",")]
    return _span(vals, int(digits))


def _calc_cost_ratio(d: dict, sim: str, num: str, keys: str) -> str:
    """min–max of (s per 100k of `num`) / (s per 100k of each of `keys`)."""
    t = d["timings"]
    top = t[f"compare.{sim}.{num}"]["value"]
    return _span([top / t[f"compare.{sim}.{k}"]["value"] for k in keys.split(",")], 1)


def _calc_peak_mean(d: dict, sim: str, key: str) -> str:
    """The maximum over the curve of the mean over trials."""
    return f"{np.nanmax(np.nanmean(curves(d, sim)[key], axis=0)):.3f}"


def _calc_peak_window(d: dict, sim: str, key: str) -> str:
    """The fastest single trial's 1,000-step window."""
    return f"{np.nanmax(curves(d, sim)[key]):.3f}"


def _calc_min_after(d: dict, sim: str, keys: str, step: str) -> str:
    """The slowest window of any trial of `keys` after `step` steps."""
    every = d["compare"][sim]["curve_every"]
    c = curves(d, sim)
    return f"{min(np.nanmin(c[k][:, int(step) // every :]) for k in keys.split(',')):.3f}"


def _calc_replay_span(d: dict, sim: str, key: str) -> str:
    """The limit's margin over a replay: limit − replay, 4 decimals."""
    lim = d["limits"][sim]
    return f"{lim['limit'] - lim['replays'][key]['noisy']:.4f}"


def _calc_rel_gap(d: dict, sim: str, a: str, b: str, step: str) -> str:
    """How far `a` is ahead of `b` at `step` in the committed comparison, in % of b."""
    at = {k: d["compare"][sim]["learners"][k]["at"][step]["mean"] for k in (a, b)}
    return f"{100 * (at[a] - at[b]) / at[b]:.1f}"


def _calc_count_below(d: dict, fig1: str, algo: str, threshold: str) -> str:
    """How many of a Fig. 1 learner's trials end below `threshold` cm/step."""
    v = d["fig1"][fig1]["final_velocity"][algo]["per_trial"]
    return str(sum(1 for x in v if x is None or x < float(threshold)))


def _calc_min_trial(d: dict, fig1: str, algo: str) -> str:
    """A Fig. 1 learner's slowest trial, 2 decimals."""
    return f"{min(d['fig1'][fig1]['final_velocity'][algo]['per_trial']):.2f}"


def _calc_curve_at(d: dict, sim: str, key: str, step: str) -> str:
    """mean ± std over trials of a comparison curve at `step` (any multiple of its
    curve_every, e.g. 50,000, which the table does not show)."""
    every = d["compare"][sim]["curve_every"]
    v = curves(d, sim)[key][:, int(step) // every - 1]
    v = v[np.isfinite(v)]
    return f"{v.mean():.3f} ± {v.std(ddof=1):.3f}"


def _calc_count_fall(d: dict, sim: str, key: str, below: str, after: str) -> str:
    """How many trials' curves fall below `below` after `after` steps."""
    every = d["compare"][sim]["curve_every"]
    c = curves(d, sim)[key][:, int(after) // every :]
    return str(int(np.sum(np.nanmin(c, axis=1) < float(below))))


def _calc_sweep_best(d: dict, name: str) -> str:
    """The best cell of a sweep CSV: mean ± std, and its settings."""
    rows = d["sweep"][name]
    best = max(rows, key=lambda r: float(r["final_velocity_mean"]))
    return f"{float(best['final_velocity_mean']):.3f} ± {float(best['final_velocity_std']):.3f}"


def _calc_sweep_share(d: dict, name: str, frac: str) -> str:
    """How many cells of a sweep reach `frac` of the kinematic limit: "k/n"."""
    lim = d["limits"]["kinematic"]["limit"]
    rows = d["sweep"][name]
    hit = sum(1 for r in rows if float(r["final_velocity_mean"]) >= float(frac) * lim)
    return f"{hit}/{len(rows)}"


def _calc_const(_d: dict, module: str, name: str, scale: str = "1") -> str:
    """A constant of the package, or a config dataclass's field default
    (`calc/const/rlsnac.learners.nac/NACConfig.lam`), times `scale`: a default typed on a
    page would drift from the code. Integers print with thousands separators."""
    import dataclasses
    import importlib

    obj = importlib.import_module(module)
    *owners, attr = name.split(".")
    for owner in owners:
        obj = getattr(obj, owner)
    if dataclasses.is_dataclass(obj):
        x = {f.name: f.default for f in dataclasses.fields(obj)}[attr]
        if x is dataclasses.MISSING:
            raise ValueError(f"{name} has no plain default")
    else:
        x = getattr(obj, attr)
    x = x * float(scale) if scale != "1" else x
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    if isinstance(x, int) or float(x).is_integer() and abs(x) < 1e15:
        return f"{int(x):,}"
    return f"{x:g}"


#: calc/NAME/ARG/... -> NAME(data, *ARGS) -> text.
CALCS: dict[str, Callable[..., str]] = {
    "cost_range": _calc_cost_range,
    "cost_ratio": _calc_cost_ratio,
    "peak_mean": _calc_peak_mean,
    "peak_window": _calc_peak_window,
    "min_after": _calc_min_after,
    "replay_margin": _calc_replay_span,
    "rel_gap": _calc_rel_gap,
    "count_below": _calc_count_below,
    "min_trial": _calc_min_trial,
    "curve_at": _calc_curve_at,
    "count_fall": _calc_count_fall,
    "sweep_best": _calc_sweep_best,
    "sweep_share": _calc_sweep_share,
    "const": _calc_const,
}


def value(spec: str, d: dict) -> str:
    """The text of an inline marker `PATH#FORMAT`."""
    path, _, fmt = spec.partition("#")
    if path.startswith("calc/"):
        name, *args = path.removeprefix("calc/").split("/")
        if name not in CALCS:
            raise KeyError(f"unknown calc {name!r} (known: {', '.join(CALCS)})")
        return CALCS[name](d, *args)
    x = _walk(d, path)
    if fmt.startswith("pct:"):
        return _fmt_pct(x, d, fmt.removeprefix("pct:"))
    if fmt not in FORMATS:
        raise KeyError(f"unknown format {fmt!r} in {spec!r} (known: {', '.join(FORMATS)})")
    return FORMATS[fmt](x, d)


# --- pages ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Stale:
    page: str
    marker: str


def render_page(text: str, d: dict) -> tuple[str, list[str]]:
    """(the page with every marker regenerated, the markers whose text changed)."""
    changed: list[str] = []

    def block(m: re.Match) -> str:
        name, *args = m.group(2).split()
        if name not in BLOCKS:
            raise KeyError(f"unknown block {name!r} (known: {', '.join(BLOCKS)})")
        new = BLOCKS[name](d, *args)
        if new != m.group(3):
            changed.append(f"generated: {m.group(2)}")
        return m.group(1) + new + m.group(4)

    def inline(m: re.Match) -> str:
        try:
            new = value(m.group(2), d)
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise KeyError(f"<!-- n: {m.group(2)} -->: {err}") from err
        if new != m.group(3):
            changed.append(f"n: {m.group(2)}")
        return m.group(1) + new + m.group(4)

    text = BLOCK_RE.sub(block, text)
    return INLINE_RE.sub(inline, text), changed


def check_pages(root: Path = ROOT) -> list[Stale]:
    """Every marker whose text differs from what the data give."""
    d = load_data(root)
    stale = []
    for page in doc_pages(root):
        _, changed = render_page(page.read_text(), d)
        stale += [Stale(str(page.relative_to(root)), c) for c in changed]
    return stale


def write_pages(root: Path = ROOT) -> list[Stale]:
    """Regenerates every page; returns what changed."""
    d = load_data(root)
    stale = []
    for page in doc_pages(root):
        text, changed = render_page(page.read_text(), d)
        if changed:
            page.write_text(text)
        stale += [Stale(str(page.relative_to(root)), c) for c in changed]
    return stale

"""Every registered learner side by side (and RLS-NAC at λ = 0.9), on one simulator.

    python scripts/compare.py --sim kinematic        # runs/compare/compare_kinematic.*
    python scripts/compare.py --sim kinematic --out renders   # the committed files
    python scripts/compare.py --from-data renders/compare_kinematic.npz   # redraw, no training
    python scripts/compare.py --fig1 renders/compare_kinematic.npz renders/compare_mujoco.npz
                                           # OUT/fig1_learners.png (nac, robust, sga, ppo)

Every learner trains `trials` trials of `steps` steps from the same root seed (trial k
of every learner meets the same motor-noise stream), with its package defaults (SB3's
from the sweep in docs/comparison.md). The velocity of a trial at step t is its trailing
mean online reward over the 1,000 steps before t (cm/step). The table per learner:

* velocity at 5k / 20k / 100k steps (mean ± std over trials) and its share of the limit;
* steps to first reach 90 % of the limit (median over the trials that reach it, and how
  many do), from the same trailing mean at full resolution;
* wall time per 100k trial-steps (this machine, `workers` processes; the run's wall time
  over its trial-steps), and the trials that failed (a physics or learner event).

Data: `.npz` holds each learner's trailing-mean curves every `CURVE_EVERY` steps
(trials, steps / CURVE_EVERY), not the raw rewards (10 trials x 100k steps x 9 rows
would be 72 MB); `.json` the resolved configs, the table and the wall times. Learners
are trained one after the other and the files are rewritten after each, so a long run
keeps what it finished; `learners=` and `merge=True` add learners to existing files.

Layer: experiments.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rlsnac.core.atomic_files import write_bytes_atomic, write_npz_atomic
from rlsnac.core.errors import UsageError
from rlsnac.core.limits_file import known_limit
from rlsnac.core.result_files import read_results, write_results
from rlsnac.experiments.plots import plot_panels, plot_smoothed, trailing_mean
from rlsnac.learners.registry import LEARNERS, learner_config, learner_entry
from rlsnac.sims.registry import engine_field
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.run_dir import resolved_config, start_run, write_run
from rlsnac.training.trainer import train

#: Rows beside the registered learners' defaults: key -> (algo, config overrides, label).
VARIANTS: dict[str, tuple[str, dict, str]] = {
    "nac-lam0.9": ("nac", {"lam": 0.9}, "RLS-NAC, λ = 0.9")
}


def learner_set() -> dict[str, tuple[str, dict, str]]:
    """key -> (algo, overrides, label): every learner of `LEARNERS` with its defaults under
    its own name, each variant after the learner it varies."""
    rows: dict[str, tuple[str, dict, str]] = {}
    for algo, entry in LEARNERS.items():
        rows[algo] = (algo, {}, entry.label)
        rows.update({k: v for k, v in VARIANTS.items() if v[0] == algo})
    return rows


LEARNER_SET = learner_set()
WINDOW = 1000
CURVE_EVERY = 100
CHECKPOINTS = (5_000, 20_000, 100_000)
TARGET = 0.9


def _config(key: str, sim: str, trials: int, steps: int, seed: int) -> TrainConfig:
    algo, overrides, _ = LEARNER_SET[key]
    return TrainConfig(
        sim=sim, algo=algo, trials=trials, steps=steps, seed=seed,
        learner=learner_config(algo, **overrides),
    )  # fmt: skip


def row_stats(rewards: np.ndarray, limit: float | None, wall: float, failed: int) -> dict:
    """The table's numbers for one learner from its rewards (trials, steps)."""
    sm = trailing_mean(rewards, WINDOW)
    steps = rewards.shape[1]
    at = {}
    for c in CHECKPOINTS:
        if c <= steps:
            v = sm[:, c - 1]
            ok = v[np.isfinite(v)]
            at[str(c)] = {
                "mean": float(ok.mean()) if ok.size else None,
                "std": float(ok.std(ddof=1)) if ok.size > 1 else None,
                "per_trial": [float(x) if np.isfinite(x) else None for x in v],
            }
    reach = None
    if limit is not None:
        # Only once a full window exists: the first entries average fewer steps.
        hit = np.where(np.isfinite(sm) & (sm >= TARGET * limit), 1, 0)
        hit[:, : WINDOW - 1] = 0
        first = [int(np.argmax(h)) + 1 if h.any() else None for h in hit]
        got = [f for f in first if f is not None]
        reach = {"per_trial": first, "median": float(np.median(got)) if got else None,
                 "reached": len(got)}  # fmt: skip
    final = sm[:, -1]
    return {
        "at": at,
        "steps_to_90pct": reach,
        "final_per_trial": [float(x) if np.isfinite(x) else None for x in final],
        "wall_s": wall,
        "wall_s_per_100k": wall * 100_000 / (rewards.shape[0] * steps),
        "failed": failed,
        "trials": rewards.shape[0],
    }


#: The learning cost is counted over the first this many steps.
REGRET_STEPS = 20_000


def regret_curves(curves: np.ndarray, limit: float, every: int, window: int) -> np.ndarray:
    """Cumulative regret Σ_{t < T} (limit − r_t) in metres at T = window, 2 window, ...,
    per trial (trials, T_max / window), from the trailing-mean curves (trials, steps /
    every) of a comparison: the curve at step T = k window is the mean reward of the
    window [T − window, T), so consecutive windows add up to the rewards' sum exactly."""
    if window % every:
        raise ValueError(f"window {window} is not a multiple of the curves' spacing {every}")
    idx = np.arange(window // every - 1, curves.shape[1], window // every)
    lost_cm = limit * window - window * curves[:, idx]
    return np.cumsum(lost_cm, axis=1) / 100.0


def regret_stats(curves: np.ndarray, limit: float | None, every: int, window: int) -> dict | None:
    """{"mean", "std", "per_trial"} of the regret over the first REGRET_STEPS steps (m);
    None without a limit or a run that short. A trial that stopped counts from then on
    as moving at 0 (NaN rewards lose the whole velocity)."""
    if limit is None or curves.shape[1] * every < REGRET_STEPS:
        return None
    k = REGRET_STEPS // window
    per = regret_curves(np.nan_to_num(curves, nan=0.0), limit, every, window)[:, k - 1]
    return {"mean": float(per.mean()), "std": float(per.std(ddof=1)) if per.size > 1 else None,
            "per_trial": [float(x) for x in per]}  # fmt: skip


def _run_learner(
    cfg: TrainConfig, run: Path | None, progress: bool, workers: int | None
) -> tuple[np.ndarray, float, int, int, str]:
    """(rewards, wall seconds, failed trials, worker processes, "trained" | "resumed" |
    "reused") of one learner.

    With a run directory the learner's run is a normal `scripts/train.py` run directory
    (config.json, rewards.npy, policy.npz, summary.json; `scripts/render.py --policy`
    films it, `scripts/limit.py --replay` measures it): a finished one with the same
    resolved config is reused, an unfinished one is resumed from its checkpoints (SB3's
    too: its trials checkpoint themselves); "the same" compares the experiment's config,
    not the library versions or git commit beside it. So a killed
    comparison loses at most what ran since a learner's last checkpoint. A resumed
    learner's wall time covers only what it ran after the resume.
    """
    wanted = resolved_config(cfg)["config"]  # not the versions or the git commit
    path = None if run is None else run / "config.json"
    same = (
        path is not None and path.is_file() and json.loads(path.read_text()).get("config") == wanted
    )
    if same and (run / "summary.json").is_file():
        summary = json.loads((run / "summary.json").read_text())
        rewards = np.load(run / "rewards.npy", allow_pickle=False)
        failed = len({e["trial"] for e in summary["events"]})
        return rewards, float(summary["wall_time_s"]), failed, int(summary["workers"]), "reused"
    resume = False
    if run is not None:
        if not same and run.exists() and any(run.iterdir()):
            raise UsageError(
                f"{run} holds another run (its config.json differs from this comparison's "
                "learner); move it away or choose another runs folder"
            )
        resume = same and (run / "checkpoints").is_dir()
        start_run(cfg, run)
    seconds = 0.0 if run is None else 30.0
    res = train(cfg, progress=progress, workers=workers, run_dir=run, resume=resume,
                checkpoint_seconds=seconds)  # fmt: skip
    wall = res.wall_time_s
    if run is not None:
        write_run(res, run)
    failed = len({e["trial"] for e in res.events})
    return res.rewards, wall, failed, res.workers, "resumed" if resume else "trained"


#: Seconds per 100k trial-steps of each learner, by sim: the repository's measured ones,
#: copied into the package (`scripts/compare.py --write-timings` rewrites it), so that an
#: installed package estimates a comparison's duration without the checkout.
COMPARE_SECONDS = Path(__file__).resolve().parent.parent / "data" / "compare_seconds.json"


def expected_seconds(
    sim: str, keys: list[str], trials: dict[str, int], steps: int, seconds: dict | None = None
) -> dict[str, float | None]:
    """key -> the expected wall time of its run (None if never measured): its seconds per
    100k trial-steps (`seconds`, default `COMPARE_SECONDS`'s for `sim`) × its trial-steps.
    A rough guide: the seconds were taken on a shared 2-core machine."""
    if seconds is None:
        try:
            seconds = json.loads(COMPARE_SECONDS.read_text()).get(sim, {})
        except (OSError, ValueError):
            seconds = {}
    out: dict[str, float | None] = {}
    for k in keys:
        v = seconds.get(k)
        out[k] = None if v is None else float(v) * trials[k] * steps / 100_000
    return out


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def compare(
    sim: str,
    out_dir: str | Path,
    *,
    trials: int = 10,
    sb3_trials: int | None = None,
    steps: int = 100_000,
    seed: int = 0,
    workers: int | None = None,
    learners: list[str] | None = None,
    merge: bool = False,
    runs_dir: str | Path | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Trains the learners, writes compare_<sim>.{npz,json,md,png}; returns the metadata.

    `runs_dir`: each learner's run directory goes to `<runs_dir>/<key>/` (see
    `_run_learner`: reused when finished, resumed when not); None = in memory only.
    """
    keys = list(LEARNER_SET) if learners is None else list(learners)
    unknown = [k for k in keys if k not in LEARNER_SET]
    if unknown:
        raise UsageError(f"learner(s) {', '.join(unknown)} not one of {', '.join(LEARNER_SET)}")
    stem = Path(out_dir) / f"compare_{sim}"
    curves: dict[str, np.ndarray] = {}
    meta = {"sim": sim, **engine_field(sim), "steps": steps, "seed": seed, "window": WINDOW,
            "curve_every": CURVE_EVERY, "limit": known_limit(sim), "learners": {}}  # fmt: skip
    if merge and Path(f"{stem}.json").is_file():
        old = read_results(Path(f"{stem}.json"))
        if old["steps"] != steps or old["seed"] != seed:
            raise UsageError(f"{stem}.json has steps={old['steps']}, seed={old['seed']}; "
                             f"cannot merge steps={steps}, seed={seed}")  # fmt: skip
        if old.get("engine_versions") != meta.get("engine_versions"):
            raise UsageError(f"{stem}.json was made with {old.get('engine_versions')}, this "
                             f"run with {meta.get('engine_versions')}: --merge cannot mix "
                             "them; rerun every learner without --merge")  # fmt: skip
        meta["learners"] = {k: v for k, v in old["learners"].items() if k not in keys}
        with np.load(f"{stem}.npz") as f:
            curves = {k: f[k] for k in meta["learners"]}
    n_trials = {k: (sb3_trials or trials) if learner_entry(LEARNER_SET[k][0]).trial_trainer
                is not None else trials for k in keys}  # fmt: skip
    expected = expected_seconds(sim, keys, n_trials, steps)
    known = [v for v in expected.values() if v is not None]
    if log is not None and known:
        unknown = [k for k, v in expected.items() if v is None]
        log(
            f"compare: expected about {_duration(sum(known))} in all ({COMPARE_SECONDS.name}"
            + (f"; never measured: {', '.join(unknown)})" if unknown else ")")
        )
    started = time.perf_counter()
    for i, key in enumerate(keys):
        n = n_trials[key]
        cfg = _config(key, sim, n, steps, seed)
        if log is not None:
            left = [expected[k] for k in keys[i:] if expected[k] is not None]
            eta = (f"; {_duration(time.perf_counter() - started)} so far, about "
                   f"{_duration(sum(left))} left" if left else "")  # fmt: skip
            log(f"compare: {key}/{sim}, {n} trials x {steps} steps ({i + 1} of {len(keys)}"
                f"{eta})")  # fmt: skip
        run = None if runs_dir is None else Path(runs_dir) / key
        rewards, wall, failed, procs, used = _run_learner(cfg, run, progress, workers)
        if log is not None and run is not None:
            log(f"compare: {key}/{sim} {'reused' if used == 'reused' else 'written'}: {run}")
        stats = row_stats(rewards, meta["limit"], wall, failed)
        meta["learners"][key] = {"label": LEARNER_SET[key][2], "config": resolved_config(cfg),
                                 "workers": procs, "run": used, **stats}  # fmt: skip
        sm = trailing_mean(rewards, WINDOW)[:, CURVE_EVERY - 1 :: CURVE_EVERY]
        curves[key] = sm
        meta["learners"][key]["regret_20k"] = regret_stats(sm, meta["limit"], CURVE_EVERY, WINDOW)
        order = [k for k in LEARNER_SET if k in curves]
        meta["learners"] = {k: meta["learners"][k] for k in order}
        write_npz_atomic(Path(f"{stem}.npz"), **{k: curves[k] for k in order})
        write_results(Path(f"{stem}.json"), meta)
        draw(Path(f"{stem}.npz"))
    return meta


#: The learners of the Fig. 1-style figure: the paper's two, the robust NAC, and PPO.
FIG1_KEYS = ("nac", "nac-robust", "sga", "ppo")


def _load(data_path: str | Path, keys=None) -> tuple[dict, dict[str, np.ndarray]]:
    """(metadata, {legend label: curves}) of a saved comparison, for `keys` (None: all)."""
    data_path = Path(data_path)
    meta_path = data_path.with_suffix(".json")
    if not data_path.is_file() or not meta_path.is_file():
        raise UsageError(f"{data_path} or {meta_path} is missing; run scripts/compare.py first")
    meta = read_results(meta_path)
    keys = list(meta["learners"]) if keys is None else keys
    with np.load(data_path) as f:
        curves = {meta["learners"][k]["label"] + f" ({f[k].shape[0]} trials)": f[k]
                  for k in keys if k in f.files and k in meta["learners"]}  # fmt: skip
    return meta, curves


def draw_fig1_learners(data_paths: list[str | Path], out: str | Path, keys=FIG1_KEYS) -> Path:
    """The paper's Fig. 1 look (linear step axis, one panel per simulator) for `keys`, from
    saved comparisons (`compare_<sim>.npz` + `.json`); no training. Returns the PNG path."""
    panels = []
    for data_path in data_paths:
        meta, curves = _load(data_path, keys)
        if not curves:
            raise UsageError(f"{data_path} holds none of the learners {', '.join(keys)}")
        panels.append({"title": f"{meta['sim']} crawler", "curves": curves,
                       "every": int(meta["curve_every"]), "limit": meta.get("limit")})  # fmt: skip
    ylabel = f"velocity, cm/step (trailing mean over {WINDOW} steps)"
    title = "Fig. 1 style: RLS-NAC (paper and robust), SGA and PPO, seed 0"
    plot_panels(panels, out, ylabel=ylabel, suptitle=title)
    return Path(out)


def draw_regret(data_paths: list[str | Path], out: str | Path, upto: int = 100_000) -> Path:
    """Cumulative regret of every learner of saved comparisons, one panel per simulator,
    over the first `upto` steps; no training. Returns the PNG path."""
    panels = []
    for data_path in data_paths:
        meta, curves = _load(data_path)
        if meta.get("limit") is None:
            raise UsageError(f"{data_path} has no limit: regret is measured against it")
        every, window = int(meta["curve_every"]), int(meta["window"])
        n = upto // every
        regret = {label: regret_curves(np.nan_to_num(c[:, :n], nan=0.0), meta["limit"], every,
                                       window) for label, c in curves.items()}  # fmt: skip
        panels.append({"title": f"{meta['sim']} crawler (limit {meta['limit']:.3f})",
                       "curves": regret, "every": window, "limit": None})  # fmt: skip
    plot_panels(
        panels,
        out,
        ylabel="cumulative regret Σ (limit − r_t), m",
        suptitle="The cost of learning: distance lost against the limit, seed 0",
    )
    return Path(out)


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _cell(a: dict | None, limit: float | None) -> str:
    """'mean ± std (share of the limit)' of one checkpoint's statistics."""
    if a is None or a["mean"] is None:
        return "n/a"
    share = "" if not limit else f" ({100 * a['mean'] / limit:.0f} %)"
    std = "" if a["std"] is None else f" ± {a['std']:.3f}"
    return f"{a['mean']:.3f}{std}{share}"


def _final_stats(v: dict) -> dict:
    ok = [x for x in v["final_per_trial"] if x is not None]
    return {"mean": float(np.mean(ok)) if ok else None,
            "std": float(np.std(ok, ddof=1)) if len(ok) > 1 else None}  # fmt: skip


def table(meta: dict) -> str:
    """The Markdown table of a comparison's results (no wall times: those are volatile,
    in the `.meta.json` sidecar and in renders/timings.json).

    Columns: the checkpoints the run reached and, when the run does not end on one (a
    short try, e.g. 3,000 steps), its final velocity."""
    limit = meta.get("limit")
    trials = sorted({v["trials"] for v in meta["learners"].values()})
    tr = " or ".join(str(t) for t in trials)
    cols = [c for c in CHECKPOINTS if c <= meta["steps"]]
    final = meta["steps"] not in cols
    heads = [f"at {c // 1000}k" for c in cols] + ([f"final ({meta['steps']:,})"] if final else [])
    lines = [
        f"Comparison on the {meta['sim']} crawler: {tr} trials per learner (see the table) × "
        f"{meta['steps']:,} steps, seed {meta['seed']}. Velocity = trailing mean online "
        f"reward over {meta['window']:,} steps, cm/step, mean ± std over trials; limit "
        f"{_fmt(limit)} (docs/robot.md).",
        "",
        "| learner | trials | " + " | ".join(heads) + " | steps to 90 % of the limit | "
        f"regret, first {REGRET_STEPS // 1000}k steps (m) | failed |",
        "| --- | --- | " + " | ".join("---" for _ in heads) + " | --- | --- | --- |",
    ]  # fmt: skip
    for v in meta["learners"].values():
        cells = [_cell(v["at"].get(str(c)), limit) for c in cols]
        if final:
            cells.append(_cell(_final_stats(v), limit))
        r = v["steps_to_90pct"]
        if r is None:
            reach = "n/a"
        elif r["reached"] == 0:
            reach = "never"
        else:
            reach = f"{r['median']:,.0f} ({r['reached']}/{v['trials']})"
        g = v.get("regret_20k")
        regret = (
            "n/a"
            if g is None
            else f"{g['mean']:.1f}" + ("" if g["std"] is None else f" ± {g['std']:.1f}")
        )
        lines.append(f"| {v['label']} | {v['trials']} | " + " | ".join(cells)
                     + f" | {reach} | {regret} | {v['failed']} |")  # fmt: skip
    lines += ["", "Steps to 90 %: median over the trials that reach it (how many do). "
              f"Regret: the distance lost against the limit, Σ (limit − r_t) over the first "
              f"{REGRET_STEPS:,} steps, in metres, mean ± std over trials (a stopped trial "
              "counts as standing still). "
              "Wall times: renders/timings.json (docs/comparison.md)."]  # fmt: skip
    return "\n".join(lines) + "\n"


def draw(data_path: str | Path, out_dir: str | Path | None = None) -> tuple[Path, Path]:
    """Redraws the PNG and the Markdown table from the `.npz` and `.json` (no training),
    into `out_dir` (None: beside the data)."""
    data_path = Path(data_path)
    meta, curves = _load(data_path)
    every = int(meta["curve_every"])
    stem = data_path if out_dir is None else Path(out_dir) / data_path.name
    Path(stem).parent.mkdir(parents=True, exist_ok=True)
    png = stem.with_suffix(".png")
    title = f"{meta['sim']} crawler: all learners, mean ± std over trials"
    ylabel = f"velocity, cm/step (trailing mean over {meta['window']} steps)"
    plot_smoothed(curves, every, png, title=title, limit=meta.get("limit"), ylabel=ylabel)
    md = stem.with_suffix(".md")
    write_bytes_atomic(md, table(meta).encode())
    return png, md

"""Learned policies replayed: the limit must be at least what any learner achieves.

`scripts/limit.py --sim mujoco --replay RUN_DIR ...` plays every trial's final policy
of each `scripts/train.py` run directory (any learner: RLS-NAC's logistic theta,
Q-learning's greedy table, an SB3 zip; `rlsnac.experiments.videos.run_policy_actions`, as the
videos play them) in the simulator with motor noise, and measures its velocity:

1. screening: each trial's policy over `screen_seeds` fresh noise seeds x `steps`
   control steps after `warmup` steps (the gait settles from the home pose);
   With `greedy`, each policy plays its most likely action instead of a sample;
2. the fastest policy of all the runs is measured again over `final_seeds` seeds it has
   not seen (the maximum of noisy screening means is biased upwards; this one is not)
   and reported as mean +- s.e. over those seeds.

With `--update-limits` the re-measured best enters `rlsnac/data/limits.json` as the
replay "learned_<algo>", and becomes the sim's limit if it beats the value on file.
So the "best achievable" velocity is never below a policy a learner found: it is a
lower bound on the true best (docs/robot.md), raised by whatever is measured faster.

Each (run, trial, seed) measurement is an independent job; they run in a process pool.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rlsnac.core.errors import UsageError
from rlsnac.experiments.limit.common import child_seeds_of, int_seed, mean_se

__all__ = ["ReplaySettings", "policy_folder", "replay_record", "replay_runs", "store_replay"]
__all__ += ["remeasure_records"]


@dataclass(frozen=True)
class ReplaySettings:
    screen_seeds: int = 2
    """Noise seeds per trial's policy in the screening."""
    final_seeds: int = 8
    """Fresh noise seeds for the re-measure of the best policy."""
    steps: int = 2000
    """Measured control steps per seed."""
    warmup: int = 100
    """Control steps from the home pose before the measurement starts."""
    workers: int = 2
    """Processes."""
    greedy: bool = False
    """Play each policy's most likely action instead of sampling it (a learner's stochastic
    policy explores; its greedy version may be faster, and is a policy all the same)."""


def _measure(job: tuple[str, int, int, int, int, bool]) -> float:
    """Mean reward of trial `trial`'s policy of `run_dir` over `steps` steps after `warmup`."""
    run_dir, trial, seed, steps, warmup, greedy = job
    from rlsnac.experiments.videos import run_policy_actions
    from rlsnac.sims.registry import make_env

    # The policy first: an SB3 policy imports torch, which must come before the MuJoCo
    # env's GL libraries (docs/design.md, "torch and GL").
    root = np.random.SeedSequence(seed)
    pol_seed, env_seed = root.spawn(2)
    act, sim = run_policy_actions(Path(run_dir), trial, seed=int_seed(pol_seed), greedy=greedy)
    env = make_env(sim, seed=env_seed)
    ts = env.reset()
    total = 0.0
    for t in range(warmup + steps):
        ts = env.step(act(ts.observation["joint_angles"]))
        if t >= warmup:
            total += float(ts.reward)
    return total / steps


def _run_meta(run_dir: Path) -> tuple[str, str, int]:
    """(sim, algo, trials) of a scripts/train.py run directory; UsageError if it is not one."""
    cfg_path, pol = run_dir / "config.json", run_dir / "policy.npz"
    if not cfg_path.is_file() or not pol.is_file():
        raise UsageError(
            f"{run_dir} is not a finished scripts/train.py run (needs config.json and policy.npz)"
        )
    cfg = json.loads(cfg_path.read_text())["config"]
    return str(cfg["sim"]), str(cfg["algo"]), int(cfg["trials"])


def replay_runs(
    run_dirs: Sequence[str | Path],
    sim: str,
    settings: ReplaySettings = ReplaySettings(),
    seed: int = 0,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Screens every trial's policy of `run_dirs` on `sim`, re-measures the best; a JSON-ready
    {"runs": {run: {"algo", "per_trial"}}, "best": {...}, "settings", "seed"}."""
    runs = [Path(r) for r in run_dirs]
    if not runs:
        raise UsageError("--replay needs at least one run directory")
    meta = {}
    for r in runs:
        run_sim, algo, trials = _run_meta(r)
        if run_sim != sim:
            raise UsageError(f"{r} is a --sim {run_sim} run; this replay is for --sim {sim}")
        meta[r] = (algo, trials)
    screen_ss, final_ss = child_seeds_of(seed, 2)
    screen_seeds = [int_seed(s) for s in screen_ss.spawn(settings.screen_seeds)]
    how = (settings.steps, settings.warmup, settings.greedy)
    jobs = [(str(r), k, s, *how)
            for r, (_, n) in meta.items() for k in range(n) for s in screen_seeds]  # fmt: skip
    values = _pool_map(jobs, settings.workers, log, "screening")
    out: dict = {"sim": sim, "seed": seed, "settings": asdict(settings), "runs": {}}
    it = iter(values)
    best = (-math.inf, None, -1)
    for r, (algo, n) in meta.items():
        per_trial = [float(np.mean([next(it) for _ in screen_seeds])) for _ in range(n)]
        out["runs"][str(r)] = {"algo": algo, "per_trial": per_trial}
        k = int(np.argmax(per_trial))
        if per_trial[k] > best[0]:
            best = (per_trial[k], r, k)
    _, run, trial = best
    final_seeds = [int_seed(s) for s in final_ss.spawn(settings.final_seeds)]
    final = _pool_map([(str(run), trial, s, *how) for s in final_seeds],
                      settings.workers, log, "re-measure")  # fmt: skip
    out["best"] = {"run": str(run), "algo": meta[run][0], "trial": trial,
                   "screening": best[0], "per_seed": final, **mean_se(final)}  # fmt: skip
    return out


def _pool_map(jobs: list, workers: int, log: Callable[[str], None] | None, what: str) -> list:
    if log is not None:
        log(f"replay: {what}, {len(jobs)} runs of a policy")
    if workers <= 1 or len(jobs) == 1:
        return [_measure(j) for j in jobs]
    # forkserver: a fresh interpreter per worker (no inherited GL or torch state).
    ctx = multiprocessing.get_context("forkserver" if os.name == "posix" else "spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        return list(pool.map(_measure, jobs))


def policy_folder(ref: str | os.PathLike) -> Path:
    """The folder a replay record's "policy" names: a path under the package's parent
    (`rlsnac/data/policies/...`, inside the repository and the installed package), or an
    absolute one."""
    import rlsnac

    ref = Path(ref)
    return ref if ref.is_absolute() else Path(rlsnac.__file__).resolve().parent.parent / ref


def _policy_ref(folder: Path) -> str:
    """`folder` as a record names it: relative to the package's parent if it is inside."""
    import rlsnac

    root = Path(rlsnac.__file__).resolve().parent.parent
    try:
        return folder.resolve().relative_to(root).as_posix()
    except ValueError:
        return str(folder.resolve())


def store_replay(result: dict, path: str | os.PathLike | None = None) -> dict:
    """Adds the replay's best as "learned_<algo>" ("learned_<algo>_greedy" for a greedy
    replay) to the sim's entry in limits.json, and makes it the limit if it is faster;
    returns the entry.

    The best trial's policy is kept beside the file (`policies/<sim>_<key>/`, a one-trial
    run directory: `rlsnac.training.trial_export.export_trial`), and the record names it and
    holds the per-seed values, so the replay can be repeated exactly
    (`replay_record`).

    A record only improves: if the file already holds a faster "learned_<algo>" the
    update is refused (`RefusedUpdate`, saying what the file holds) and nothing is
    written; an equal one with its policy kept leaves the file as it is."""
    from rlsnac.core.atomic_files import write_json_atomic
    from rlsnac.core.limits_file import LIMITS_FILE, refuse_if_lower, stamp
    from rlsnac.sims.registry import engine_versions
    from rlsnac.training.trial_export import export_trial

    path = LIMITS_FILE if path is None else Path(path)
    with open(path) as f:
        data = json.load(f)
    entry = data.get(result["sim"])
    if not entry:
        raise UsageError(f"{path} has no {result['sim']} entry; run scripts/limit.py first")
    best = result["best"]
    greedy = result["settings"].get("greedy", False)
    key = f"learned_{best['algo']}" + ("_greedy" if greedy else "")
    old = entry.get("replays", {}).get(key)
    versions = engine_versions(result["sim"])
    # A record made under another engine release is not a value of this physics: the new
    # measurement replaces it (`remeasure_records` re-measures such records in place).
    if (
        old is not None
        and old.get("noisy") is not None
        and old.get("engine_versions", {}) == versions
    ):
        se = old.get("noisy_se", float("nan"))
        where = old.get("policy") or f"{old.get('run')}, trial {old.get('trial')}"
        holds = f" ± {se:.4f} ({where})"
        refuse_if_lower(f"the replay {key}", best["mean"], old["noisy"], path, holds)
        if best["mean"] == old["noisy"] and old.get("policy"):
            return entry
    folder = Path(path).resolve().parent / "policies" / f"{result['sim']}_{key}"
    export_trial(best["run"], best["trial"], folder)
    source = json.loads((Path(best["run"]) / "config.json").read_text())["config"]
    entry.setdefault("replays", {})[key] = {
        "noisy": best["mean"], "noisy_se": best["se"], "policy": _policy_ref(folder),
        "trial": 0, "trained": {"trial": best["trial"], "config": source},
        "seeds": len(best["per_seed"]), "per_seed": best["per_seed"], "seed": result["seed"],
        "steps": result["settings"]["steps"], "warmup": result["settings"]["warmup"],
        "greedy": greedy, **({"engine_versions": versions} if versions else {}),
    }  # fmt: skip
    if best["mean"] > entry["limit"]:
        entry["limit"] = best["mean"]
        entry["limit_source"] = key
    entry["data"] = stamp()
    write_json_atomic(path, data)
    return entry


def replay_record(sim: str, record: dict, seeds: Sequence[int] | None = None) -> list[float]:
    """Plays a record's kept policy again over the record's final seeds (all of them, or
    the indices `seeds`): the values equal the record's "per_seed" bit for bit."""
    _, final_ss = child_seeds_of(record["seed"], 2)
    final = [int_seed(s) for s in final_ss.spawn(record["seeds"])]
    folder = str(policy_folder(record["policy"]))
    picked = range(len(final)) if seeds is None else seeds
    steps, warmup = record["steps"], record.get("warmup", ReplaySettings.warmup)
    return [_measure((folder, record["trial"], final[i], steps, warmup, record["greedy"]))
            for i in picked]  # fmt: skip


def remeasure_records(sim: str, path: str | os.PathLike | None = None,
                      write: bool = False) -> list[dict]:  # fmt: skip
    """Plays every replay record of `sim` that keeps its policy again, over the record's own
    seeds, under the installed engine (`rlsnac.sims.registry.engine_versions`); returns a
    row per record: {"key", "old", "new", "engine_was"}.

    With `write`, a record made under another engine release takes its new values (lower
    or not: the old value measured another physics) and that engine's versions, a record
    that keeps no policy and was made under another release is dropped (it cannot be made
    again), and the limit becomes the best value on file. A record already made under
    these releases is only checked: if it no longer replays to its values the file is left
    as it is and the call raises (`UsageError`: something other than the engine changed)."""
    from rlsnac.core.atomic_files import write_json_atomic
    from rlsnac.core.limits_file import LIMITS_FILE, best_on_file, stamp
    from rlsnac.sims.registry import engine_versions

    versions = engine_versions(sim)
    if not versions:
        raise UsageError(f"sim={sim!r} has no engine release to change; its search remakes it")
    path = LIMITS_FILE if path is None else Path(path)
    data = json.loads(Path(path).read_text())
    entry = data.get(sim)
    if not entry:
        raise UsageError(f"{path} has no {sim} entry")
    rows, dropped = [], []
    for key, rec in entry.get("replays", {}).items():
        if not rec.get("policy") or "per_seed" not in rec:
            if "noisy_se" in rec and rec.get("engine_versions") != versions:
                dropped.append(key)
                rows.append({"key": key, "old": rec["noisy"], "new": None,
                             "engine_was": rec.get("engine_versions")})  # fmt: skip
            continue
        per_seed = replay_record(sim, rec)
        st = mean_se(per_seed)
        was = rec.get("engine_versions")
        if was == versions and per_seed != rec["per_seed"]:
            raise UsageError(f"{key} was made with {versions} but no longer replays to its "
                             f"values ({st['mean']!r} against {rec['noisy']!r})")  # fmt: skip
        rows.append({"key": key, "old": rec["noisy"], "new": st["mean"], "engine_was": was})
        rec.update(noisy=st["mean"], noisy_se=st["se"], per_seed=per_seed,
                   engine_versions=versions)  # fmt: skip
    if write:
        for key in dropped:
            del entry["replays"][key]
        entry["limit"], entry["limit_source"] = best_on_file(entry)
        entry["data"] = stamp()
        write_json_atomic(path, data)
    return rows

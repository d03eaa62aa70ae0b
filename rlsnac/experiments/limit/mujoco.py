"""The MuJoCo crawler's limits (`rlsnac.sims.mujoco_crawler`): cycle search and replayed policies.

Its env advances the joint targets inside `env.step`, so everything here steps envs,
one per worker of a process pool (`rlsnac.experiments.limit.jobs`):

* ``best_cycle``: every primitive binary action cycle up to a length L (a
  Lyndon word over the four actions: each cycle once up to rotation, none a
  repetition of a shorter one) is run open loop from the home pose, noise-free,
  and measured over whole periods after a warm-up of the targets' transient
  (computed exactly from the clipped motor) plus a few periods; seeded with the
  kinematic-optimal cycle, `mujoco_crawler.CRAWL_GAIT` and the cycles that the
  deterministic replayed policies settle into, then improved by a best-first
  local search over one-step edits (substitute, insert or delete one step).
* ``best_cycle_noisy``: the best noise-free cycles re-run with motor noise over
  several seeds; the winner is re-measured with fresh seeds (mean +- s.e.).
* Replays (noise-free and noisy): the kinematic-optimal cycle open loop, the
  greedy policy of the noisy kinematic value iteration (on the measured joint
  angles), the kinematic best theta and its deterministic threshold limit.
* ``best_logistic``: the kinematic best theta refined by a short CEM in MuJoCo
  (with noise), re-measured with fresh seeds.

Deterministic replays are measured over whole periods of the cycle they settle
into: a gait's reward changes sign within a period, so a partial period biases
a mean by up to a few hundredths of a cm/step.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rlsnac.core import limits_file, robot
from rlsnac.core.errors import UsageError
from rlsnac.experiments.limit.common import (
    ACTIONS,
    action_index,
    child_seeds,
    fmt_pm,
    int_seed,
    mean_se,
)
from rlsnac.experiments.limit.cycles import (
    Gait,
    canonical_cycle,
    cycle_row,
    lyndon_words,
    neighbours,
    settled_gait,
)
from rlsnac.experiments.limit.grid import solve_grid
from rlsnac.experiments.limit.jobs import MujocoJob, cycle_jobs, run_mujoco_jobs
from rlsnac.experiments.limit.kinematic import noise_free_limit
from rlsnac.experiments.limit.progress import Progress
from rlsnac.experiments.limit.search import cem, logistic_cem
from rlsnac.sims.registry import engine_field

__all__ = ["QUICK_MUJOCO", "MujocoSettings", "mujoco_limits", "mujoco_model_hash"]

_SEED_NAMES = ["noisy_search", "noisy_fresh", "replay", "cem_crn", "cem_sample", "cem_fresh"]
_STAGES = 6


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    max_len: int = 8
    """Every primitive cycle up to this length is run (noise-free)."""
    extra_warmup_periods: int = 2
    min_measure_steps: int = 24
    local_search_rounds: int = 12
    local_search_top: int = 6
    """Each round expands (all one-step edits of) the best cycles not expanded yet."""
    local_search_max_len: int = 20
    noisy_top: int = 24
    noisy_trials: int = 16
    noisy_steps: int = 400
    noisy_warmup: int = 50
    replay_trials: int = 8
    replay_steps: int = 500
    replay_warmup: int = 50
    vi_resolution_deg: float = 0.5
    cem_iterations: int = 10
    cem_population: int = 16
    cem_elite: int = 4
    cem_trials: int = 4
    cem_steps: int = 300
    cem_std: float = 10.0
    workers: int = 2
    backend: str = "local"
    """"local" (a pool of `workers` processes) or "ray" (Ray tasks, inside
    `rlsnac.training.backend_ray.ray_session`); the result is the same."""


QUICK_MUJOCO = MujocoSettings(
    max_len=4,
    extra_warmup_periods=1,
    min_measure_steps=12,
    local_search_rounds=1,
    local_search_top=1,
    local_search_max_len=13,
    noisy_top=3,
    noisy_trials=2,
    noisy_steps=60,
    noisy_warmup=20,
    replay_trials=2,
    replay_steps=60,
    replay_warmup=20,
    vi_resolution_deg=2.0,
    cem_iterations=0,
)


class _Cycles:
    """The noise-free open-loop gaits evaluated so far, and why some were seeded."""

    def __init__(self, settings: MujocoSettings, progress: Progress):
        self.settings = settings
        self.progress = progress
        self.evaluated: dict[Gait, float] = {}
        self.sources: dict[Gait, str] = {}

    def run(self, gaits, desc: str = "cycles") -> None:
        """Evaluates the gaits not evaluated yet (a physics failure scores -inf)."""
        todo = sorted({g for g in gaits if g not in self.evaluated})
        if not todo:
            return
        jobs = cycle_jobs(
            todo,
            noise=False,
            seeds=[0],
            extra_warmup_periods=self.settings.extra_warmup_periods,
            min_measure_steps=self.settings.min_measure_steps,
        )
        results = run_mujoco_jobs(
            jobs, self.settings.workers, progress=self.progress, desc=desc,
            backend=self.settings.backend,
        )  # fmt: skip
        for g, res in zip(todo, results, strict=True):
            self.evaluated[g] = res["mean"] if res["error"] is None else -math.inf

    def ranked(self) -> list[Gait]:
        """Best first (ties in the order evaluated)."""
        return sorted(self.evaluated, key=self.evaluated.get, reverse=True)

    def best(self) -> float:
        return max(self.evaluated.values())


# --------------------------------------------------------------------------------------------
# Stage 1: every primitive cycle up to max_len, plus the seeded ones.


def _seed_gaits(cycles: _Cycles, nf_kin: dict) -> Gait:
    """Seeds the kinematic-optimal cycle and `mujoco_crawler.CRAWL_GAIT`; returns the former."""
    kin_gait: Gait = ((), canonical_cycle([action_index(r["action"]) for r in nf_kin["cycle"]]))
    cycles.sources[kin_gait] = "kinematic-optimal cycle"
    try:
        from rlsnac.sims.mujoco_crawler import CRAWL_GAIT

        crawl = canonical_cycle([action_index(a) for a in CRAWL_GAIT])
        cycles.sources[((), crawl)] = "mujoco_crawler.CRAWL_GAIT"
    except ImportError:  # pragma: no cover - the constant is optional
        pass
    return kin_gait


def _all_short_cycles(cycles: _Cycles, settings: MujocoSettings) -> None:
    """Every primitive cycle up to `max_len`, noise-free (MuJoCo is deterministic)."""
    t0 = time.perf_counter()
    words = lyndon_words(len(ACTIONS), settings.max_len)
    cycles.progress(
        f"[1/{_STAGES}] {len(words)} primitive cycles of length <= {settings.max_len} "
        f"(+ {len(cycles.sources)} seeded), noise-free"
    )
    cycles.run([((), w) for w in words] + list(cycles.sources), "primitive cycles")
    cycles.progress(
        f"  {len(words)} primitive cycles of length <= {settings.max_len} (+ "
        f"{len(cycles.sources)} seeded) in {time.perf_counter() - t0:.0f} s; best "
        f"{cycles.best():.4f} cm/step"
    )


# --------------------------------------------------------------------------------------------
# Stage 2: the kinematic policies replayed.


def _load_kinematic_theta(path: str | os.PathLike | None) -> tuple[list | None, str]:
    """The best logistic theta of a kinematic run: from `path` (a `--json` of
    `--sim kinematic`), else from the committed limits, else None. A `path` that holds
    no such theta is the user's mistake: `UsageError`."""
    if path is not None:
        try:
            with open(path) as f:
                theta = json.load(f)["logistic"]["theta"]
            if np.size(theta) != robot.NUM_JOINTS * robot.STATE_DIM:
                raise ValueError(f"its theta has {np.size(theta)} values, not 6")
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise UsageError(
                f"{path} is not the --json of a --sim kinematic run ({type(err).__name__}: {err})"
            ) from None
        return theta, str(path)
    theta = (limits_file.committed_entry("kinematic") or {}).get("logistic_theta")
    return theta, (str(limits_file.LIMITS_FILE) if theta is not None else "")


def _kinematic_theta(
    settings: MujocoSettings, seeds: dict, loaded: tuple[list | None, str], progress: Progress
) -> tuple[tuple[float, ...], str]:
    """The kinematic best theta (`loaded`, else a short kinematic CEM) and its source."""
    theta, theta_source = loaded
    if theta is None:
        progress("  no kinematic logistic theta on file: running a short kinematic CEM")
        short = logistic_cem(
            seed=seeds["cem_sample"],
            restarts=8,
            iterations=6,
            polish_iterations=4,
            final_trials=8,
            final_steps=500,
            workers=settings.workers,
            log=progress,
        )
        theta, theta_source = short["theta"], "short kinematic CEM (no kinematic run on file)"
    return tuple(float(x) for x in np.ravel(theta)), theta_source


def _kinematic_policies(nf_kin: dict, vi_grid: tuple, kin_theta: tuple) -> dict[str, dict]:
    """The `MujocoJob` fields of each replayed kinematic policy, by name."""
    prefix = tuple(action_index(row["action"]) for row in nf_kin["prefix"])
    kin_actions = tuple(action_index(row["action"]) for row in nf_kin["cycle"])
    return {
        "kinematic_cycle": dict(kind="cycle", actions=kin_actions, prefix=prefix),
        "vi_policy": dict(kind="grid", grid=vi_grid),
        "kinematic_logistic": dict(kind="logistic", theta=kin_theta),
        "kinematic_threshold": dict(kind="threshold", theta=kin_theta),
    }


class _Replayer:
    """Replays policies noise-free and with noise; remembers the gaits they settle into."""

    def __init__(self, settings: MujocoSettings, progress: Progress):
        self.settings = settings
        self.progress = progress
        self.settled: dict[str, Gait | None] = {}

    def _window(self, kw: dict) -> tuple[int, int]:
        """(warm-up, measured steps); whole periods from a cycle's first step."""
        warm, steps = self.settings.replay_warmup, self.settings.replay_steps
        if kw["kind"] == "cycle":
            length = len(kw["actions"])
            warm = len(kw["prefix"]) + max(2, math.ceil(warm / length)) * length
            steps = max(1, steps // length) * length
        return warm, steps

    def replay(self, name: str, kw: dict, seeds_noisy: list[int]) -> dict:
        """{"noise_free", "noisy"} statistics of the policy `kw` (`MujocoJob` fields)."""
        row = {}
        warm, steps = self._window(kw)
        for noise in (False, True):
            stochastic = noise or kw["kind"] == "logistic"
            sds = seeds_noisy if stochastic else seeds_noisy[:1]
            jobs = [
                MujocoJob(
                    seed=sd, noise=noise, warmup=warm, steps=steps, record=not stochastic, **kw
                )
                for sd in sds
            ]
            out = run_mujoco_jobs(
                jobs,
                self.settings.workers,
                chunksize=1,
                progress=self.progress,
                desc=f"replay {name}",
                backend=self.settings.backend,
            )
            st = mean_se([r["mean"] for r in out]) | {"trials": len(sds)}
            st["errors"] = [r["error"] for r in out if r["error"] is not None]
            if not stochastic and kw["kind"] != "cycle":
                self.settled[name] = _settle(st, out[0], steps)
            row["noisy" if noise else "noise_free"] = st
        self.progress(
            f"  replay {name}: noise-free {row['noise_free']['mean']:.4f}, with noise "
            f"{fmt_pm(row['noisy'])} cm/step"
        )
        return row


def _settle(st: dict, out: dict, steps: int) -> Gait | None:
    """The gait a deterministic replay settled into; re-measures `st` over its whole
    periods (the reward varies a lot within a gait cycle)."""
    gait = settled_gait(out["actions"])
    if gait is not None and out["error"] is None:
        n = (steps // len(gait[1])) * len(gait[1])
        st["mean"] = float(np.mean(out["rewards"][-n:]))
        st["whole_periods"] = n // len(gait[1])
    st["settled_cycle"] = None if gait is None else cycle_row(gait, st["mean"])
    return gait


# --------------------------------------------------------------------------------------------
# Stage 3: the kinematic theta refined by a short CEM in MuJoCo.


def _mujoco_scorer(settings: MujocoSettings, crn: list[int], progress: Progress) -> Callable:
    """candidates (P, 6) -> mean reward in MuJoCo with noise over the `crn` seeds."""

    def score(cand: np.ndarray) -> np.ndarray:
        jobs = [
            MujocoJob(
                "logistic",
                sd,
                True,
                settings.replay_warmup,
                settings.cem_steps,
                theta=tuple(float(x) for x in c),
            )
            for c in cand
            for sd in crn
        ]
        out = run_mujoco_jobs(
            jobs, settings.workers, chunksize=1, progress=progress, desc="CEM candidates",
            backend=settings.backend,
        )  # fmt: skip
        means = np.array([r["mean"] for r in out]).reshape(len(cand), -1).mean(axis=1)
        return np.nan_to_num(means, nan=-np.inf)

    return score


def _mujoco_cem(
    kin_theta: tuple, settings: MujocoSettings, seeds: dict, progress: Progress
) -> tuple[np.ndarray, dict]:
    """The best theta (the kinematic one unless the CEM beats it) and the CEM's record."""
    best_theta = np.array(kin_theta)
    cem_info: dict = {"iterations": settings.cem_iterations}
    if settings.cem_iterations <= 0:
        return best_theta, cem_info
    crn = [int_seed(s) for s in seeds["cem_crn"].spawn(settings.cem_trials)]
    score = _mujoco_scorer(settings, crn, progress)
    history: list[dict] = []
    rng = np.random.Generator(np.random.PCG64(seeds["cem_sample"]))
    start_score = float(score(best_theta[None, :])[0])
    cem_theta, cem_score, _, _ = cem(
        best_theta[None, :],
        np.full((1, best_theta.size), settings.cem_std),
        score,
        rng,
        iterations=settings.cem_iterations,
        population=settings.cem_population,
        elite=settings.cem_elite,
        min_std=1.0,
        stage="mujoco",
        history=history,
        log=progress,
    )
    if cem_score > start_score:
        best_theta = cem_theta
    cem_info |= {"score": cem_score, "start_score": start_score, "history": history}
    return best_theta, cem_info


# --------------------------------------------------------------------------------------------
# Stages 4 and 5: settled gaits as candidates, then best-first local search.


def _add_settled(cycles: _Cycles, settled: dict[str, Gait | None]) -> None:
    """The gaits the deterministic policies settle into, as open-loop candidates: their
    transient as the prefix (it sets where a joint without net drift oscillates), and
    also without it."""
    for name, gait in settled.items():
        if gait is not None:
            cycles.sources.setdefault(
                gait, f"settled gait of {name} (noise-free), with its transient"
            )
            cycles.sources.setdefault(((), canonical_cycle(gait[1])), f"settled cycle of {name}")
    cycles.run(list(cycles.sources), "settled gaits")


def _local_search(cycles: _Cycles, settings: MujocoSettings) -> None:
    """Best-first: each round runs the one-step edits of the best cycles not expanded yet."""
    t0 = time.perf_counter()
    expanded: set[Gait] = set()
    for rnd in range(settings.local_search_rounds):
        todo = [g for g in cycles.ranked()[: settings.local_search_top] if g not in expanded]
        if not todo:
            break
        expanded |= set(todo)
        cand: set[Gait] = set()
        for g in todo:
            cand |= neighbours(g, settings.local_search_max_len)
        n_new = len(cand - set(cycles.evaluated))
        cycles.run(cand, f"local search round {rnd + 1}")
        cycles.progress(
            f"  local search round {rnd + 1}: {n_new} new cycles, best {cycles.best():.4f} cm/step"
        )
    cycles.progress(
        f"  local search {time.perf_counter() - t0:.0f} s; {len(cycles.evaluated)} cycles in all"
    )


# --------------------------------------------------------------------------------------------
# Stage 6: the best cycles with noise.


@dataclasses.dataclass
class _NoisyCycles:
    gaits: list[Gait]
    means: np.ndarray
    """(gaits, seeds) mean reward of each gait with each search seed."""
    rank: np.ndarray
    best: Gait
    fresh: dict
    """mean +- s.e. of the best over fresh seeds."""


def _noisy_jobs(g: Gait, sds: list[int], settings: MujocoSettings) -> list[MujocoJob]:
    # Whole periods: open loop, every trial is at the same phase of the gait.
    pre, w = g
    warm = len(pre) + math.ceil(settings.noisy_warmup / len(w)) * len(w)
    steps = max(1, settings.noisy_steps // len(w)) * len(w)
    return [MujocoJob("cycle", sd, True, warm, steps, actions=w, prefix=pre) for sd in sds]


def _noisy_cycles(
    cycles: _Cycles, kin_gait: Gait, settings: MujocoSettings, seeds: dict
) -> _NoisyCycles:
    """The best noise-free cycles and the kinematic one, several seeds each; the best
    re-measured with fresh seeds."""
    gaits = list(dict.fromkeys(cycles.ranked()[: settings.noisy_top] + [kin_gait]))
    ints = [int_seed(s) for s in seeds["noisy_search"].spawn(settings.noisy_trials)]
    jobs = [j for g in gaits for j in _noisy_jobs(g, ints, settings)]
    res = run_mujoco_jobs(jobs, settings.workers, progress=cycles.progress, desc="noisy cycles",
                          backend=settings.backend)  # fmt: skip
    means = np.array([r["mean"] for r in res]).reshape(len(gaits), -1)
    rank = np.argsort(-np.nan_to_num(means.mean(axis=1), nan=-np.inf))
    best = gaits[int(rank[0])]
    fresh_ints = [int_seed(s) for s in seeds["noisy_fresh"].spawn(settings.noisy_trials)]
    fresh = run_mujoco_jobs(
        _noisy_jobs(best, fresh_ints, settings),
        settings.workers,
        progress=cycles.progress,
        desc="best noisy cycle, fresh seeds",
        backend=settings.backend,
    )
    stats = mean_se([r["mean"] for r in fresh])
    cycles.progress(
        f"  best cycle with noise: {fmt_pm(stats)} cm/step (fresh seeds; length {len(best[1])})"
    )
    return _NoisyCycles(gaits, means, rank, best, stats)


# --------------------------------------------------------------------------------------------
# The whole computation.


def mujoco_limits(
    settings: MujocoSettings = MujocoSettings(),
    seed: int = 0,
    kinematic_json: str | os.PathLike | None = None,
    log: Progress | Callable[[str], None] | None = None,
) -> dict:
    """Best open-loop cycles in MuJoCo, with and without noise, the kinematic policies
    replayed, and the best logistic theta (see the module docstring), as a JSON-ready dict.

    Steps: (1) every primitive cycle up to `max_len` plus seeded ones (the kinematic
    optimum, `mujoco_crawler.CRAWL_GAIT`), noise-free; (2) the kinematic policies replayed
    (open-loop kinematic cycle, greedy noisy-VI policy, logistic theta and its
    deterministic threshold limit); (3) a short CEM over theta in MuJoCo from the
    kinematic theta; (4) the cycles the deterministic replayed policies settle into are
    added; (5) best-first local search by one-step edits; (6) the best cycles with noise.
    """
    if settings.backend not in ("local", "ray"):
        raise ValueError(f"backend={settings.backend!r}; expected 'local' or 'ray'")
    t0 = time.perf_counter()
    progress = Progress.of(log)
    loaded_theta = _load_kinematic_theta(kinematic_json)  # a bad file fails before the search
    seeds = child_seeds(seed, _SEED_NAMES)
    cycles = _Cycles(settings, progress)
    nf_kin = noise_free_limit()
    kin_gait = _seed_gaits(cycles, nf_kin)
    _all_short_cycles(cycles, settings)

    progress(f"[2/{_STAGES}] the kinematic policies replayed")
    replay_ints = [int_seed(s) for s in seeds["replay"].spawn(settings.replay_trials)]
    sol = solve_grid(settings.vi_resolution_deg)
    kin_theta, theta_source = _kinematic_theta(settings, seeds, loaded_theta, progress)
    replayer = _Replayer(settings, progress)
    policies = _kinematic_policies(nf_kin, (sol.g1, sol.g2, sol.q), kin_theta)
    replays = {name: replayer.replay(name, kw, replay_ints) for name, kw in policies.items()}

    progress(f"[3/{_STAGES}] CEM over theta in MuJoCo ({settings.cem_iterations} iterations)")
    best_theta, cem_info = _mujoco_cem(kin_theta, settings, seeds, progress)
    fresh_ints = [int_seed(s) for s in seeds["cem_fresh"].spawn(settings.replay_trials)]
    best_theta_t = tuple(float(x) for x in best_theta)
    best = {
        kind: replayer.replay(f"best_{kind}", dict(kind=kind, theta=best_theta_t), fresh_ints)
        for kind in ("logistic", "threshold")
    }

    progress(f"[4/{_STAGES}] the gaits the deterministic policies settle into")
    _add_settled(cycles, replayer.settled)
    progress(f"[5/{_STAGES}] local search ({settings.local_search_rounds} rounds at most)")
    _local_search(cycles, settings)
    progress(f"[6/{_STAGES}] the best {settings.noisy_top} cycles with noise")
    noisy = _noisy_cycles(cycles, kin_gait, settings, seeds)
    logistic = {
        "theta": np.reshape(best_theta_t, (robot.NUM_JOINTS, -1)).tolist(),
        "kinematic_theta": np.reshape(kin_theta, (robot.NUM_JOINTS, -1)).tolist(),
        "kinematic_theta_source": theta_source,
        "noisy": best["logistic"]["noisy"],
        "noise_free": best["logistic"]["noise_free"],
        "threshold": best["threshold"],
        "cem": cem_info,
    }
    out = _mujoco_result(cycles, noisy, settings, logistic, replays)
    return (
        out
        | engine_field("mujoco")
        | {
            "seed": seed,
            "seeds": {name: list(ss.spawn_key) for name, ss in seeds.items()},
            "settings": dataclasses.asdict(settings),
            "wall_time_s": time.perf_counter() - t0,
        }
    )


def _mujoco_result(
    cycles: _Cycles, noisy: _NoisyCycles, settings: MujocoSettings, logistic: dict, replays: dict
) -> dict:
    """The JSON-ready result (without seeds, settings and wall time)."""
    evaluated, sources = cycles.evaluated, cycles.sources
    ranked = cycles.ranked()
    best_gait = ranked[0]
    noisy_rows = [
        cycle_row(
            noisy.gaits[int(k)],
            float(np.nanmean(noisy.means[k])),
            se=mean_se(noisy.means[k])["se"],
            noise_free=evaluated[noisy.gaits[int(k)]],
        )
        for k in noisy.rank
    ]
    return {
        "sim": "mujoco",
        "units": "cm per control step",
        "best_cycle": evaluated[best_gait],
        "best_cycle_noisy": noisy.fresh["mean"],
        "best_logistic": logistic["noisy"]["mean"],
        "cycle": cycle_row(
            best_gait, evaluated[best_gait], source=sources.get(best_gait, "search")
        ),
        "cycle_noisy": cycle_row(
            noisy.best,
            noisy.fresh["mean"],
            se=noisy.fresh["se"],
            trials=settings.noisy_trials,
            steps=settings.noisy_steps,
            noise_free=evaluated[noisy.best],
        ),
        "logistic": logistic,
        "top_cycles": [cycle_row(g, evaluated[g], source=sources.get(g)) for g in ranked[:20]],
        "noisy_cycles": noisy_rows,
        "replays": replays,
        "cycles_evaluated": len(evaluated),
        "model_sha256": mujoco_model_hash(),
        "seeded_cycles": [
            {"prefix": list(pre), "cycle": list(w), "source": why}
            for (pre, w), why in sources.items()
        ],
    }


def mujoco_model_hash() -> dict[str, str]:
    """sha256 of the MuJoCo model and task files, so stored MuJoCo limits can be traced
    to (and checked against) the model they were computed for."""
    import hashlib

    from rlsnac.sims import mujoco_crawler

    out = {}
    for path in (Path(mujoco_crawler.MODEL_PATH), Path(mujoco_crawler.__file__)):
        out[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out

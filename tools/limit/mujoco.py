"""The MuJoCo crawler's limits (`rlsnac.sims.mujoco_crawler`): the kinematic policies replayed,
and the paper's logistic policy class searched in MuJoCo.

Its env advances the joint targets inside `env.step`, so everything here steps envs,
one per worker of a process pool (`tools.limit.jobs`):

1. Replays (noise-free and noisy): the kinematic-optimal cycle open loop, the greedy
   policy of the noisy kinematic value iteration (on the measured joint angles), the
   kinematic best theta and its deterministic threshold limit.
2. ``best_logistic``: the kinematic best theta refined by a short CEM in MuJoCo (with
   noise), re-measured with fresh seeds.

Deterministic replays are measured over whole periods of the cycle they settle into: a
gait's reward changes sign within a period, so a partial period biases a mean by up to a
few hundredths of a cm/step.

The open-loop cycle search that ran before these (every primitive cycle up to length 8,
then a local search) fed only history; its last values are in docs/history.md
("2026-12-24: the move to the current MuJoCo").
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Sequence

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
from rlsnac.sims.registry import engine_field
from tools.limit.grid import solve_grid
from tools.limit.jobs import Gait, MujocoJob, run_mujoco_jobs
from tools.limit.kinematic import noise_free_limit
from tools.limit.progress import Progress
from tools.limit.search import cem, logistic_cem

__all__ = ["QUICK_MUJOCO", "MujocoSettings", "mujoco_limits"]

# The cycle search's two seeds ("noisy_search", "noisy_fresh") stay in the list, so every
# other stage's seeds, and so its values, are those of the runs on record.
_SEED_NAMES = ["noisy_search", "noisy_fresh", "replay", "cem_crn", "cem_sample", "cem_fresh"]
_STAGES = 2


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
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
    replay_trials=2,
    replay_steps=60,
    replay_warmup=20,
    vi_resolution_deg=2.0,
    cem_iterations=0,
)


# --------------------------------------------------------------------------------------------
# Stage 1: the kinematic policies replayed.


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
    """Replays policies noise-free and with noise."""

    def __init__(self, settings: MujocoSettings, progress: Progress):
        self.settings = settings
        self.progress = progress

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
                _settle(st, out[0], steps)
            row["noisy" if noise else "noise_free"] = st
        self.progress(
            f"  replay {name}: noise-free {row['noise_free']['mean']:.4f}, with noise "
            f"{fmt_pm(row['noisy'])} cm/step"
        )
        return row


def settled_gait(actions: Sequence[int], max_period: int = 40) -> Gait | None:
    """The gait an action sequence settled into: its shortest period p <= max_period with
    which the last max(3 p, 24) actions repeat, the periodic part pushed back as far as
    it goes; returns (the actions before it, one period), or None."""
    acts = [int(a) for a in actions]
    for p in range(1, max_period + 1):
        n = max(3 * p, 24)
        if n > len(acts):
            return None
        tail = acts[-n:]
        if all(tail[i] == tail[i - p] for i in range(p, n)):
            start = len(acts) - n
            while start > 0 and acts[start - 1] == acts[start - 1 + p]:
                start -= 1
            return tuple(acts[:start]), tuple(acts[start : start + p])
    return None


def cycle_row(gait: Gait, value: float, **extra) -> dict:
    """A gait and its value as a JSON row (actions as (a1, a2) pairs and as indices)."""
    pre, word = gait
    return {
        "value": value,
        "length": len(word),
        "actions": [[int(a) for a in ACTIONS[k]] for k in word],
        "prefix": [[int(a) for a in ACTIONS[k]] for k in pre],
        "action_indices": [int(k) for k in word],
        "prefix_indices": [int(k) for k in pre],
    } | extra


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
# Stage 2: the kinematic theta refined by a short CEM in MuJoCo.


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
# The whole computation.


def mujoco_limits(
    settings: MujocoSettings = MujocoSettings(),
    seed: int = 0,
    kinematic_json: str | os.PathLike | None = None,
    log: Progress | Callable[[str], None] | None = None,
) -> dict:
    """The kinematic policies replayed in MuJoCo, with and without noise, and the best
    logistic theta (see the module docstring), as a JSON-ready dict.

    Steps: (1) the kinematic policies replayed (open-loop kinematic cycle, greedy noisy-VI
    policy, logistic theta and its deterministic threshold limit); (2) a short CEM over
    theta in MuJoCo from the kinematic theta, the best re-measured with fresh seeds.
    """
    if settings.backend not in ("local", "ray"):
        raise ValueError(f"backend={settings.backend!r}; expected 'local' or 'ray'")
    t0 = time.perf_counter()
    progress = Progress.of(log)
    loaded_theta = _load_kinematic_theta(kinematic_json)  # a bad file fails before the search
    seeds = child_seeds(seed, _SEED_NAMES)
    nf_kin = noise_free_limit()

    progress(f"[1/{_STAGES}] the kinematic policies replayed")
    replay_ints = [int_seed(s) for s in seeds["replay"].spawn(settings.replay_trials)]
    sol = solve_grid(settings.vi_resolution_deg)
    kin_theta, theta_source = _kinematic_theta(settings, seeds, loaded_theta, progress)
    replayer = _Replayer(settings, progress)
    policies = _kinematic_policies(nf_kin, (sol.g1, sol.g2, sol.q), kin_theta)
    replays = {name: replayer.replay(name, kw, replay_ints) for name, kw in policies.items()}

    progress(f"[2/{_STAGES}] CEM over theta in MuJoCo ({settings.cem_iterations} iterations)")
    best_theta, cem_info = _mujoco_cem(kin_theta, settings, seeds, progress)
    fresh_ints = [int_seed(s) for s in seeds["cem_fresh"].spawn(settings.replay_trials)]
    best_theta_t = tuple(float(x) for x in best_theta)
    best = {
        kind: replayer.replay(f"best_{kind}", dict(kind=kind, theta=best_theta_t), fresh_ints)
        for kind in ("logistic", "threshold")
    }
    logistic = {
        "theta": np.reshape(best_theta_t, (robot.NUM_JOINTS, -1)).tolist(),
        "kinematic_theta": np.reshape(kin_theta, (robot.NUM_JOINTS, -1)).tolist(),
        "kinematic_theta_source": theta_source,
        "noisy": best["logistic"]["noisy"],
        "noise_free": best["logistic"]["noise_free"],
        "threshold": best["threshold"],
        "cem": cem_info,
    }
    return (
        {
            "sim": "mujoco",
            "units": "cm per control step",
            "best_logistic": logistic["noisy"]["mean"],
            "logistic": logistic,
            "replays": replays,
        }
        | engine_field("mujoco")
        | {
            "seed": seed,
            "seeds": {name: list(ss.spawn_key) for name, ss in seeds.items()},
            "settings": dataclasses.asdict(settings),
            "wall_time_s": time.perf_counter() - t0,
        }
    )

"""The one public env factory, and the batched simulators the trainer steps.

`make_env(sim, seed, **options)` returns a single-trial `dm_env.Environment`
(kinematic or MuJoCo) with observation {"joint_angles": (2,)} and actions of
shape (2,) in {-1, +1}.

The trainer steps N trials at once through a *batch simulator*: an object
with `num_trials`, `observe() -> (N, 2)`, `step(actions (N, 2), t) -> (N,)`,
`alive` (N,) bool and `events` (a list of dicts, one per stopped trial). The
kinematic one is vectorized; the MuJoCo one loops over N dm_control envs and
turns a physics failure into a stopped trial (reward NaN from then on, the
event recorded), so the other trials go on and no result is lost.
"""

from __future__ import annotations

import inspect

import dm_env
import numpy as np

from rlsnac.config import SIMS
from rlsnac.kinematic import KinematicCrawler, KinematicEnv
from rlsnac.spec import as_seed_sequence


def _mujoco_loader():
    from rlsnac import crawler  # MuJoCo is imported only when asked for.

    return crawler.load


def make_env(sim: str, seed: int | np.random.SeedSequence = 0, **options) -> dm_env.Environment:
    """A single-trial environment: `sim` is "kinematic" or "mujoco".

    Options are passed to `rlsnac.kinematic.KinematicEnv` or
    `rlsnac.crawler.load` (for example `noise=False`).
    """
    if sim == "kinematic":
        factory = KinematicEnv
    elif sim == "mujoco":
        factory = _mujoco_loader()
    else:
        raise ValueError(f"sim={sim!r} is not one of {', '.join(SIMS)}")
    allowed = [
        name
        for name, p in inspect.signature(factory).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"option(s) {', '.join(unknown)} not known for sim={sim!r}; "
            f"allowed: {', '.join(allowed)}"
        )
    return factory(as_seed_sequence(seed), **options)


class KinematicBatch:
    """N kinematic trials, vectorized; the kinematic model cannot fail."""

    def __init__(self, seeds: list[np.random.SeedSequence], noise: bool = True):
        self.sim = KinematicCrawler(seeds, noise=noise)
        self.num_trials = self.sim.num_trials
        self.alive = np.ones(self.num_trials, dtype=bool)
        self.events: list[dict] = []

    def observe(self) -> np.ndarray:
        return self.sim.observe()

    def step(self, actions: np.ndarray, t: int) -> np.ndarray:
        del t
        return self.sim.step(actions)

    def get_state(self) -> dict:
        return self.sim.get_state()

    def set_state(self, state: dict) -> None:
        self.sim.set_state(state)


class MujocoBatch:
    """N MuJoCo trials, each its own dm_control env, stepped in turn."""

    def __init__(self, seeds: list[np.random.SeedSequence], noise: bool = True, **options):
        from rlsnac import crawler

        self._failure = crawler.PhysicsFailure
        self.envs = [crawler.load(s, noise=noise, **options) for s in seeds]
        self.num_trials = len(self.envs)
        self._obs = np.stack([env.reset().observation["joint_angles"] for env in self.envs])
        self.alive = np.ones(self.num_trials, dtype=bool)
        self.events: list[dict] = []

    def observe(self) -> np.ndarray:
        return self._obs.copy()

    def step(self, actions: np.ndarray, t: int) -> np.ndarray:
        rewards = np.full(self.num_trials, np.nan)
        for k, env in enumerate(self.envs):
            if not self.alive[k]:
                continue
            try:
                ts = env.step(actions[k])
            except self._failure as err:
                self.alive[k] = False
                self.events.append({"trial": k, "step": t, "what": "physics", "message": str(err)})
                continue
            rewards[k] = ts.reward
            self._obs[k] = ts.observation["joint_angles"]
        return rewards

    def get_state(self) -> dict:
        return {
            "envs": [env.get_state() for env in self.envs],
            "obs": self._obs.copy(),
            "alive": self.alive.copy(),
        }

    def set_state(self, state: dict) -> None:
        if len(state["envs"]) != self.num_trials:
            raise ValueError(
                f"state holds {len(state['envs'])} trials; this batch has {self.num_trials}"
            )
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.set_state(s)
        self._obs = np.array(state["obs"], dtype=np.float64)
        self.alive = np.array(state["alive"], dtype=bool)


def make_batch(sim: str, seeds: list[np.random.SeedSequence], noise: bool = True):
    """The batch simulator for `sim` with one env seed per trial."""
    if sim == "kinematic":
        return KinematicBatch(seeds, noise=noise)
    if sim == "mujoco":
        return MujocoBatch(seeds, noise=noise)
    raise ValueError(f"sim={sim!r} is not one of {', '.join(SIMS)}")

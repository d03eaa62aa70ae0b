"""The batched simulators the trainer steps (the single-trial envs are
`rlsnac.sims.kinematic.KinematicEnv` and `rlsnac.sims.mujoco_crawler.load`; the one factory over
both is `rlsnac.make_env`, in `rlsnac.sims.registry`).

The trainer steps N trials at once through a *batch simulator*: an object
with `num_trials`, `observe() -> (N, 2)`, `step(actions (N, 2), t) -> (N,)`,
`alive` (N,) bool and `events` (a list of dicts, one per stopped trial). The
kinematic one is vectorized; the MuJoCo one loops over N dm_control envs and
turns a physics failure into a stopped trial (reward NaN from then on, the
event recorded), so the other trials go on and no result is lost.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from rlsnac.sims.kinematic import KinematicCrawler


@runtime_checkable
class BatchSimulator(Protocol):
    """N trials of one simulator, stepped together by the trainer."""

    num_trials: int
    alive: np.ndarray
    """(N,) bool: False once a trial's simulation failed (it is not stepped again)."""
    events: list[dict]
    """One dict per stopped trial: trial, step, what, message (the trainer drains it)."""

    def observe(self) -> np.ndarray:
        """(N, 2) normalized joint angles."""

    def step(self, actions: np.ndarray, t: int) -> np.ndarray:
        """Applies actions (N, 2) in {-1, +1} at step t; (N,) rewards, NaN where not alive."""

    def get_state(self) -> dict: ...

    def set_state(self, state: dict) -> None: ...


class KinematicBatch:
    """N kinematic trials, vectorized; the kinematic model cannot fail."""

    def __init__(self, seeds: list[np.random.SeedSequence], noise: bool = True):
        self.crawler = KinematicCrawler(seeds, noise=noise)
        self.num_trials = self.crawler.num_trials
        self.alive = np.ones(self.num_trials, dtype=bool)
        self.events: list[dict] = []

    def observe(self) -> np.ndarray:
        return self.crawler.observe()

    def step(self, actions: np.ndarray, t: int) -> np.ndarray:
        del t
        return self.crawler.step(actions)

    def get_state(self) -> dict:
        return self.crawler.get_state()

    def set_state(self, state: dict) -> None:
        self.crawler.set_state(state)


class MujocoBatch:
    """N MuJoCo trials, each its own dm_control env, stepped in turn."""

    def __init__(self, seeds: list[np.random.SeedSequence], noise: bool = True, **options):
        from rlsnac.sims import mujoco_crawler

        self._failure = mujoco_crawler.PhysicsFailure
        self.envs = [mujoco_crawler.load(s, noise=noise, **options) for s in seeds]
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

    def advance(self, k: int, action: np.ndarray) -> float:
        """Trial k's control step alone (`envs[k].step`); its observation goes to row k of
        `observe()`. Raises PhysicsFailure (the env then restarts at its next step); for
        the vector env, which handles failures and resets per env itself."""
        ts = self.envs[k].step(action)
        self._obs[k] = ts.observation["joint_angles"]
        return ts.reward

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

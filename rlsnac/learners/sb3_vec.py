"""An SB3 `VecEnv` over the batched vector env: N crawlers stepped in one call.

`CrawlerSB3VecEnv(CrawlerVectorEnv(n, sim, dm_seed=...))` is what SB3's PPO, A2C and
DQN train on for `n_envs > 1` (`rlsnac.learners.sb3.train_trial`): one object stepping
the N crawlers of one batch simulator (`rlsnac.sims.batch`: the kinematic ones in one
compiled call, the MuJoCo ones in one loop), not N processes (`SubprocVecEnv`) and not a
`DummyVecEnv` of N single envs.

SB3's conventions, where they differ from the Gymnasium vector env's:

* `reset()` returns the observations only (their infos go to `reset_infos`); `step_async`
  / `step_wait` return (obs, rewards float32 (N,), dones (N,), infos: a list of N dicts
  with the info keys of `rlsnac.sims.gym_env.CrawlerGymEnv`), as `DummyVecEnv` does
  (float32 rewards, float64 observations, the observation space's dtype).
* Seeds: the noise streams are those of the vector env's `dm_seed` (env k = trial k of a
  run with that seed, `rlsnac.sims.gym_vector_env`). SB3's `seed(s)` (called by the
  model's constructor with its own seed) is recorded in `_seeds` as the base class does
  but does not re-seed the crawlers: the trial's env seed alone decides them.
* Episodes: the trainer's trials never end (no `max_episode_steps`: `dones` always False).
  A vector env with a time limit must have `autoreset_mode=AutoresetMode.DISABLED`: the
  adapter then resets the envs that ended in the same step, as SB3 expects, with SB3's
  infos, `terminal_observation` and `TimeLimit.truncated` (a truncation, so SB3
  bootstraps from the last observation's value instead of treating it as terminal). A
  MuJoCo physics failure in env k raises `BatchFailure` from `step_wait` (the trainer
  ends the trial there, as for one env).
* `get_attr` / `set_attr` / `env_method` act on the one vector env: `get_attr(name)` is
  its attribute, repeated for each index asked; `env_method(name)` calls its method once
  and repeats the result. `env_is_wrapped` is False (no Gymnasium wrappers inside).

Layer: learners (imports stable_baselines3, so import it after
`rlsnac.learners.sb3.import_torch`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

_INFO_KEYS = ("x_position", "x_velocity", "turn_deg", "reward_forward")


class BatchFailure(Exception):
    """A physics failure in env `index` of the batch (the message is the simulator's)."""

    def __init__(self, index: int, message: str):
        super().__init__(message)
        self.index = index


class CrawlerSB3VecEnv(VecEnv):
    """SB3's VecEnv API over one `CrawlerVectorEnv` (module docstring)."""

    def __init__(self, venv: CrawlerVectorEnv):
        if venv.max_episode_steps is not None and venv.autoreset_mode != AutoresetMode.DISABLED:
            raise ValueError(
                "CrawlerSB3VecEnv: a vector env with max_episode_steps needs "
                "autoreset_mode=AutoresetMode.DISABLED (the adapter resets ended envs in the "
                "same step, as SB3 expects)"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # --- stepping -------------------------------------------------------------------------
    def reset(self):
        obs, info = self.venv.reset()
        self.reset_infos = _split(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        if "physics_failure" in info:
            k = int(np.flatnonzero(info["_physics_failure"])[0])
            raise BatchFailure(k, str(info["physics_failure"][k]))
        self.last_rewards = rewards  # float64, as the simulators return them
        dones = terminated | truncated  # always False without a time limit
        infos = _split(info, self.num_envs)
        if dones.any():  # SB3's same-step reset, its infos (module docstring)
            ended = obs[dones].copy()
            obs, _ = self.venv.reset(options={"reset_mask": dones})
            for k, last in zip(np.flatnonzero(dones), ended, strict=True):
                infos[k]["terminal_observation"] = last
                infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # --- the rest of the VecEnv API ---------------------------------------------------------
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        out = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [out] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self):
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    # --- state, for checkpoints --------------------------------------------------------------
    def get_state(self) -> dict:
        """The batch simulator's state (its noise streams and poses)."""
        return self.venv.batch.get_state()

    def set_state(self, state: dict) -> None:
        self.venv.batch.set_state(state)


def _split(info: dict, n: int) -> list[dict]:
    """Gymnasium's vector info (each key (N, ...)) as SB3's list of N dicts."""
    values = [info[key] for key in _INFO_KEYS if key in info]
    keys = [key for key in _INFO_KEYS if key in info]
    return [{key: v[k] for key, v in zip(keys, values, strict=True)} for k in range(n)]

"""The crawler as a Gymnasium environment, over either simulator.

    import gymnasium, rlsnac
    env = gymnasium.make("rlsnac/Crawler-v0", sim="kinematic", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

A thin adapter of the dm_env environments (`rlsnac.sims.kinematic.KinematicEnv`,
`rlsnac.sims.mujoco_crawler.load`): the same dynamics, motor noise, reward (cm per step) and
observation (normalized joint angles, Box(-1, 1, (2,), float64)).

Actions. `actions="discrete"` (the default): Discrete(4), action k turns joint i
in direction +1 if bit i of k is set, else -1 (0 = (-1, -1), 1 = (+1, -1),
2 = (-1, +1), 3 = (+1, +1)); every algorithm of Stable-Baselines3 (PPO, A2C,
DQN) takes it, and it is exactly the paper's action set. `actions="box"`:
Box(-1, 1, (2,), float64), the dm_env spec, whose sign is the direction.

Episodes. The paper's task is continuing: the env never terminates
(`terminated` is always False), and it is registered without a time limit, so
an episode lasts as long as the caller steps it; this is how the trainer runs
it (`rlsnac.learners.sb3`: one episode per trial, never reset, so online rewards
are those of one uninterrupted walk, as for RLS-NAC and SGA). A caller who
wants finite episodes passes `max_episode_steps=N` to `gymnasium.make`
(TimeLimit: `truncated` True, never `terminated`). Reset returns the robot to
its mid-range start and yields no reward, so truncation cannot add distance.

Seeding. `reset(seed=s)` re-seeds the motor noise from `s` (the same stream as
`rlsnac.make_env(sim, seed=s)`); `reset()` without a seed continues the noise
stream. The first reset without any seed draws one from Gymnasium's
`np_random`. `dm_seed` (an int or SeedSequence) seeds the env at construction,
for the trainer's per-trial SeedSequences.

Rendering. `render_mode="rgb_array"`: MuJoCo renders offscreen through
dm_control (MUJOCO_GL, EGL by default; the "tracking" camera), the kinematic
sim draws its stick figure (`rlsnac.sims.stick_figure`). MuJoCo is imported only
when a MuJoCo env is built.

Layer: simulators.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlsnac.core import robot
from rlsnac.sims.registry import SIMULATORS, make_env

ENV_ID = "rlsnac/Crawler-v0"
ACTIONS = ("discrete", "box")
#: Discrete action k -> turn directions (bit i of k set = joint i raises).
DISCRETE_DIRECTIONS = np.array(
    [[1.0 if (k >> i) & 1 else -1.0 for i in range(robot.NUM_JOINTS)] for k in range(4)]
)


def directions_of(action: int) -> np.ndarray:
    """Turn directions (2,) of a discrete action 0..3."""
    return DISCRETE_DIRECTIONS[int(action)].copy()


def discrete_of(directions: np.ndarray) -> int:
    """The discrete action 0..3 of turn directions (2,) in {-1, +1}."""
    d = np.asarray(directions)
    return int(sum(1 << i for i in range(robot.NUM_JOINTS) if d[i] > 0))


def _make_dm_env(sim: str, seed, noise: bool):
    return make_env(sim, seed, noise=noise)  # MuJoCo is imported only when asked for.


class CrawlerGymEnv(gym.Env):
    """The crawler (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        sim: str = "kinematic",
        render_mode: str | None = None,
        *,
        noise: bool = True,
        actions: str = "discrete",
        width: int = 320,
        height: int = 240,
        dm_seed: int | np.random.SeedSequence | None = None,
    ):
        if sim not in SIMULATORS:
            raise ValueError(f"sim={sim!r} is not one of {', '.join(SIMULATORS)}")
        if actions not in ACTIONS:
            raise ValueError(f"actions={actions!r} is not one of {', '.join(ACTIONS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not None or 'rgb_array'")
        self.sim, self.noise, self.actions = sim, bool(noise), actions
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.observation_space = spaces.Box(-1.0, 1.0, (robot.NUM_JOINTS,), np.float64)
        self.action_space = (
            spaces.Discrete(4)
            if actions == "discrete"
            else spaces.Box(robot.ACTION_MIN, robot.ACTION_MAX, (robot.NUM_JOINTS,), np.float64)
        )
        self._env = None if dm_seed is None else _make_dm_env(sim, dm_seed, self.noise)
        self._figure = None
        self._steps = 0
        self._travelled = 0.0

    @property
    def dm_env(self):
        """The wrapped dm_env environment (after the first reset)."""
        if self._env is None:
            raise RuntimeError("call reset() first")
        return self._env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        del options
        if self._env is None:
            first = seed if seed is not None else int(self.np_random.integers(2**63))
            self._env = _make_dm_env(self.sim, first, self.noise)
            ts = self._env.reset()
        else:
            ts = self._env.reset(seed=seed)
        self._steps, self._travelled = 0, 0.0
        return self._obs(ts), {}

    def step(self, action):
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        if self.actions == "discrete":
            if not self.action_space.contains(np.int64(action) if np.ndim(action) == 0 else action):
                raise ValueError(f"action {action!r} is not in Discrete(4)")
            a = DISCRETE_DIRECTIONS[int(action)]
        else:
            a = robot.validate_action(action)
        ts = self._env.step(a)
        reward = float(ts.reward)
        self._steps += 1
        self._travelled += reward
        # Continuing task: never terminated; a dm_env time limit (off here) would truncate.
        return self._obs(ts), reward, False, bool(ts.last()), {}

    @staticmethod
    def _obs(ts) -> np.ndarray:
        return np.asarray(ts.observation[robot.OBS_KEY], dtype=np.float64).copy()

    def render(self):
        if self.render_mode is None:
            return None
        caption = f"{self.sim} crawler   step {self._steps}\ntravelled {self._travelled:.1f} cm"
        return SIMULATORS[self.sim].snapshot(self.dm_env, self.width, self.height, caption)

    def close(self):
        if self._env is not None:
            self._env.close()
        self._env = None
        self._figure = None


def register() -> None:
    """Registers ENV_ID (idempotent); `import rlsnac` calls it. Imports nothing heavy."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="rlsnac.sims.gym_env:CrawlerGymEnv")

"""The crawler as a Gymnasium environment, over either simulator.

    import gymnasium
    import rlsnac

    gymnasium.register_envs(rlsnac)  # `import rlsnac` registers; this keeps the import used
    env = gymnasium.make("rlsnac/Crawler-v0", sim="kinematic", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    info["x_position"], info["x_velocity"], info["turn_deg"], info["reward_forward"]

    envs = gymnasium.make_vec("rlsnac/Crawler-v0", num_envs=8, sim="mujoco",
                              vectorization_mode="vector_entry_point")

`import rlsnac` registers the id (`register`, by name only: no MuJoCo or torch import);
`gymnasium.register_envs(rlsnac)` is Gymnasium's no-op that marks the import as used, so
linters and IDEs do not remove it. The vector env (`rlsnac.sims.gym_vector_env`) steps N
crawlers per call on the batch simulators; see there.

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
dm_control (MUJOCO_GL, EGL by default; the "tracking" camera unless `camera_name`
or `camera_id` says otherwise), the kinematic sim draws its stick figure
(`rlsnac.sims.stick_figure`). MuJoCo is imported only when a MuJoCo env is built.
`metadata["render_fps"]` is the control rate (2.5: one 0.4 s control step a frame).

Options, info and the version history: see `CrawlerGymEnv`'s docstring.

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


class CrawlerGymEnv(gym.Env):
    """rlsnac/Crawler-v0: the crawling two-link arm (see the module docstring).

    ## Options (keyword arguments of ``gymnasium.make``)
    Named as Gymnasium's MuJoCo envs name them where the meaning is the same:

    * ``render_mode``: None or "rgb_array" (as Gymnasium's).
    * ``width``, ``height``: the rendered frame's size in pixels (as Gymnasium's; 320 x 240).
    * ``camera_name`` / ``camera_id``: the MuJoCo camera to render from, by name (one of
      ``rlsnac.sims.mujoco_camera.CAMERAS``, "tracking" by default) or by index, not both
      (as Gymnasium's). The kinematic sim has one view and refuses them.
    * ``xml_file``: another MJCF crawler model for the MuJoCo sim (as Gymnasium's v5;
      checked like ``rlsnac.sims.mujoco_crawler.load``'s ``model_path``).
    * ``noise``: the *motor* noise eps ~ U[-4, 4] deg on every turn (False: eps = 0). Not
      Gymnasium's ``reset_noise_scale``, which perturbs the start state: the start here is
      always the mid-range pose, so that option does not apply.
    * ``frame_skip`` does not apply: a control step is one servo move (a 0.3 s ramp of the
      target and a 0.1 s hold), not a repeated action; its duration is fixed.
    * ``sim`` ("kinematic" or "mujoco"), ``actions`` ("discrete" or "box") and ``dm_seed``
      are this env's own.

    ## Info
    ``reset`` and ``step`` return the same keys (Gymnasium's MuJoCo names where they exist):

    * ``x_position``: the body's x (its bottom-rear corner), cm. Kinematic: 0 at every reset;
      MuJoCo: the world x, where the settled body rests (not 0).
    * ``x_velocity``: the body's forward displacement over the step, cm per control step
      (Gymnasium's is per second: divide by ``1 / metadata["render_fps"]`` = 0.4 s). 0 at reset.
    * ``turn_deg``: (2,) float64, the turn each joint was commanded this step after clipping
      to its range, degrees: a_i (12 + eps_i) clipped (the kinematic joint's move; MuJoCo's
      servo target's move; the measured angles are the observation). Zeros at reset.
    * ``reward_forward``: the reward (= ``x_velocity``; the only reward term). 0 at reset.

    ``metadata["render_fps"]`` is the control rate, 1 / the simulator's control step
    (``rlsnac.core.robot.CONTROL_STEP_S`` = 0.4 s: 2.5), so a video of one frame per step
    plays in real time.

    ## Version History
    * v0: the robot of Park, Kim & Kang (2005) on the kinematic model or the MuJoCo model
      (``sim``); Discrete(4) or Box actions, observation Box(-1, 1, (2,), float64), reward
      in cm per control step, continuing (never terminated), no registered time limit;
      the info keys above; ``render_fps`` = 2.5; a batched vector env by
      ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / robot.CONTROL_STEP_S}

    def __init__(
        self,
        sim: str = "kinematic",
        render_mode: str | None = None,
        *,
        noise: bool = True,
        actions: str = "discrete",
        width: int = 320,
        height: int = 240,
        camera_name: str | None = None,
        camera_id: int | None = None,
        xml_file: str | None = None,
        dm_seed: int | np.random.SeedSequence | None = None,
    ):
        self.render_mode = check_render_mode(render_mode, self.metadata)
        self.sim, self.noise, self.actions = sim, bool(noise), actions
        self.camera = check_options(sim, actions, camera_name, camera_id, xml_file)
        self._sim_options = {} if xml_file is None else {"model_path": str(xml_file)}
        self._entry = SIMULATORS[sim]
        # The control rate of this simulator (the class's is the robot's, the same number).
        self.metadata = {**self.metadata, "render_fps": 1.0 / self._entry.control_timestep}
        self.width, self.height = int(width), int(height)
        self.observation_space = spaces.Box(-1.0, 1.0, (robot.NUM_JOINTS,), np.float64)
        self.action_space = (
            spaces.Discrete(4)
            if actions == "discrete"
            else spaces.Box(robot.ACTION_MIN, robot.ACTION_MAX, (robot.NUM_JOINTS,), np.float64)
        )
        self._env = None if dm_seed is None else self._make(dm_seed)
        self._figure = None
        self._steps = 0
        self._travelled = 0.0

    def _make(self, seed):
        # MuJoCo is imported only when asked for.
        return make_env(self.sim, seed, noise=self.noise, **self._sim_options)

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
            self._env = self._make(first)
            ts = self._env.reset()
        else:
            ts = self._env.reset(seed=seed)
        self._steps, self._travelled = 0, 0.0
        x, _ = self._entry.pose(self._env)
        return self._obs(ts), step_info(x, 0.0, np.zeros(robot.NUM_JOINTS))

    def step(self, action):
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        if self.actions == "discrete":
            if not self.action_space.contains(np.int64(action) if np.ndim(action) == 0 else action):
                raise ValueError(f"action {action!r} is not in Discrete(4)")
            a = DISCRETE_DIRECTIONS[int(action)]
        else:
            a = robot.validate_action(action)
        pose = self._entry.pose
        _, before = pose(self._env)
        ts = self._env.step(a)
        x, after = pose(self._env)
        reward = float(ts.reward)
        self._steps += 1
        self._travelled += reward
        # Continuing task: never terminated; a dm_env time limit (off here) would truncate.
        info = step_info(x, reward, after - before)
        return self._obs(ts), reward, False, bool(ts.last()), info

    @staticmethod
    def _obs(ts) -> np.ndarray:
        return np.asarray(ts.observation[robot.OBS_KEY], dtype=np.float64).copy()

    def render(self):
        if self.render_mode is None:
            return None
        caption = f"{self.sim} crawler   step {self._steps}\ntravelled {self._travelled:.1f} cm"
        return self._entry.snapshot(self.dm_env, self.width, self.height, caption, self.camera)

    def close(self):
        if self._env is not None:
            self._env.close()
        self._env = None
        self._figure = None


def step_info(x_position: float, reward: float, turn_deg: np.ndarray) -> dict:
    """The info dict of `CrawlerGymEnv` (see its docstring)."""
    return {
        "x_position": float(x_position),
        "x_velocity": reward,
        "turn_deg": np.asarray(turn_deg, dtype=np.float64),
        "reward_forward": reward,
    }


def check_render_mode(render_mode: str | None, metadata: dict) -> str | None:
    if render_mode is not None and render_mode not in metadata["render_modes"]:
        raise ValueError(f"render_mode={render_mode!r} is not None or 'rgb_array'")
    return render_mode


def check_options(
    sim: str, actions: str, camera_name: str | None, camera_id: int | None, xml_file
) -> str | int | None:
    """Validates the constructor's options; returns the camera (a name, an index or None)."""
    if sim not in SIMULATORS:
        raise ValueError(f"sim={sim!r} is not one of {', '.join(SIMULATORS)}")
    if actions not in ACTIONS:
        raise ValueError(f"actions={actions!r} is not one of {', '.join(ACTIONS)}")
    entry = SIMULATORS[sim]
    if camera_name is not None and camera_id is not None:
        raise ValueError("camera_name and camera_id cannot both be given (as in Gymnasium)")
    if (camera_name is not None or camera_id is not None) and not entry.cameras:
        raise ValueError(f"sim={sim!r} has one view: camera_name/camera_id do not apply")
    if camera_name is not None and camera_name not in entry.cameras:
        raise ValueError(f"camera_name={camera_name!r} is not one of {', '.join(entry.cameras)}")
    if camera_id is not None and (
        isinstance(camera_id, bool) or not isinstance(camera_id, (int, np.integer)) or camera_id < 0
    ):
        raise ValueError(f"camera_id={camera_id!r}; expected a camera index >= 0")
    if xml_file is not None and "model_path" not in entry.env_options():
        raise ValueError(f"sim={sim!r} has no model file: xml_file does not apply")
    return camera_name if camera_name is not None else camera_id


def register() -> None:
    """Registers ENV_ID and its batched vector env (`rlsnac.sims.gym_vector_env`) by name
    (idempotent); `import rlsnac` calls it. Imports nothing heavy."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="rlsnac.sims.gym_env:CrawlerGymEnv",
            vector_entry_point="rlsnac.sims.gym_vector_env:CrawlerVectorEnv",
        )

"""The crawler as a Gymnasium environment, over either simulator.

    import gymnasium
    import rlsnac

    gymnasium.register_envs(rlsnac)  # `import rlsnac` registers; this keeps the import used
    env = gymnasium.make("rlsnac/CrawlerMujoco-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    info["x_position"], info["x_velocity"], info["turn_deg"], info["reward_forward"]

    envs = gymnasium.make_vec("rlsnac/CrawlerKinematic-v0", num_envs=8)

The ids (`register`; `import rlsnac` calls it, by name only: no MuJoCo or torch import):

* ``rlsnac/CrawlerKinematic-v0``, ``rlsnac/CrawlerMujoco-v0``: one id per simulator, with
  episodes of `MAX_EPISODE_STEPS` (1,000) control steps (TimeLimit truncation), as
  Gymnasium's MuJoCo envs; what evaluation, recording and logging tools expect.
* ``rlsnac/Crawler-v0``: the continuing task as first registered, unchanged: the simulator
  a kwarg (``sim``, default "kinematic"), no time limit (pass ``max_episode_steps=N``).

Without ``import rlsnac`` (a tool that takes only an id): Gymnasium's module prefix,
``gymnasium.make("rlsnac:rlsnac/CrawlerMujoco-v0")``, imports the package first.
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
(`terminated` is always False). The per-simulator ids end each episode after
`MAX_EPISODE_STEPS` = 1,000 control steps by truncation (`truncated` True, never
`terminated`, so learners bootstrap past it): 1,000 is Gymnasium's MuJoCo
episode length, and the window the package's summaries average the velocity over
(the last 1,000 steps), so an episode's return / 1,000 is that velocity, in
cm/step, comparable with every table in docs/ (400 s of robot time). The
trainer never resets (`rlsnac.learners.sb3`: one continuing episode per trial,
the class without a TimeLimit, so online rewards are those of one uninterrupted
walk, as for RLS-NAC and SGA); `rlsnac/Crawler-v0` keeps that continuing form.
Reset returns the robot to its mid-range start and yields no reward, so
truncation cannot add distance.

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
`render_mode="human"` is refused in one line (no window here and no pygame dependency):
`render_mode="rgb_array"` with Gymnasium's `RecordVideo` films an episode instead.

Options, info and the version history: see `CrawlerGymEnv`'s docstring.

Layer: simulators.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlsnac.core import robot
from rlsnac.sims.registry import SIMULATORS, make_env

#: The continuing id (the simulator a kwarg, no time limit), as first registered.
ENV_ID = "rlsnac/Crawler-v0"
#: One id per simulator that names one (`SimulatorEntry.gym_id`), with a time limit: what
#: tools that take only an id need.
SIM_ENV_IDS = {sim: entry.gym_id for sim, entry in SIMULATORS.items() if entry.gym_id}
#: The per-simulator ids' episode length in control steps (module docstring, "Episodes").
MAX_EPISODE_STEPS = 1000
ACTIONS = ("discrete", "box")
#: Gymnasium MuJoCo env options that have no meaning here -> why (refused by name).
NOT_APPLICABLE = {
    "frame_skip": "a control step is one servo move (a 0.3 s ramp of the target and a 0.1 s "
    "hold), not a repeated action; its duration is fixed",
    "reset_noise_scale": "the start is always the mid-range pose (the noise here is the motor "
    "noise: noise=True/False)",
    "forward_reward_weight": "the reward is the forward displacement alone, unweighted",
    "ctrl_cost_weight": "the reward has no control cost",
    "exclude_current_positions_from_observation": "the observation is the two joint angles; "
    "the body's position is never in it (info['x_position'] has it)",
    "default_camera_config": "the cameras are the model's (camera_name: tracking or fixed)",
    "visual_options": "the MuJoCo frames are dm_control's renders",
    "max_geom": "the MuJoCo frames are dm_control's renders",
}
HUMAN_REFUSED = (
    "render_mode='human' is not offered (no window here, no pygame dependency); use "
    "render_mode='rgb_array': render() returns frames, gymnasium.wrappers.RecordVideo films them"
)
#: Discrete action k -> turn directions (bit i of k set = joint i raises).
DISCRETE_DIRECTIONS = np.array(
    [[1.0 if (k >> i) & 1 else -1.0 for i in range(robot.NUM_JOINTS)] for k in range(4)]
)


def directions_of(action: int) -> np.ndarray:
    """Turn directions (2,) of a discrete action 0..3."""
    return DISCRETE_DIRECTIONS[int(action)].copy()


class CrawlerGymEnv(gym.Env):
    """rlsnac/CrawlerKinematic-v0, rlsnac/CrawlerMujoco-v0 and rlsnac/Crawler-v0: the
    crawling two-link arm (see the module docstring).

    ## Episodes
    Never terminated (a continuing task). The per-simulator ids truncate after
    ``MAX_EPISODE_STEPS`` = 1,000 control steps (400 s of robot time; the window of the
    package's velocity summaries, so return / 1,000 = velocity in cm/step);
    ``rlsnac/Crawler-v0`` has no time limit.

    ## Options (keyword arguments of ``gymnasium.make``)
    Named as Gymnasium's MuJoCo envs name them where the meaning is the same:

    * ``render_mode``: None or "rgb_array" (as Gymnasium's); "human" is refused in one line
      naming "rgb_array" and ``RecordVideo`` (no window, no pygame).
    * ``width``, ``height``: the rendered frame's size in pixels (as Gymnasium's; 320 x 240),
      positive integers.
    * ``camera_name`` / ``camera_id``: the MuJoCo camera to render from, by name (one of
      ``rlsnac.sims.mujoco_camera.CAMERAS``, "tracking" by default) or by index, not both
      (as Gymnasium's). The kinematic sim has one view and refuses them.
    * ``xml_file``: another MJCF crawler model for the MuJoCo sim (as Gymnasium's v5;
      checked like ``rlsnac.sims.mujoco_crawler.load``'s ``model_path``).
    * ``noise``: the *motor* noise eps ~ U[-4, 4] deg on every turn (False: eps = 0); a bool
      (a string such as "false" is refused, not read as true). Not
      Gymnasium's ``reset_noise_scale``, which perturbs the start state: the start here is
      always the mid-range pose, so that option does not apply.
    * ``frame_skip`` does not apply: a control step is one servo move (a 0.3 s ramp of the
      target and a 0.1 s hold), not a repeated action; its duration is fixed. These and
      Gymnasium's other MuJoCo options (``NOT_APPLICABLE``) are refused by name, with why.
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

    A simulator without a ``SimulatorEntry.pose`` (docs/howto-runs.md, "Adding a simulator"):
    ``x_position`` is the sum of the rewards since the reset and ``turn_deg`` the change of
    the observed joint angles.

    ``metadata["render_fps"]`` is the control rate, 1 / the simulator's control step
    (``rlsnac.core.robot.CONTROL_STEP_S`` = 0.4 s: 2.5), so a video of one frame per step
    plays in real time.

    ## Version History
    * v0: the robot of Park, Kim & Kang (2005) on the kinematic model or the MuJoCo model
      (``sim``); Discrete(4) or Box actions, observation Box(-1, 1, (2,), float64), reward
      in cm per control step, continuing (never terminated), no registered time limit;
      the info keys above; ``render_fps`` = 2.5; a batched vector env by
      ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.
    * CrawlerKinematic-v0, CrawlerMujoco-v0: v0 on one simulator each (the id names it; a
      different ``sim`` is refused), with a time limit of 1,000 steps; the vector entry
      point by default in ``make_vec``.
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
        **unknown,
    ):
        check_kwargs(unknown, _OPTIONS)
        self.render_mode = check_render_mode(render_mode, self.metadata)
        check_values(noise=noise, width=width, height=height)
        self.sim, self.noise, self.actions = sim, bool(noise), actions
        self.camera = check_options(sim, actions, camera_name, camera_id, xml_file)
        self._sim_options = {} if xml_file is None else {"model_path": str(xml_file)}
        self._entry = SIMULATORS[sim]
        check_renders(sim, self._entry, self.render_mode)
        # The control rate of this simulator (the class's is the robot's, the same number).
        self.metadata = {**self.metadata, "render_fps": 1.0 / self._entry.control_timestep,
                         "render_modes": render_modes(self._entry)}  # fmt: skip
        self.width, self.height = int(width), int(height)
        self.observation_space = spaces.Box(-1.0, 1.0, (robot.NUM_JOINTS,), np.float64)
        self.action_space = (
            spaces.Discrete(4)
            if actions == "discrete"
            else spaces.Box(robot.ACTION_MIN, robot.ACTION_MAX, (robot.NUM_JOINTS,), np.float64)
        )
        self._env = None if dm_seed is None else self._make(dm_seed)
        self._angles = np.zeros(robot.NUM_JOINTS)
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
        obs = self._obs(ts)
        self._angles = robot.angles_of(obs)  # for a simulator without `pose`
        x = self._entry.pose(self._env)[0] if self._entry.pose is not None else 0.0
        return obs, step_info(x, 0.0, np.zeros(robot.NUM_JOINTS))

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
        if pose is not None:
            _, before = pose(self._env)
        ts = self._env.step(a)
        reward = float(ts.reward)
        self._steps += 1
        self._travelled += reward
        obs = self._obs(ts)
        if pose is not None:
            x, after = pose(self._env)
        else:  # the body's x since the reset, from the rewards; the observed angles' turn
            before, after = self._angles, robot.angles_of(obs)
            x, self._angles = self._travelled, after
        # Continuing task: never terminated; a dm_env time limit (off here) would truncate.
        info = step_info(x, reward, after - before)
        return obs, reward, False, bool(ts.last()), info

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

    # Pickling (spawned vector envs, copy.deepcopy): a dm env with `get_state` (MuJoCo's,
    # whose physics does not pickle its state) is stored as that state and rebuilt from
    # the same options, so the copy continues bit for bit; others pickle as they are.
    def __getstate__(self) -> dict:
        state = {**self.__dict__, "_entry": None, "_figure": None}
        env = state["_env"]
        if env is not None and hasattr(env, "get_state"):
            state["_env"], state["_dm_state"] = None, env.get_state()
        return state

    def __setstate__(self, state: dict) -> None:
        dm_state = state.pop("_dm_state", None)
        self.__dict__.update(state)
        self._entry = SIMULATORS[self.sim]
        if dm_state is not None:
            self._env = self._make(0)  # any seed: the state replaces the noise stream
            self._env.reset()
            self._env.set_state(dm_state)


def step_info(x_position: float, reward: float, turn_deg: np.ndarray) -> dict:
    """The info dict of `CrawlerGymEnv` (see its docstring)."""
    return {
        "x_position": float(x_position),
        "x_velocity": reward,
        "turn_deg": np.asarray(turn_deg, dtype=np.float64),
        "reward_forward": reward,
    }


def check_render_mode(render_mode: str | None, metadata: dict) -> str | None:
    if render_mode == "human":
        raise ValueError(HUMAN_REFUSED)
    if render_mode is not None and render_mode not in metadata["render_modes"]:
        raise ValueError(f"render_mode={render_mode!r} is not None or 'rgb_array'")
    return render_mode


def check_values(**values) -> None:
    """A one-line ValueError naming the value unless `noise` is a bool and the sizes
    (`width`, `height`) are positive integers."""
    for name, value in values.items():
        if name == "noise":
            if not isinstance(value, (bool, np.bool_)):
                why = " (a string is not read as a bool)" if isinstance(value, str) else ""
                raise ValueError(f"noise={value!r} is not True or False{why}")
        elif isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}={value!r}; expected a positive integer (pixels)")


def render_modes(entry, vector_path: str | None = None) -> list[str]:
    """["rgb_array"] for a simulator with a `SimulatorEntry.snapshot` (and, in the vector
    env, a batch of per-trial views: not `vector_path` "batch"), else none."""
    return [] if entry.snapshot is None or vector_path == "batch" else ["rgb_array"]


def check_renders(sim: str, entry, render_mode: str | None) -> None:
    """A one-line ValueError if `render_mode` asks for frames of a simulator without a
    `SimulatorEntry.snapshot`."""
    if render_mode is not None and entry.snapshot is None:
        raise ValueError(
            f"render_mode={render_mode!r}: sim={sim!r} cannot render (its SimulatorEntry "
            "has no snapshot); use render_mode=None"
        )


def check_kwargs(unknown: dict, allowed: tuple[str, ...]) -> None:
    """A one-line TypeError for the first option not in `allowed`: Gymnasium MuJoCo
    options that do not apply here (`NOT_APPLICABLE`) with why, others with the list.

    A TypeError worded as Python's own ("got an unexpected keyword argument 'x'"), as for
    any unknown keyword: clients probe options so (TorchRL's GymEnv passes `frameskip`
    and drops it on that error)."""
    for name, value in unknown.items():
        head = f"got an unexpected keyword argument {name!r} (={value!r})"
        if name in NOT_APPLICABLE:
            raise TypeError(f"{head}: it does not apply here: {NOT_APPLICABLE[name]}")
        raise TypeError(f"{head}; allowed: {', '.join(allowed)}")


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


def id_kwargs(kwargs: dict) -> dict:
    """The constructor's kwargs of a per-simulator id: `id_sim` (its registration's kwarg,
    the simulator the id names) becomes `sim`; a different `sim` from the caller is refused
    in one line naming the id that has it (the id would otherwise build the wrong physics)."""
    kwargs = dict(kwargs)
    id_sim = kwargs.pop("id_sim", None)
    if id_sim is not None:
        sim = kwargs.setdefault("sim", id_sim)
        if sim != id_sim:
            other = SIM_ENV_IDS.get(sim, f"{ENV_ID} with sim={sim!r}")
            raise ValueError(f"sim={sim!r}: {SIM_ENV_IDS[id_sim]} is the {id_sim} crawler; use "
                             f"{other}")  # fmt: skip
    return kwargs


def make_crawler(**kwargs) -> CrawlerGymEnv:
    """The ids' entry point: `CrawlerGymEnv(**kwargs)` (a per-simulator id's `id_sim` as
    its `sim`, `id_kwargs`).

    A function, not the class, so that `gymnasium.make` finds no `render_modes` to
    compare with and hands `render_mode="human"` to the env, which refuses it in one line
    (`HUMAN_REFUSED`); with the class, `make` would wrap `HumanRendering`, which needs
    pygame and fails only at the first reset. `"rgb_array_list"` keeps Gymnasium's meaning.
    """
    kwargs = id_kwargs(kwargs)
    if kwargs.get("render_mode") == "rgb_array_list":
        from gymnasium.wrappers import RenderCollection

        return RenderCollection(CrawlerGymEnv(**{**kwargs, "render_mode": "rgb_array"}))
    return CrawlerGymEnv(**kwargs)


def register() -> None:
    """Registers the ids (`ENV_ID`, `SIM_ENV_IDS`) and their batched vector env
    (`rlsnac.sims.gym_vector_env`) by name (idempotent); `import rlsnac` calls it.
    Imports nothing heavy."""
    ids = {ENV_ID: ({}, None)}
    ids |= {env_id: ({"id_sim": sim}, MAX_EPISODE_STEPS) for sim, env_id in SIM_ENV_IDS.items()}
    for env_id, (kwargs, limit) in ids.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="rlsnac.sims.gym_env:make_crawler",
                vector_entry_point="rlsnac.sims.gym_vector_env:make_vector",
                max_episode_steps=limit,
                kwargs=kwargs,
            )


#: The constructor's options, for the message on an unknown one.
_OPTIONS = ("sim", "render_mode", "noise", "actions", "width", "height", "camera_name",
            "camera_id", "xml_file", "dm_seed", "max_episode_steps (gymnasium.make)")  # fmt: skip

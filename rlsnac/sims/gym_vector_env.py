"""rlsnac/Crawler-v0 as a batched Gymnasium vector env, on the trainer's batch simulators.

    envs = gymnasium.make_vec("rlsnac/Crawler-v0", num_envs=8, sim="mujoco",
                              vectorization_mode="vector_entry_point")
    obs, info = envs.reset(seed=0)                    # obs (8, 2)
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())

`CrawlerVectorEnv` is the id's `vector_entry_point` (`rlsnac.sims.gym_env.register`). It
steps N crawlers per call, as the simulator's `SimulatorEntry.vector_path` says: the
kinematic ones in one compiled call (`KinematicBatch`, "crawler"), the MuJoCo ones in one
loop over N dm_control envs (`MujocoBatch`, "physics"), with no wrapper or per-env
Gymnasium object in between. Any other simulator's batch ("batch", e.g. the one of
docs/howto-runs.md, "Adding a simulator") is stepped by its own `step`; as it cannot reset a
trial, a time limit, a reset without a seed after steps and rendering are refused in one
line, and the info's `x_position` is the rewards' sum since the reset, `turn_deg` the
observed angles' change. Spaces, reward, info keys and options are those of
`rlsnac.sims.gym_env.CrawlerGymEnv`, batched (`batch_space`; info: Gymnasium's vector
layout, each key an (N, ...) array with its "_key" mask).

Seeds. `reset(seed=s)` gives env k the env seed of trial k of a run with seed s,
`trial_seeds(s, N)[k][0]` (`rlsnac.core.seeding`), so env k equals, bit for bit, a single
`CrawlerGymEnv(sim, dm_seed=trial_seeds(s, N)[k][0])` (reset without a seed) and the
trainer's trial k. `reset()` without a seed continues every noise stream; the first reset
without any seed draws one from `np_random`. `dm_seed` seeds at construction, as for the
single env.

Autoreset: next-step (Gymnasium 1.x's default, `metadata["autoreset_mode"]`). After a step
that returned `terminated[k] or truncated[k]`, the next `step` resets env k instead of
stepping it: its action is ignored, its reward is 0, both flags False, and its observation
and info are the reset's. The task never terminates; `max_episode_steps=T` truncates each
episode after T steps (the vector env's own TimeLimit). A MuJoCo `PhysicsFailure` in env k
truncates its episode (reward 0, the last observation kept, `info["physics_failure"]` the
message), so the next step resets it, as the single env does.
`autoreset_mode=AutoresetMode.DISABLED` (what TorchRL's GymWrapper needs): nothing resets
by itself; the caller resets the ended
envs with `reset(options={"reset_mask": mask})` (their noise streams continue), and a step
of an ended env is refused. `self.autoreset_mode` is the mode, as on Gymnasium's own vector
envs. Under next-step autoreset, all kinematic envs are
always in lock-step (same start, same limit, no failures), so an autoreset step resets all
of them together and draws no noise, as the single env's reset does.

Layer: simulators.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rlsnac.core import robot
from rlsnac.core.seeding import trial_seeds
from rlsnac.sims.gym_env import (
    DISCRETE_DIRECTIONS,
    check_kwargs,
    check_options,
    check_render_mode,
    check_renders,
    check_values,
    id_kwargs,
    render_modes,
)
from rlsnac.sims.registry import SIMULATORS

_INFO_KEYS = ("x_position", "x_velocity", "turn_deg", "reward_forward")
#: The constructor's options, for the message on an unknown one.
_OPTIONS = ("num_envs", "sim", "render_mode", "noise", "actions", "width", "height",
            "camera_name", "camera_id", "xml_file", "max_episode_steps", "num_threads",
            "dm_seed")  # fmt: skip


class CrawlerVectorEnv(VectorEnv):
    """N crawlers of one simulator as a `gymnasium.vector.VectorEnv` (module docstring)."""

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 1.0 / robot.CONTROL_STEP_S,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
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
        max_episode_steps: int | None = None,
        num_threads: int | None = None,
        dm_seed: int | np.random.SeedSequence | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **unknown,
    ):
        check_kwargs(unknown, _OPTIONS)
        check_values(noise=noise, width=width, height=height)
        _check_count("num_envs", num_envs, none_ok=False)
        _check_count("max_episode_steps", max_episode_steps)
        _check_count("num_threads", num_threads)
        self.render_mode = check_render_mode(render_mode, self.metadata)
        self.camera = check_options(sim, actions, camera_name, camera_id, xml_file)
        self._entry = SIMULATORS[sim]
        #: How its batch is driven (`SimulatorEntry.vector_path`): "crawler", "physics", "batch".
        self._path = path = self._entry.vector_path
        check_renders(sim, self._entry, self.render_mode)
        _check_path(sim, path, num_threads, max_episode_steps, render_mode)
        # Physics: the envs are split over threads; mj_step releases the GIL, so their
        # physics runs on the cores at once (each env's own data and RNG: the same
        # results for any thread count). Default: one thread per core, at most one per env.
        cores = min(os.cpu_count() or 1, int(num_envs))
        self.num_threads = int(num_threads or cores) if path == "physics" else 1
        self._pool = None
        # As Gymnasium's own vector envs (SyncVectorEnv, AsyncVectorEnv) have it, attribute
        # and metadata key: clients read the attribute (TorchRL's GymWrapper wants DISABLED).
        self.autoreset_mode = _check_autoreset(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.num_envs = int(num_envs)
        self.sim, self.noise, self.actions = sim, bool(noise), actions
        self.width, self.height = int(width), int(height)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.metadata["render_fps"] = 1.0 / self._entry.control_timestep
        self.metadata["render_modes"] = render_modes(self._entry, path)
        self._options = {} if xml_file is None else {"model_path": str(xml_file)}
        self.single_observation_space = spaces.Box(-1.0, 1.0, (robot.NUM_JOINTS,), np.float64)
        self.single_action_space = (
            spaces.Discrete(4)
            if actions == "discrete"
            else spaces.Box(robot.ACTION_MIN, robot.ACTION_MAX, (robot.NUM_JOINTS,), np.float64)
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._pristine = False  # "batch": the batch is as built, not stepped yet
        self._batch = None if dm_seed is None else self._make(dm_seed)
        self._steps = np.zeros(n, dtype=np.int64)  # steps in the current episode
        self._done = np.zeros(n, dtype=bool)  # ended last step: reset at the next
        self._travelled = np.zeros(n)
        self._failures: list[str | None] = [None] * n
        self._failed = False  # some entry of _failures is set
        self._true = np.ones(n, dtype=bool)

    # --- construction -------------------------------------------------------------------
    def _make(self, seed: int | np.random.SeedSequence):
        seeds = [env_seed for env_seed, _ in trial_seeds(seed, self.num_envs)]
        batch = self._entry.make_batch(seeds, noise=self.noise, **self._options)
        self._pristine = True
        if self._path == "physics":
            # Live views of each env's activations (the servo targets, rad) and their
            # indices in joint order.
            self._act = [
                (env.physics.data.ptr.act, tuple(int(i) for i in _act_addresses(env.physics)))
                for env in batch.envs
            ]
        return batch

    @property
    def batch(self):
        """The batch simulator (after the first reset): `KinematicBatch`, `MujocoBatch` or
        another simulator's (`SimulatorEntry.make_batch`)."""
        if self._batch is None:
            raise RuntimeError("call reset() first")
        return self._batch

    # --- the Gymnasium API --------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        mask = None if not options or options.get("reset_mask") is None else options["reset_mask"]
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"reset_mask {mask!r} is not ({self.num_envs},) booleans")
            if not mask.all():
                return self._reset_some(mask, seed)
        super().reset(seed=seed)
        built = seed is not None or self._batch is None
        if built:
            first = seed if seed is not None else int(self.np_random.integers(2**63))
            self._batch = self._make(first)
        self._reset_envs(np.ones(self.num_envs, dtype=bool), fresh=built)
        self._steps[:] = 0
        self._done[:] = False
        self._travelled[:] = 0.0
        zero = np.zeros(self.num_envs)
        return self._observe(), self._info(zero, np.zeros((self.num_envs, robot.NUM_JOINTS)))

    def _reset_some(self, mask: np.ndarray, seed: int | None):
        """reset(options={"reset_mask": mask}): the envs in `mask` back to the start, their
        noise streams continuing (Gymnasium's partial reset, for autoreset DISABLED)."""
        if seed is not None:
            raise ValueError("reset(seed=...) re-seeds every env: not with a partial reset_mask")
        if self._batch is None:
            raise RuntimeError("call reset() without a reset_mask first")
        self._reset_envs(mask)
        self._steps[mask], self._done[mask], self._travelled[mask] = 0, False, 0.0
        zero = np.zeros(self.num_envs)
        return self._observe(), self._info(zero, np.zeros((self.num_envs, robot.NUM_JOINTS)))

    def step(self, actions):
        if self._batch is None:
            raise RuntimeError("call reset() before step()")
        directions = self._directions(actions)
        n = self.num_envs
        if self.autoreset_mode is AutoresetMode.DISABLED and self._done.any():
            raise RuntimeError(
                f"envs {np.flatnonzero(self._done).tolist()} ended at the last step; with "
                "autoreset_mode DISABLED, reset them first: reset(options={'reset_mask': mask})"
            )
        resetting = self._done.copy()
        truncated = np.zeros(n, dtype=bool)
        if self._path == "crawler":
            rewards, turn = self._step_kinematic(directions, resetting)
        elif self._path == "physics":
            rewards, turn = self._step_mujoco(directions, resetting, truncated)
        else:
            rewards, turn = self._step_batch(directions)
        self._steps += 1
        self._steps[resetting] = 0
        self._travelled += rewards
        self._travelled[resetting] = 0.0
        if self.max_episode_steps is not None:
            truncated |= self._steps >= self.max_episode_steps
        truncated[resetting] = False
        terminated = np.zeros(n, dtype=bool)  # a continuing task
        self._done = truncated.copy()
        info = self._info(rewards, turn)
        if self._failed:
            failed = np.array([f is not None for f in self._failures])
            info["physics_failure"] = np.array(self._failures, dtype=object)
            info["_physics_failure"] = failed
            self._failures = [None] * n
            self._failed = False
        return self._observe(), rewards, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        snap, batch = self._entry.snapshot, self.batch
        frames = []
        for k in range(self.num_envs):
            caption = (
                f"{self.sim} crawler {k}   step {self._steps[k]}\n"
                f"travelled {self._travelled[k]:.1f} cm"
            )
            # (A "batch" simulator's render_mode was refused: it has no per-trial view.)
            env = batch.envs[k] if self._path == "physics" else _KinematicView(batch.crawler, k)
            frames.append(snap(env, self.width, self.height, caption, self.camera))
        return tuple(frames)

    def close_extras(self, **kwargs) -> None:
        del kwargs
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._batch is not None and self._path == "physics":
            for env in self._batch.envs:
                env.close()
        self._batch = None

    # --- the simulators -----------------------------------------------------------------
    def _reset_envs(self, mask: np.ndarray, fresh: bool = False) -> None:
        """Resets the envs in `mask` to the start pose; their noise streams continue."""
        batch = self._batch
        if self._path == "batch":
            if not self._pristine:
                raise ValueError(
                    f"sim={self.sim!r}: its batch cannot reset a trial (it offers step and "
                    "observe only); reset(seed=...) builds a new one"
                )
            return  # as built: every trial at the start
        if self._path == "crawler":
            crawler = batch.crawler
            crawler.angles_deg[mask] = robot.JOINT_HOME_DEG
            crawler.body_x_cm[mask] = 0.0
            return
        for k in np.flatnonzero(mask):
            if fresh and batch.alive[k]:
                continue  # MujocoBatch reset it when it was built
            ts = batch.envs[k].reset()
            batch._obs[k] = ts.observation[robot.OBS_KEY]
            batch.alive[k] = True

    def _step_kinematic(self, directions: np.ndarray, resetting: np.ndarray):
        n = self.num_envs
        if resetting.all():
            self._reset_envs(resetting)
            return np.zeros(n), np.zeros((n, robot.NUM_JOINTS))
        if resetting.any():  # cannot happen: see the module docstring
            raise RuntimeError("kinematic envs out of lock-step; please report this")
        crawler = self._batch.crawler
        before = crawler.angles_deg
        rewards = self._batch.step(directions, int(self._steps[0]))
        return rewards, crawler.angles_deg - before

    def _step_batch(self, directions: np.ndarray):
        """One `step` of a "batch" simulator's N trials; the turn is the observed angles'."""
        batch = self._batch
        self._pristine = False
        before = robot.angles_of(batch.observe())
        rewards = batch.step(directions, int(self._steps[0]))
        if not batch.alive.all():
            raise RuntimeError(
                f"sim={self.sim!r}: trial(s) {np.flatnonzero(~batch.alive).tolist()} stopped "
                f"({batch.events}); a vector env of its batch cannot reset them"
            )
        return np.asarray(rewards, dtype=np.float64), robot.angles_of(batch.observe()) - before

    def _step_mujoco(self, directions: np.ndarray, resetting: np.ndarray, truncated: np.ndarray):
        n, threads = self.num_envs, self.num_threads
        rewards = np.zeros(n)
        turn = np.zeros((n, robot.NUM_JOINTS))
        out = (directions, resetting, truncated, rewards, turn)
        if threads == 1:
            self._step_mujoco_envs(range(n), *out)
            return rewards, turn
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(threads, thread_name_prefix="crawler-vector")
        chunks = [range(k * n // threads, (k + 1) * n // threads) for k in range(threads)]
        for job in [self._pool.submit(self._step_mujoco_envs, c, *out) for c in chunks]:
            job.result()  # re-raises what went wrong in a thread
        return rewards, turn

    def _step_mujoco_envs(self, envs: range, directions, resetting, truncated, rewards, turn):
        """One control step of the MuJoCo envs `envs`, into their rows of the outputs."""
        batch = self._batch
        obs, failure, advance, degrees = batch._obs, batch._failure, batch.advance, math.degrees
        for k in envs:
            if resetting[k]:
                ts = batch.envs[k].reset()
                obs[k] = ts.observation[robot.OBS_KEY]
                batch.alive[k] = True
                continue
            act, (i0, i1) = self._act[k]
            # The servo targets in degrees, as `Physics.joint_targets_deg` (bit for bit:
            # math.degrees and np.rad2deg are the same product; tested).
            b0, b1 = degrees(act.item(i0)), degrees(act.item(i1))
            try:
                rewards[k] = advance(k, directions[k])
            except failure as err:  # the episode ends; the next step resets this env
                batch.alive[k] = False
                truncated[k] = True
                self._failures[k] = str(err)
                self._failed = True
                continue
            turn[k] = (degrees(act.item(i0)) - b0, degrees(act.item(i1)) - b1)

    def _observe(self) -> np.ndarray:
        return self._batch.observe()

    def _positions(self) -> np.ndarray:
        if self._path == "batch":
            return self._travelled.copy()  # the body's x since the reset, from the rewards
        if self._path == "crawler":
            return self._batch.crawler.body_x_cm.copy()
        return np.array([env.physics._body_x_fast() * 100.0 for env in self._batch.envs])

    def _info(self, rewards: np.ndarray, turn: np.ndarray) -> dict:
        values = (self._positions(), rewards, turn, rewards.copy())
        info: dict[str, np.ndarray] = {}
        for key, value in zip(_INFO_KEYS, values, strict=True):
            info[key] = value
            info["_" + key] = self._true.copy()
        return info

    def _directions(self, actions) -> np.ndarray:
        """The turn directions (N, 2) of -1/+1 of a batch of actions (validated)."""
        a = np.asarray(actions)
        n = self.num_envs
        if self.actions == "discrete":
            if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
                raise ValueError(
                    f"actions {actions!r} are not in MultiDiscrete([4] * {n}): expected "
                    f"({n},) integers in 0..3"
                )
            if a.min() < 0 or a.max() > 3:
                raise ValueError(f"actions {actions!r} have entries outside 0..3")
            return DISCRETE_DIRECTIONS[a]
        if a.dtype == np.bool_ or not (
            np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)
        ):
            raise ValueError(f"actions have dtype {a.dtype}; expected numbers in [-1, 1]")
        if a.shape != (n, robot.NUM_JOINTS):
            raise ValueError(f"actions have shape {a.shape}; expected ({n}, 2) in [-1, 1]")
        a = a.astype(np.float64)
        bad = ~((a >= robot.ACTION_MIN) & (a <= robot.ACTION_MAX))
        if bad.any():
            raise ValueError(f"actions have entries {a[bad].tolist()} outside [-1, 1]")
        return np.where(a >= 0.0, 1.0, -1.0)


def make_vector(**kwargs) -> CrawlerVectorEnv:
    """The ids' vector entry point: `CrawlerVectorEnv(**kwargs)`, a per-simulator id's
    `id_sim` as its `sim` (`rlsnac.sims.gym_env.id_kwargs`)."""
    return CrawlerVectorEnv(**id_kwargs(kwargs))


def _check_path(sim: str, path: str, num_threads, max_episode_steps, render_mode) -> None:
    """One-line ValueErrors for the options its `vector_path` cannot serve."""
    if path not in ("crawler", "physics", "batch"):
        raise ValueError(f"sim={sim!r}: vector_path={path!r} is not crawler, physics or batch")
    if path != "physics" and num_threads not in (None, 1):
        how = "one compiled call" if SIMULATORS[sim].compiled_loop else "one call"
        threaded = [name for name, e in SIMULATORS.items() if e.vector_path == "physics"]
        raise ValueError(
            f"num_threads={num_threads}: the {sim} crawlers step in {how}; "
            f"num_threads applies to sim={' or '.join(map(repr, threaded))}"
        )
    if path == "batch" and max_episode_steps is not None:
        raise ValueError(
            f"max_episode_steps={max_episode_steps}: sim={sim!r}: its batch cannot reset a "
            "trial (it offers step and observe only), so its episodes cannot end; leave it None"
        )
    if path == "batch" and render_mode is not None:
        raise ValueError(
            f"render_mode={render_mode!r}: sim={sim!r}: its batch has no env per trial to "
            "render; use render_mode=None"
        )


def _check_autoreset(mode) -> AutoresetMode:
    """NEXT_STEP (Gymnasium's default) or DISABLED (the caller resets with a reset_mask)."""
    allowed = (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED)
    try:
        checked = AutoresetMode(mode)
    except ValueError:
        checked = None
    if checked not in allowed:
        raise ValueError(
            f"autoreset_mode={mode!r} is not one of {', '.join(str(m) for m in allowed)}"
        )
    return checked


def _check_count(name: str, value, none_ok: bool = True) -> None:
    """A ValueError naming `value` unless it is a positive integer (or None, if allowed)."""
    if value is None and none_ok:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        expected = "a positive integer or None" if none_ok else "a positive integer"
        raise ValueError(f"{name}={value!r}; expected {expected}")


def _act_addresses(physics) -> np.ndarray:
    """Indices into data.act of the arm servos' targets, in joint order."""
    model = physics.model
    return np.array(
        [model.actuator_actadr[model.name2id(name, "actuator")] for name in robot.JOINT_NAMES],
        dtype=np.intp,
    )


class _KinematicView:
    """Trial k of a `KinematicCrawler`, shaped like `KinematicEnv` for the stick figure."""

    def __init__(self, crawler, k: int):
        self.angles_deg = crawler.angles_deg[k].copy()
        self.body_x_cm = float(crawler.body_x_cm[k])

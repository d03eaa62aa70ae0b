"""MuJoCo crawler domain (dm_control), shaped like `dm_control.suite.acrobot`.

The robot of `rlsnac.core.robot` (geometry, ranges, step sizes) with simulated dynamics and
contacts: a low-friction floor and a high-friction tip that grips it, so moving the arm
drags the body. Model: ``models/crawler.xml``.

Conventions and units (beyond `rlsnac.core.robot`'s)
* The torso can slide in x and z and pitch about its bottom-rear edge (it tilts nose-up
  when the tip presses on the floor); `Physics.body_x` is that corner's x, in metres.
* Joint angles in degrees at this module's interface (radians inside MuJoCo); the MJCF
  hinges turn about -y, so positive is up / counter-clockwise as in `rlsnac.core.robot`.
* Observation ``joint_angles``: the *measured* joint angles normalized as
  `rlsnac.core.robot.normalize_angles` does (the hot path repeats its formula in float arithmetic;
  tested bit-identical) and clipped to [-1, 1], float64 (2,). The clip only removes the servo's
  small excursions past a limit (< 1 deg, i.e. < 0.05 in normalized units; tested). At
  home the arm's weight sags the shoulder ~0.12 deg below mid-range, so s_0 is within 0.01 of
  [0, 0, 1], not exactly equal to it.
* Reward: forward displacement of `body_x` during the control step, in centimetres.
* Continuing task: no termination; episodes end only at ``time_limit`` (default: never).

Actuation (one control step = one `CrawlerEnv.step`)
Each joint has an ``intvelocity`` servo: its activation is the joint *target*, it integrates
``ctrl`` (rad/s) and MuJoCo clips it to the joint range (``actlimited`` + ``inheritrange``).
A control step moves each target by ``a_i (12 deg + eps_i)``, ``eps_i ~ U[-4, 4] deg`` drawn
from the task's own random state, ``task.random`` (``eps = 0`` with ``noise=False``), clipped
to the range: at constant speed over `RAMP_TIME` (ctrl = turn / RAMP_TIME), then it holds for
`HOLD_TIME` (ctrl = 0) so the joint settles on its target. That is two C-level ``mj_step``
runs with constant ctrl (60 + 20 substeps of 5 ms); no Python runs per substep. The target is
moved smoothly because a sudden 12 deg set-point jump makes the tip skate.

Randomness: eps comes from ``task.random`` in blocks drawn ahead; replacing or re-seeding it
(as converters do on ``reset(seed=s)``) takes effect deterministically (`rlsnac.sims.task_random`);
``env.reset(seed=s)`` assigns ``RandomState(MT19937(SeedSequence(s)))``.

Failures
After every control step (and the settling in ``reset``) the MuJoCo warning counters (every
`mujoco.mjtWarning`) and the simulation clock are checked. A new warning, or a clock that did
not advance by exactly the substeps run (MuJoCo silently resets the state on bad
qpos/qvel/qacc), raises `PhysicsFailure` naming the warning and the sim time, so a reset is
never reported as motion. `PhysicsFailure` is a `RuntimeError` (and a
`dm_control.rl.control.PhysicsError`); catch ``rlsnac.sims.mujoco_crawler.PhysicsFailure``.
The step's reward and observation are lost; the env's next ``step`` starts a new episode (a FIRST
TimeStep), or call ``reset()``.

Model parameters (timestep, integrator, gains, masses, friction) and the reasons for them
are commented in ``models/crawler.xml``.
"""

from __future__ import annotations

import collections
import math
import os
from collections.abc import Sequence
from pathlib import Path

import dm_env
import numpy as np
from dm_env import specs

from rlsnac.core import robot
from rlsnac.sims.task_random import BlockDrawnRandom


class MujocoImportError(ImportError):
    """MuJoCo or dm_control cannot be imported (most often: a GL backend that does not work)."""


try:
    # `import mujoco` already loads the OpenGL backend named by MUJOCO_GL, so a backend
    # that is not installed breaks every use of MuJoCo, not only rendering.
    import mujoco as mj
    from dm_control import mujoco
    from dm_control.rl import control
    from dm_control.suite import base
except Exception as _err:  # AttributeError/ImportError/OSError from PyOpenGL or MuJoCo
    _backend = os.environ.get("MUJOCO_GL", "(unset)")
    raise MujocoImportError(
        f"cannot import MuJoCo/dm_control with MUJOCO_GL={_backend} "
        f"({type(_err).__name__}: {str(_err).splitlines()[0] if str(_err) else ''}); "
        f"tried MUJOCO_GL={_backend}. Use MUJOCO_GL=egl (headless, needs libEGL, e.g. Mesa), "
        "or another backend that works on this machine"
    ) from _err

# After the guarded MuJoCo import; MODEL_PATH is this module's too.
from rlsnac.sims.mujoco_model import (  # noqa: E402
    FLOOR,
    HOME,
    MODEL_PATH,
    ROOT_X,
    TIP,
    compiled_model,
    model_problem,
)

#: Seconds over which a control step moves the joint targets, then holds them.
RAMP_TIME = robot.RAMP_TIME_S
HOLD_TIME = robot.HOLD_TIME_S
#: Seconds of simulated time per control step.
CONTROL_TIMESTEP = RAMP_TIME + HOLD_TIME
#: Seconds the robot settles at the home keyframe when an episode starts.
SETTLE_TIME = 0.5

#: A gait that crawls in this model, as (a_shoulder, a_elbow) per control step: the tip
#: reaches forward and down (3 x (-, +)), drags the body while the elbow folds with the
#: shoulder pressed down (5 x (-, -)), lifts (+, -) and swings back (2 x (+, +)). The
#: project's reference gait, unchanged: it moves the body ~1.6-1.7 cm per control step in this
#: model, with or without eps (tested: >= 1 cm, tip slip <= 3 % of the travel).
CRAWL_GAIT: list[tuple[int, int]] = [(-1, -1)] * 5 + [(1, -1)] + [(1, 1)] * 2 + [(-1, 1)] * 3

_JOINTS = list(robot.JOINT_NAMES)
_OBS_KEY = robot.OBS_KEY
_TURN_BLOCK = 256
_TimeStep, _MID, _LAST = dm_env.TimeStep, dm_env.StepType.MID, dm_env.StepType.LAST
_WARNING_NAMES = [
    name
    for name, _ in sorted(mj.mjtWarning.__members__.items(), key=lambda kv: int(kv[1]))
    if name != "mjNWARNING"
]


class PhysicsFailure(control.PhysicsError):
    """The simulation went invalid (a MuJoCo warning, e.g. bad accelerations).

    A `RuntimeError`. The control step's result is discarded; the env's next `step` starts
    a new episode (as after ``reset()``).
    """


class Physics(mujoco.Physics):
    """Physics with named accessors for the crawler."""

    def _reload_from_data(self, data) -> None:
        super()._reload_from_data(data)
        # Ids resolved once by name for the per-step hot path (no index hard-coded).
        model = self.model
        self._tip_id = model.name2id(TIP, "geom")
        self._floor_id = model.name2id(FLOOR, "geom")
        self._arm_qadr = np.array(
            [model.jnt_qposadr[model.name2id(n, "joint")] for n in _JOINTS], dtype=np.intp
        )
        self._root_x_qadr = int(model.jnt_qposadr[model.name2id(ROOT_X, "joint")])
        # (qpos address, lower limit deg, span deg) per arm joint, as robot.normalize_angles.
        span = robot.JOINT_UPPER_DEG - robot.JOINT_LOWER_DEG
        self._obs_terms = tuple(
            (int(adr), float(lo), float(sp))
            for adr, lo, sp in zip(self._arm_qadr, robot.JOINT_LOWER_DEG, span, strict=True)
        )
        self._warning_numbers = self.data.warning.number  # a live view of the counters
        # Counters already reported in a PhysicsFailure (mj_resetData zeroes all), also as
        # bytes: comparing bytes is cheaper per control step than numpy's any()
        # (docs/history.md).
        self._warnings_reported = np.zeros_like(self._warning_numbers)
        self._reported_bytes = self._warnings_reported.tobytes()
        # The raw mujoco structs and live views of their arrays (refreshed on every reload).
        self._raw_model, self._raw_data = model.ptr, self.data.ptr
        self._ctrl = self.data.ptr.ctrl
        self._timestep = float(model.opt.timestep)
        self._qpos = self.data.ptr.qpos

    # Hot-path twins of `joint_angles_deg` / `body_x` / the observation, via ids resolved by
    # name at load and plain float arithmetic: right after a long C loop every numpy call is
    # cache-cold, and dm_control's named indexing is dearer still (docs/history.md).
    # Tested bit-identical to the named accessors and to `robot.normalize_angles`.
    def _arm_angles_deg_fast(self) -> np.ndarray:
        return np.rad2deg(self._qpos[self._arm_qadr])

    def _body_x_fast(self) -> float:
        return self._qpos.item(self._root_x_qadr)

    def _observation_fast(self) -> np.ndarray:
        """`robot.normalize_angles(joint_angles_deg())` clipped to [-1, 1], (2,)."""
        qpos = self._qpos
        (i0, lo0, span0), (i1, lo1, span1) = self._obs_terms
        x0 = robot.normalized_angle(math.degrees(qpos.item(i0)), lo0, span0)
        x1 = robot.normalized_angle(math.degrees(qpos.item(i1)), lo1, span1)
        # Clip the servo's small excursions past a limit (< 1 deg; tested).
        return np.array((min(max(x0, -1.0), 1.0), min(max(x1, -1.0), 1.0)))

    # --- accessors -------------------------------------------------------------------
    def joint_angles_deg(self) -> np.ndarray:
        """Measured [shoulder, elbow] angles, degrees, (2,)."""
        return np.rad2deg(self.named.data.qpos[_JOINTS])

    def joint_targets_deg(self) -> np.ndarray:
        """The servos' current targets (activations) [shoulder, elbow], degrees, (2,)."""
        return np.rad2deg(self.named.data.act[_JOINTS])

    def body_x(self) -> float:
        """x of the torso frame (the body's bottom-rear corner), metres."""
        return self.named.data.qpos[ROOT_X].item()

    def body_pitch_deg(self) -> float:
        """Body pitch, degrees, positive = nose up."""
        return float(np.rad2deg(self.named.data.qpos["root_pitch"].item()))

    def tip_position(self) -> np.ndarray:
        """World position of the tip sphere's centre, metres, (3,)."""
        return self.named.data.geom_xpos[TIP].copy()

    def tip_radius(self) -> float:
        """Radius of the tip sphere, metres."""
        return float(self.named.model.geom_size[TIP, 0])

    def tip_in_contact(self) -> bool:
        """Whether the tip touches the floor (in the last computed contact list)."""
        contact = self.data.contact
        tip, floor = self._tip_id, self._floor_id
        g1, g2 = contact.geom1, contact.geom2
        return bool(np.any(((g1 == tip) & (g2 == floor)) | ((g1 == floor) & (g2 == tip))))

    def tip_contact_point_velocity(self) -> np.ndarray:
        """Horizontal (x, y) velocity of the tip sphere's lowest point, m/s, (2,).

        v_centre + omega x (-r z): zero while the tip grips the floor without slipping.
        """
        linear, angular = self.data.object_velocity(TIP, "geom", local_frame=False)
        point = linear + np.cross(angular, [0.0, 0.0, -self.tip_radius()])
        return point[:2].copy()

    def warning_counts(self) -> dict[str, int]:
        """MuJoCo warning counters by name (mjWARN_...)."""
        return {name: int(n) for name, n in zip(_WARNING_NAMES, self._warning_numbers, strict=True)}

    def get_sim_state(self) -> np.ndarray:
        """The full integration state (mjSTATE_INTEGRATION: time, qpos, qvel, act, warm start,
        ctrl, ...), enough to continue bit for bit after `set_sim_state`."""
        m, d = self._raw_model, self._raw_data
        spec_ = mj.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mj.mj_stateSize(m, spec_))
        mj.mj_getState(m, d, state, spec_)
        return state

    def set_sim_state(self, state: np.ndarray) -> None:
        m, d = self._raw_model, self._raw_data
        spec_ = mj.mjtState.mjSTATE_INTEGRATION
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (mj.mj_stateSize(m, spec_),):
            raise ValueError(
                f"sim state has shape {state.shape}; this model needs "
                f"({mj.mj_stateSize(m, spec_)},)"
            )
        mj.mj_setState(m, d, state, spec_)
        mj.mj_forward(m, d)  # step_segments assumes mj_step1 was done for this state

    # --- stepping ----------------------------------------------------------------------
    def reset_to_home(self, settle_steps: int) -> None:
        """Home keyframe, ctrl = 0, then `settle_steps` substeps so the body rests on the floor.

        The clock is set back to 0 afterwards.
        """
        m, d = self.model.ptr, self.data.ptr
        mj.mj_resetDataKeyframe(m, d, self.model.name2id(HOME, "key"))
        self._warnings_reported[:] = 0  # the reset zeroed MuJoCo's counters
        self._reported_bytes = self._warnings_reported.tobytes()
        d.ctrl[:] = 0.0
        mj.mj_forward(m, d)  # step_segments assumes mj_step1 was done for this state
        self.step_segments(
            np.zeros((1, self.model.nu)), (settle_steps,), what="settling at the home keyframe"
        )
        d.time = 0.0
        mj.mj_forward(m, d)

    def step_segments(
        self, ctrls: np.ndarray, counts: Sequence[int], what: str = "a control step"
    ) -> None:
        """Runs segment k for counts[k] substeps with ctrl = ctrls[k], then checks for failure.

        Keeps dm_control's "legacy step" invariant (mj_step1 already done for the current
        state, as after `forward`), so every derived quantity (contacts, xpos, ...) matches
        the final state, at the cost of exactly sum(counts) substeps.
        Raises `PhysicsFailure` on any new MuJoCo warning or a clock that did not advance.
        """
        m, d, ctrl = self._raw_model, self._raw_data, self._ctrl
        t0 = d.time
        ctrl[:] = ctrls[0]
        mj.mj_step2(m, d)  # completes the substep whose mj_step1 is already done
        if counts[0] > 1:
            mj.mj_step(m, d, counts[0] - 1)
        for k in range(1, len(counts)):
            ctrl[:] = ctrls[k]
            mj.mj_step(m, d, counts[k])
        mj.mj_step1(m, d)  # positions, velocities, contacts of the final state
        # Fast test: a warning counter changed, or the clock did not advance by exactly the
        # substeps run (MuJoCo's automatic reset sets it back to 0).
        expected = t0 + sum(counts) * self._timestep
        if self._warning_numbers.tobytes() != self._reported_bytes or abs(
            d.time - expected
        ) > 1e-9 * (1.0 + expected):
            self._check_failure(what, t0, expected)

    def _check_failure(self, what: str, t0: float, expected: float) -> None:
        """Raises PhysicsFailure for warnings newer than the last failure or a clock jump."""
        d = self.data.ptr
        new = self._warning_numbers > self._warnings_reported
        clock_ok = abs(d.time - expected) <= 1e-9 * (1.0 + abs(expected))
        if not new.any() and clock_ok:
            return
        if new.any():
            counts = self._warning_numbers - self._warnings_reported
            parts = [
                f"{_WARNING_NAMES[i]} (x{int(counts[i])}, info {int(d.warning[i].lastinfo)})"
                for i in np.flatnonzero(new)
            ]
            cause = "MuJoCo warning " + ", ".join(parts)
        else:
            cause = f"simulation clock at {d.time:.6g} s instead of {expected:.6g} s"
        np.copyto(self._warnings_reported, self._warning_numbers)
        self._reported_bytes = self._warnings_reported.tobytes()
        raise PhysicsFailure(
            f"physics failure in {what} from t={t0:.4f} s to t={expected:.4f} s: {cause}; "
            "MuJoCo may have reset the state, so this step's result is void; call reset()"
        )


class CrawlerTask(BlockDrawnRandom, base.Task):
    """Move forward: reward = forward displacement of the body per control step, in cm.

    The motor noise comes from ``task.random`` in blocks; replacing or re-seeding it follows
    dm_control's convention deterministically (`rlsnac.sims.task_random`).
    """

    def __init__(self, random: np.random.RandomState, noise: bool = True) -> None:
        """`random` draws the motor noise eps; `noise=False` sets eps = 0."""
        if not isinstance(random, np.random.RandomState):
            raise ValueError(f"random must be a numpy RandomState, got {type(random).__name__}")
        # Its `self._random = random` sets `_turn_rates`, the ramp ctrl of turns drawn ahead.
        super().__init__(random=random)
        self._noise = bool(noise)
        self._x_before = 0.0
        # ctrl (rad/s) of the ramp and of the hold, (2, 2); the ramp row is set per step.
        self._ctrls = np.zeros((2, robot.NUM_JOINTS))
        self._ramp_ctrl = self._ctrls[0]
        self._phase_steps: tuple[int, int] = (0, 0)
        self._settle_steps = 0
        self._rate_per_deg = 0.0  # ramp ctrl (rad/s) per degree of turn; set by `configure`

    @property
    def noise(self) -> bool:
        return self._noise

    def reseed(self, seed: int | np.random.SeedSequence) -> None:
        """A fresh noise stream from `seed` (an int >= 0 or a SeedSequence)."""
        self._random = np.random.RandomState(np.random.MT19937(robot.as_seed_sequence(seed)))

    def _drop_queued(self) -> None:
        """Drops the turns drawn ahead from the stream (`BlockDrawnRandom`)."""
        self._turn_rates = np.empty((0, robot.NUM_JOINTS))
        self._turn_i = 0

    def _refill_turns(self) -> None:
        """Draws the next `_TURN_BLOCK` turns 12 deg + eps and stores their ramp ctrl, rad/s.

        A block of eps is exactly the concatenation of single (2,) draws (RandomState.uniform
        uses the MT19937 words in order; tested), so blocks are a speed measure only.
        """
        if self._noise:
            eps = self._random.uniform(
                -robot.NOISE_DEG, robot.NOISE_DEG, (_TURN_BLOCK, robot.NUM_JOINTS)
            )
        else:
            eps = np.zeros((_TURN_BLOCK, robot.NUM_JOINTS))
        self._turn_rates = (robot.STEP_DEG + eps) * self._rate_per_deg
        self._turn_i = 0
        self._mark_drawn()

    def get_state(self) -> dict:
        """The noise stream and the step's bookkeeping, to continue bit for bit."""
        return {
            "random": self._random.get_state(legacy=False),
            "turn_rates": self._turn_rates.copy(),
            "turn_i": self._turn_i,
            "x_before": self._x_before,
        }

    def set_state(self, state: dict) -> None:
        self._random.set_state(state["random"])
        self._turn_rates = np.array(state["turn_rates"], dtype=np.float64)
        self._turn_i = int(state["turn_i"])
        self._x_before = float(state["x_before"])
        self._mark_drawn(queued=len(self._turn_rates) > 0)  # the restored stream's turns

    def configure(self, timestep: float) -> None:
        """Substep counts of the ramp, the hold and the settling for the model's timestep."""
        times = (RAMP_TIME, HOLD_TIME, SETTLE_TIME)
        counts = [round(t / timestep) for t in times]
        if any(n < 1 or abs(n * timestep - t) > 1e-9 for n, t in zip(counts, times, strict=True)):
            raise ValueError(
                f"timestep {timestep} s does not divide the ramp {RAMP_TIME} s, the hold "
                f"{HOLD_TIME} s and the settling {SETTLE_TIME} s into whole substeps"
            )
        ramp, hold, self._settle_steps = counts
        self._phase_steps = (ramp, hold)
        # act integrates ctrl (act += dt ctrl per substep): ctrl = turn / (ramp dt) moves the
        # target by exactly the turn over the ramp, then 0 holds it.
        self._rate_per_deg = float(np.deg2rad(1.0)) / (ramp * timestep)
        self._flush_turns()

    @property
    def substeps(self) -> int:
        """MuJoCo substeps per control step."""
        return int(sum(self._phase_steps))

    @property
    def phase_ctrls(self) -> np.ndarray:
        """ctrl (rad/s) of the ramp and the hold of the current control step, (2, 2)."""
        return self._ctrls

    @property
    def phase_steps(self) -> tuple[int, int]:
        """Substeps of the ramp and of the hold."""
        return self._phase_steps

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """Any (2,) float64 in [-1, 1]; the sign of each entry is its joint's direction."""
        del physics
        return robot.action_spec()

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        del physics
        return robot.observation_spec()

    def initialize_episode(self, physics: Physics) -> None:
        """Home keyframe (mid-range joint targets, s_0 ~ [0, 0, 1]), settled on the floor."""
        self.flush_if_reseeded()  # `task.random.seed(s)` since the last draw: a new block
        physics.reset_to_home(self._settle_steps)
        self._x_before = physics.body_x()
        super().initialize_episode(physics)

    def before_step(self, action: object, physics: Physics) -> None:
        """Validates `action`, draws eps, and sets the ramp that moves the targets."""
        a = _validate_action(action)
        i = self._turn_i
        if i >= len(self._turn_rates):
            self._refill_turns()
            i = 0
        self._turn_i = i + 1
        # Ramp ctrl = a_i (12 deg + eps_i) / RAMP_TIME, in rad/s.
        np.multiply(a, self._turn_rates[i], out=self._ramp_ctrl)
        self._x_before = physics._body_x_fast()

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        # = clip(robot.normalize_angles(physics.joint_angles_deg()), -1, 1), bit for bit.
        return collections.OrderedDict([(_OBS_KEY, physics._observation_fast())])

    def get_reward(self, physics: Physics) -> float:
        return (physics._body_x_fast() - self._x_before) * 100.0

    def get_termination(self, physics: Physics) -> None:
        del physics
        return None


class CrawlerEnv(control.Environment):
    """A dm_control Environment whose `step` is one control step of the crawler."""

    def __init__(
        self, physics: Physics, task: CrawlerTask, time_limit: float = float("inf")
    ) -> None:
        task.configure(physics.model.opt.timestep)
        super().__init__(physics, task, time_limit=time_limit, n_sub_steps=task.substeps)
        if np.isfinite(time_limit):
            # Whole control steps; avoids 4.0 / 0.4 = 10.000000000000002 -> 11 steps.
            self._step_limit = float(np.floor(time_limit / self.control_timestep() + 1e-9))

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> dm_env.TimeStep:
        """Starts an episode at the home pose; a `seed` re-seeds the motor noise first."""
        if seed is not None:
            self._task.reseed(seed)
        try:
            return super().reset()
        except PhysicsFailure:
            self._reset_next_step = True
            raise
        except control.PhysicsError as err:
            self._reset_next_step = True
            raise PhysicsFailure(f"physics failure while resetting: {err}") from err

    def get_state(self) -> dict:
        """Everything needed to continue this env bit for bit (for checkpoints).

        Restore with `set_state` on an env loaded from the same model and options.
        """
        return {
            "sim": self._physics.get_sim_state(),
            "task": self._task.get_state(),
            "step_count": self._step_count,
            "reset_next_step": self._reset_next_step,
        }

    def set_state(self, state: dict) -> None:
        self._physics.set_sim_state(state["sim"])
        self._task.set_state(state["task"])
        self._step_count = int(state["step_count"])
        self._reset_next_step = bool(state["reset_next_step"])

    def step(self, action: object) -> dm_env.TimeStep:
        """One control step (see the module docstring)."""
        if self._reset_next_step:
            return self.reset()
        task, physics = self._task, self._physics
        task.before_step(action, physics)
        try:
            physics.step_segments(task.phase_ctrls, task.phase_steps)
        except PhysicsFailure:
            self._reset_next_step = True
            raise
        reward = task.get_reward(physics)
        observation = task.get_observation(physics)
        self._step_count += 1
        if self._step_count >= self._step_limit:
            self._reset_next_step = True
            return _TimeStep(_LAST, reward, 1.0, observation)
        return _TimeStep(_MID, reward, 1.0, observation)


def _validate_action(action: object) -> np.ndarray:
    """`robot.validate_action`, with a shortcut for the usual float64 (2,) array of +-1
    (returned as it is: those are their own directions).

    The shortcut accepts only what `robot.validate_action` accepts and returns the same
    values (tested); everything else, and every error, goes through `robot.validate_action`.
    It trims the env's Python overhead per control step (docs/history.md).
    """
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype == np.float64:
        a0, a1 = action.tolist()
        if (a0 == 1.0 or a0 == -1.0) and (a1 == 1.0 or a1 == -1.0):
            return action
    return robot.validate_action(action)


def load(
    seed: int | np.random.SeedSequence = 0,
    *,
    model_path: str | None = None,
    noise: bool = True,
    time_limit: float = float("inf"),
) -> CrawlerEnv:
    """The crawler env; `seed` (int >= 0 or SeedSequence) seeds the motor noise.

    Raises ValueError (naming the path) if the model cannot be read or is not a crawler model.
    """
    seed_seq = robot.as_seed_sequence(seed)
    path = MODEL_PATH if model_path is None else Path(model_path)
    physics = _load_physics(path)
    random = np.random.RandomState(np.random.MT19937(seed_seq))
    task = CrawlerTask(random=random, noise=noise)
    try:
        return CrawlerEnv(physics, task, time_limit=time_limit)
    except ValueError as err:
        raise ValueError(f"model {path}: {err}") from err


def _load_physics(path: Path) -> Physics:
    try:
        physics = Physics.from_model(compiled_model(path))
    except Exception as err:  # MuJoCo raises ValueError, the file system OSError.
        # MuJoCo's message spans lines (the parser's "XML parse error 14:", then its
        # reason and line number): kept whole, on one line.
        lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
        reason = " ".join(lines) if lines else type(err).__name__
        raise ValueError(f"cannot load MuJoCo model {path}: {reason}") from err
    problem = model_problem(physics.model)
    if problem:
        raise ValueError(f"model {path} is not a crawler model: {problem}")
    return physics

"""Kinematic crawler: the paper's robot as a geometric model (fast: compiled row kernels).

The robot, its step, observation and reward are `rlsnac.core.robot`'s; this model adds
the contact, the paper's "the arm does not slip while the body slips": the move from
the old to the new (clipped) angles is followed continuously, both joints moving
linearly in joint space over the step. While the tip is at or below the ground (tip
z <= 0 in the body frame) it is pinned, and the body slides horizontally, staying
flat, by exactly the amount that keeps the tip fixed: d(body x) = -d(tip x in the
body frame). The arm never lifts the body. The move is sampled at `substeps` points
and each entry into or exit from contact is located by Newton iterations on the tip
height, so the result is exact to ~1e-12 cm and does not change with finer sampling
(tested).

The motor and the contact integral are per-trial kernels (`move_row`,
`displacement_row`) compiled with numba: plain loops over one trial's numbers,
so a trial's result does not depend on how many are batched, and the compiled
training loop (`rlsnac.training.kinematic_loop`) calls the very same code.

`KinematicCrawler` steps N independent trials at once ((N, .) arrays);
`KinematicEnv` is the single-trial `dm_env.Environment` with the same
observation key and action rules as the MuJoCo task. Both draw eps from the
same per-trial streams, so a batch of N equals N single envs bit for bit.
"""

from __future__ import annotations

import collections
from typing import NamedTuple

import dm_env
import numpy as np
from dm_env import specs
from numba import njit

from rlsnac.core import robot
from rlsnac.core.seeding import BlockUniform

_X0, _Z0 = robot.SHOULDER_CM
_L1, _L2 = robot.UPPER_ARM_CM, robot.FOREARM_CM
#: Samples of one move; crossings are refined by Newton, so 32 is already exact
#: (a move is at most 16 deg, and the tip height is smooth along it).
DEFAULT_SUBSTEPS = 32
_NEWTON_ITERS = 2


def tip_position(angles_deg: np.ndarray) -> np.ndarray:
    """Tip (x, z) in the body frame, cm, for joint angles (..., 2) in degrees."""
    a = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    th1 = a[..., 0]
    th12 = th1 + a[..., 1]
    x = _X0 + _L1 * np.cos(th1) + _L2 * np.cos(th12)
    z = _Z0 + _L1 * np.sin(th1) + _L2 * np.sin(th12)
    return np.stack([x, z], axis=-1)


class Geometry(NamedTuple):
    """The numbers the compiled kernels need, passed in as an argument rather than
    read from globals: numba's on-disk cache is keyed by this file only, so frozen
    globals from `rlsnac.core.robot` would go stale when robot.py changes."""

    z0: float
    l1: float
    l2: float
    touch_j1_rad: float
    """Below this shoulder angle the tip can reach the ground: z >= 18 + 34 sin j1 - 20,
    so a move whose shoulder stays above asin(2/34) never touches (a cheap early out)."""
    step_deg: float
    noise_deg: float
    lo1: float
    lo2: float
    hi1: float
    hi2: float
    substeps: int


GEOMETRY = Geometry(
    z0=_Z0,
    l1=_L1,
    l2=_L2,
    touch_j1_rad=float(np.arcsin((_L2 - _Z0) / _L1)),
    step_deg=robot.STEP_DEG,
    noise_deg=robot.NOISE_DEG,
    lo1=float(robot.JOINT_LOWER_DEG[0]),
    lo2=float(robot.JOINT_LOWER_DEG[1]),
    hi1=float(robot.JOINT_UPPER_DEG[0]),
    hi2=float(robot.JOINT_UPPER_DEG[1]),
    substeps=DEFAULT_SUBSTEPS,
)
_DEG = np.pi / 180.0


@njit(cache=True, error_model="numpy")
def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@njit(cache=True, error_model="numpy")
def move_row(g: Geometry, j1: float, j2: float, a1: float, a2: float, e1: float, e2: float):
    """The motor for one trial (degrees): clip(j + a (12 + eps)) per joint."""
    n1 = _clip(j1 + a1 * (g.step_deg + e1), g.lo1, g.hi1)
    n2 = _clip(j2 + a2 * (g.step_deg + e2), g.lo2, g.hi2)
    return n1, n2


@njit(cache=True, error_model="numpy")
def displacement_row(g: Geometry, s1: float, s2: float, e1: float, e2: float) -> float:
    """Forward body displacement (cm) for one move (s1, s2) -> (e1, e2), degrees.

    Integrates -d(tip x) over the parts of the straight joint-space move where
    the tip is at or below the ground: each contact interval [u_a, u_b] moves the
    body by -(x(u_b) - x(u_a)), so only the tip's x at the intervals' ends is
    needed, at the move's ends (if touching there) and at each ground crossing.
    """
    b1, b2 = s1 * _DEG, s2 * _DEG
    f1, f2 = e1 * _DEG, e2 * _DEG
    # The shoulder moves monotonically, so its lowest angle is at an end of the move.
    if min(b1, f1) >= g.touch_j1_rad:
        return 0.0
    # Along the move u in [0, 1]: th1 = b1 + u d1, th1 + th2 = b12 + u d12.
    d1 = f1 - b1
    b12 = b1 + b2
    d12 = d1 + (f2 - b2)
    # Both th1 and th1 + th2 move monotonically and stay below 90 deg, so while the
    # forearm angle stays above -90 deg each sine is smallest at an end of the move:
    # a lower bound on the tip height that settles most moves without sampling
    # (the 1e-9 cm margin keeps rounding on the safe side).
    th12_min = min(b12, b12 + d12)
    if th12_min >= -0.5 * np.pi:
        z_min = g.z0 + g.l1 * np.sin(min(b1, f1)) + g.l2 * np.sin(th12_min)
        if z_min > 1e-9:
            return 0.0
    out = 0.0
    z_prev = g.z0 + g.l1 * np.sin(b1) + g.l2 * np.sin(b12)
    c_prev = z_prev <= 0.0
    if c_prev:
        out += g.l1 * np.cos(b1) + g.l2 * np.cos(b12)
    n = g.substeps
    for k in range(1, n + 1):
        u = k / n
        z = g.z0 + g.l1 * np.sin(b1 + u * d1) + g.l2 * np.sin(b12 + u * d12)
        c = z <= 0.0
        if c != c_prev:
            lo = (k - 1) / n
            # Start from the chord's root, then Newton (quadratic: the chord is already
            # within ~1e-5 of the root on a segment this short), kept inside the segment.
            us = lo + (u - lo) * z_prev / (z_prev - z)
            for _ in range(_NEWTON_ITERS):
                f = g.z0 + g.l1 * np.sin(b1 + us * d1) + g.l2 * np.sin(b12 + us * d12)
                df = g.l1 * d1 * np.cos(b1 + us * d1) + g.l2 * d12 * np.cos(b12 + us * d12)
                if df != 0.0:
                    us = _clip(us - f / df, lo, u)
            xs = g.l1 * np.cos(b1 + us * d1) + g.l2 * np.cos(b12 + us * d12)
            # Entering the ground starts an interval (+x), leaving ends one (-x).
            out += xs if c else -xs
        z_prev, c_prev = z, c
    if c_prev:
        out -= g.l1 * np.cos(f1) + g.l2 * np.cos(f1 + f2)
    return out


@njit(cache=True, error_model="numpy")
def _next_angles_batch(g, angles, actions, eps, out):
    for k in range(angles.shape[0]):
        out[k, 0], out[k, 1] = move_row(
            g, angles[k, 0], angles[k, 1], actions[k, 0], actions[k, 1], eps[k, 0], eps[k, 1]
        )


@njit(cache=True, error_model="numpy")
def _displacement_batch(g, start, end, out):
    for k in range(start.shape[0]):
        out[k] = displacement_row(g, start[k, 0], start[k, 1], end[k, 0], end[k, 1])


@njit(cache=True, error_model="numpy")
def _step_batch(g, angles, actions, eps, new, reward):
    for k in range(angles.shape[0]):
        new[k, 0], new[k, 1] = move_row(
            g, angles[k, 0], angles[k, 1], actions[k, 0], actions[k, 1], eps[k, 0], eps[k, 1]
        )
        reward[k] = displacement_row(g, angles[k, 0], angles[k, 1], new[k, 0], new[k, 1])


def _rows(name: str, x) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != robot.NUM_JOINTS:
        raise ValueError(f"{name} has shape {x.shape}; expected (N, 2)")
    return x


def next_angles(angles_deg: np.ndarray, actions: np.ndarray, eps_deg: np.ndarray) -> np.ndarray:
    """The paper's motor: turn 12 deg + eps in the commanded direction, clip at the range.

    Shapes (N, 2) (or (2,) for one trial) -> the same shape, degrees."""
    a = np.asarray(angles_deg, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, np.shape(actions), np.shape(eps_deg))
    flat = [
        _rows(n, np.broadcast_to(x, shape).reshape(-1, robot.NUM_JOINTS))
        for n, x in (("angles", a), ("actions", actions), ("eps", eps_deg))
    ]
    out = np.empty_like(flat[0])
    _next_angles_batch(GEOMETRY, *flat, out)
    return out.reshape(shape)


def body_displacement(
    start_deg: np.ndarray, end_deg: np.ndarray, substeps: int = DEFAULT_SUBSTEPS
) -> np.ndarray:
    """Forward body displacement (cm) for moves start -> end, shapes (N, 2) -> (N,)
    (see `displacement_row`)."""
    start, end = _rows("start", start_deg), _rows("end", end_deg)
    if start.shape != end.shape:
        raise ValueError(f"start {start.shape} and end {end.shape} differ in shape")
    out = np.empty(start.shape[0])
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps={substeps!r}; expected a positive integer")
    _displacement_batch(GEOMETRY._replace(substeps=int(substeps)), start, end, out)
    return out


class KinematicCrawler:
    """N independent kinematic crawlers stepped together.

    Args:
      seeds: one SeedSequence per trial, for that trial's eps stream.
      noise: if False, eps = 0 (the paper's motor without noise).
      substeps: samples of each move (see `body_displacement`).
    """

    def __init__(
        self,
        seeds: list[np.random.SeedSequence],
        noise: bool = True,
        substeps: int = DEFAULT_SUBSTEPS,
    ):
        if len(seeds) < 1:
            raise ValueError("KinematicCrawler needs at least one seed (one per trial)")
        if not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"substeps={substeps!r}; expected a positive integer")
        self.num_trials = len(seeds)
        self.noise = bool(noise)
        self.substeps = int(substeps)
        self.geometry = GEOMETRY._replace(substeps=self.substeps)
        self._eps = BlockUniform(seeds, (robot.NUM_JOINTS,))
        self.angles_deg = np.tile(robot.JOINT_HOME_DEG, (self.num_trials, 1))
        self.body_x_cm = np.zeros(self.num_trials)

    def observe(self) -> np.ndarray:
        """Normalized joint angles, (N, 2) in [-1, 1]."""
        return robot.normalize_angles(self.angles_deg)

    def draw_eps(self) -> np.ndarray:
        """This step's motor noise, (N, 2) degrees (consumes the stream even without noise,
        so that runs with and without noise see the same later numbers)."""
        u = self._eps.next()
        if not self.noise:
            return np.zeros_like(u)
        return robot.NOISE_DEG * (2.0 * u - 1.0)

    def take_uniforms(self, m: int) -> np.ndarray:
        """The raw U[0, 1) draws behind the next m steps' eps, (N, m, 2), for a compiled
        loop that applies them itself (the stream advances exactly as m `draw_eps`)."""
        return self._eps.take(m)

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Applies actions (N, 2) of +-1; returns the rewards (N,), cm."""
        actions = np.ascontiguousarray(actions, dtype=np.float64)
        if actions.shape != (self.num_trials, robot.NUM_JOINTS):
            raise ValueError(
                f"actions have shape {actions.shape}; expected ({self.num_trials}, 2) of -1/+1"
            )
        new = np.empty_like(self.angles_deg)
        reward = np.empty(self.num_trials)
        _step_batch(self.geometry, self.angles_deg, actions, self.draw_eps(), new, reward)
        self.angles_deg = new
        self.body_x_cm = self.body_x_cm + reward
        return reward

    def get_state(self) -> dict:
        return {
            "angles_deg": self.angles_deg.copy(),
            "body_x_cm": self.body_x_cm.copy(),
            "eps": self._eps.get_state(),
        }

    def set_state(self, state: dict) -> None:
        self.angles_deg = np.array(state["angles_deg"], dtype=np.float64)
        self.body_x_cm = np.array(state["body_x_cm"], dtype=np.float64)
        self._eps.set_state(state["eps"])


class KinematicEnv(dm_env.Environment):
    """One kinematic crawler as a continuing `dm_env.Environment`.

    Observation: OrderedDict {"joint_angles": (2,) float64 in [-1, 1]}. Action: shape (2,),
    float64 in [-1, 1], the sign of each entry its joint's direction
    (`robot.validate_action`). Reward: forward body displacement, cm. There is no
    termination; `time_limit` (control steps) is optional and off by default.
    """

    def __init__(
        self,
        seed: int | np.random.SeedSequence = 0,
        *,
        noise: bool = True,
        substeps: int = DEFAULT_SUBSTEPS,
        time_limit: int | None = None,
    ):
        if time_limit is not None and (
            not isinstance(time_limit, (int, np.integer)) or time_limit < 1
        ):
            raise ValueError(f"time_limit={time_limit!r}; expected a positive integer or None")
        self._noise = noise
        self._substeps = substeps
        self._time_limit = time_limit
        self._seed = robot.as_seed_sequence(seed)
        self._sim: KinematicCrawler | None = None
        self._t = 0
        self._needs_reset = True

    @property
    def sim(self) -> KinematicCrawler:
        if self._sim is None:
            raise RuntimeError("call reset() before using the simulator")
        return self._sim

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> dm_env.TimeStep:
        """Starts at mid-range. A new `seed` re-seeds eps; without one, the eps
        stream continues where it was (like a dm_control task's random state)."""
        if seed is not None:
            self._seed = robot.as_seed_sequence(seed)
            self._sim = None
        if self._sim is None:
            self._sim = KinematicCrawler([self._seed], noise=self._noise, substeps=self._substeps)
        else:
            self._sim.angles_deg = np.tile(robot.JOINT_HOME_DEG, (1, 1))
            self._sim.body_x_cm = np.zeros(1)
        self._t = 0
        self._needs_reset = False
        return dm_env.restart(self._observation())

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        a = robot.validate_action(action)
        reward = float(self.sim.step(a[None, :])[0])
        self._t += 1
        if self._time_limit is not None and self._t >= self._time_limit:
            self._needs_reset = True
            return dm_env.truncation(reward, self._observation())
        return dm_env.transition(reward, self._observation())

    def _observation(self) -> collections.OrderedDict:
        return collections.OrderedDict([(robot.OBS_KEY, self.sim.observe()[0].copy())])

    def observation_spec(self) -> collections.OrderedDict:
        return robot.observation_spec()

    def action_spec(self) -> specs.BoundedArray:
        """Any (2,) float64 in [-1, 1]; the sign of each entry is its joint's direction."""
        return robot.action_spec()

    @property
    def angles_deg(self) -> np.ndarray:
        return self.sim.angles_deg[0].copy()

    @property
    def body_x_cm(self) -> float:
        return float(self.sim.body_x_cm[0])

"""Kinematic crawler: the paper's robot as a geometric model (fast, numpy).

Conventions (shared with the MuJoCo model; see `rlsnac.spec`):

* Body frame: origin at the body's bottom-rear corner, +x forward, +z up; the
  body is a 40 cm box resting flat on the ground. Shoulder at (32, 18) cm.
  Upper arm 34 cm, forearm 20 cm.
* Joint 1 = upper arm from horizontal, positive = raised, in [-4 deg, 35 deg].
  Joint 2 = upper-arm axis to forearm, positive = counter-clockwise, in
  [-120 deg, 10 deg].
* Tip = (32 + 34 cos j1 + 20 cos(j1 + j2), 18 + 34 sin j1 + 20 sin(j1 + j2)) cm.
* Step: j_i <- clip(j_i + a_i (12 deg + eps_i), lo_i, hi_i), eps_i ~ U[-4, 4] deg
  drawn fresh every step, a_i in {-1, +1}.
* Contact, the paper's "the arm does not slip while the body slips": the move
  from the old to the new (clipped) angles is followed continuously, both
  joints moving linearly in joint space over the step. While the tip is at or
  below the ground (tip z <= 0 in the body frame) it is pinned, and the body
  slides horizontally, staying flat, by exactly the amount that keeps the tip
  fixed: d(body x) = -d(tip x in the body frame). The arm never lifts the body.
  The move is sampled at `substeps` points and each entry into or exit from
  contact is located by Newton iterations on the tip height, so the result is
  exact to ~1e-12 cm and does not change with finer sampling (tested).
* Reward = forward displacement of the body during the step, in centimetres.
* Observation x_i = 2 (j_i - lo_i) / (hi_i - lo_i) - 1; episodes start at
  mid-range (x = 0).

`KinematicCrawler` steps N independent trials at once ((N, .) arrays);
`KinematicEnv` is the single-trial `dm_env.Environment` with the same
observation key and action rules as the MuJoCo task. Both draw eps from the
same per-trial streams, so a batch of N equals N single envs bit for bit.
"""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from rlsnac import spec
from rlsnac.rng import BlockUniform

_X0, _Z0 = spec.SHOULDER_CM
_L1, _L2 = spec.UPPER_ARM_CM, spec.FOREARM_CM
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


def next_angles(angles_deg: np.ndarray, actions: np.ndarray, eps_deg: np.ndarray) -> np.ndarray:
    """The paper's motor: turn 12 deg + eps in the commanded direction, clip at the range."""
    return np.clip(
        angles_deg + actions * (spec.STEP_DEG + eps_deg), spec.JOINT_LOWER_DEG, spec.JOINT_UPPER_DEG
    )


#: Below this shoulder angle the tip can reach the ground: z >= 18 + 34 sin j1 - 20,
#: so a move whose shoulder stays above asin(2/34) never touches (a cheap early out).
_TOUCH_MAX_J1_RAD = float(np.arcsin((_L2 - _Z0) / _L1))


def body_displacement(
    start_deg: np.ndarray, end_deg: np.ndarray, substeps: int = DEFAULT_SUBSTEPS
) -> np.ndarray:
    """Forward body displacement (cm) for moves start -> end, shapes (N, 2) -> (N,).

    Integrates -d(tip x) over the parts of the straight joint-space move where
    the tip is at or below the ground.
    """
    start_all = np.deg2rad(np.asarray(start_deg, dtype=np.float64))
    end_all = np.deg2rad(np.asarray(end_deg, dtype=np.float64))
    out = np.zeros(start_all.shape[0])
    # The shoulder moves monotonically, so its lowest angle is at an end of the move.
    rows = np.flatnonzero(np.minimum(start_all[:, 0], end_all[:, 0]) < _TOUCH_MAX_J1_RAD)
    if rows.size == 0:
        return out
    start = start_all[rows]
    delta = end_all[rows] - start
    u = _unit_grid(substeps)
    th1 = start[:, 0:1] + u * delta[:, 0:1]  # (n, K+1)
    th12 = th1 + start[:, 1:2] + u * delta[:, 1:2]
    z = _Z0 + _L1 * np.sin(th1) + _L2 * np.sin(th12)
    contact = z <= 0.0
    if not contact.any():
        return out
    # Each contact interval [u_a, u_b] moves the body by -(x(u_b) - x(u_a)); so only
    # the tip's x at the intervals' ends is needed: at the move's ends (if touching
    # there) and at each crossing of the ground.
    end = np.deg2rad(np.asarray(end_deg, dtype=np.float64))[rows]
    x0 = _L1 * np.cos(start[:, 0]) + _L2 * np.cos(start[:, 0] + start[:, 1])
    x1 = _L1 * np.cos(end[:, 0]) + _L2 * np.cos(end[:, 0] + end[:, 1])
    sub = np.where(contact[:, 0], x0, 0.0) - np.where(contact[:, -1], x1, 0.0)

    n, k = np.nonzero(contact[:, :-1] != contact[:, 1:])
    if n.size:
        d1, d2 = delta[n, 0], delta[n, 0] + delta[n, 1]
        a1, a2 = start[n, 0], start[n, 0] + start[n, 1]
        z_lo, z_hi = z[n, k], z[n, k + 1]
        lo, hi = u[k], u[k + 1]
        # Start from the chord's root, then Newton (quadratic: the chord is already
        # within ~1e-5 of the root on a segment this short), kept inside the segment.
        us = lo + (hi - lo) * z_lo / (z_lo - z_hi)
        for _ in range(_NEWTON_ITERS):
            f = _Z0 + _L1 * np.sin(a1 + us * d1) + _L2 * np.sin(a2 + us * d2)
            df = _L1 * d1 * np.cos(a1 + us * d1) + _L2 * d2 * np.cos(a2 + us * d2)
            step = np.divide(f, df, out=np.zeros_like(f), where=df != 0.0)
            us = np.clip(us - step, lo, hi)
        xs = _L1 * np.cos(a1 + us * d1) + _L2 * np.cos(a2 + us * d2)
        # Entering the ground starts an interval (+x), leaving ends one (-x).
        np.add.at(sub, n, np.where(contact[n, k + 1], xs, -xs))
    out[rows] = sub
    return out


_GRIDS: dict[int, np.ndarray] = {}


def _unit_grid(substeps: int) -> np.ndarray:
    grid = _GRIDS.get(substeps)
    if grid is None:
        grid = _GRIDS[substeps] = np.linspace(0.0, 1.0, substeps + 1)
        grid.setflags(write=False)
    return grid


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
        self._eps = BlockUniform(seeds, (spec.NUM_JOINTS,))
        self.angles_deg = np.tile(spec.JOINT_HOME_DEG, (self.num_trials, 1))
        self.body_x_cm = np.zeros(self.num_trials)

    def observe(self) -> np.ndarray:
        """Normalized joint angles, (N, 2) in [-1, 1]."""
        return spec.normalize_angles(self.angles_deg)

    def draw_eps(self) -> np.ndarray:
        """This step's motor noise, (N, 2) degrees (consumes the stream even without noise,
        so that runs with and without noise see the same later numbers)."""
        u = self._eps.next()
        if not self.noise:
            return np.zeros_like(u)
        return spec.NOISE_DEG * (2.0 * u - 1.0)

    def step(self, actions: np.ndarray) -> np.ndarray:
        """Applies actions (N, 2) of +-1; returns the rewards (N,), cm."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_trials, spec.NUM_JOINTS):
            raise ValueError(
                f"actions have shape {actions.shape}; expected ({self.num_trials}, 2) of -1/+1"
            )
        new = next_angles(self.angles_deg, actions, self.draw_eps())
        reward = body_displacement(self.angles_deg, new, self.substeps)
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

    Observation: {"joint_angles": (2,) float64 in [-1, 1]}. Action: shape (2,),
    entries exactly -1 or +1. Reward: forward body displacement, cm. There is
    no termination; `time_limit` (control steps) is optional and off by default.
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
        self._seed = spec.as_seed_sequence(seed)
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
            self._seed = spec.as_seed_sequence(seed)
            self._sim = None
        if self._sim is None:
            self._sim = KinematicCrawler([self._seed], noise=self._noise, substeps=self._substeps)
        else:
            self._sim.angles_deg = np.tile(spec.JOINT_HOME_DEG, (1, 1))
            self._sim.body_x_cm = np.zeros(1)
        self._t = 0
        self._needs_reset = False
        return dm_env.restart(self._observation())

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        a = spec.validate_action(action)
        reward = float(self.sim.step(a[None, :])[0])
        self._t += 1
        if self._time_limit is not None and self._t >= self._time_limit:
            self._needs_reset = True
            return dm_env.truncation(reward, self._observation())
        return dm_env.transition(reward, self._observation())

    def _observation(self) -> dict[str, np.ndarray]:
        return {"joint_angles": self.sim.observe()[0].copy()}

    def observation_spec(self) -> dict[str, specs.BoundedArray]:
        return {
            "joint_angles": specs.BoundedArray(
                (spec.NUM_JOINTS,), np.float64, -1.0, 1.0, name="joint_angles"
            )
        }

    def action_spec(self) -> specs.BoundedArray:
        # dm_env has no "discrete values" spec for a vector; the bounds say
        # [-1, 1], and step() accepts only the two endpoints.
        return specs.BoundedArray((spec.NUM_JOINTS,), np.float64, -1.0, 1.0, name="direction")

    @property
    def angles_deg(self) -> np.ndarray:
        return self.sim.angles_deg[0].copy()

    @property
    def body_x_cm(self) -> float:
        return float(self.sim.body_x_cm[0])

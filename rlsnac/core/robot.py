"""The robot of Park, Kim & Kang (2005), Section 3, shared by both simulators.

Conventions (used by `rlsnac.sims.kinematic`, `models/crawler.xml` and
`rlsnac.sims.mujoco_crawler`):

* Body frame: origin at the body's bottom-rear corner, +x forward, +z up. The
  body is a 40 cm long box; its bottom rests on the ground.
* Shoulder at (32, 18) cm in the body frame. Upper arm 34 cm, forearm 20 cm.
* Joint 1 (``shoulder``) is the angle of the upper arm from the horizontal,
  positive = raised, in [-4 deg, 35 deg].
* Joint 2 (``elbow``) is the angle from the upper-arm axis to the forearm,
  positive = counter-clockwise (raising), in [-120 deg, 10 deg].
* Tip, body frame: (32 + 34 cos j1 + 20 cos(j1 + j2), 18 + 34 sin j1 + 20 sin(j1 + j2)).
* One control step: each joint i turns by a_i (12 deg + eps_i), eps_i ~ U[-4, 4] deg,
  a_i in {-1, +1}, and the result is clipped to the joint's range. The envs accept any
  a_i in [-1, 1] (their action spec) and use its sign: a_i >= 0 is +1, a_i < 0 is -1.
* Observation: x_i = 2 (j_i - lo_i) / (hi_i - lo_i) - 1 in [-1, 1]; the learner's
  state is s = [x1, x2, 1]. Episodes start at mid-range, so s_0 = [0, 0, 1].
* Reward: forward displacement of the body during the step, in centimetres. The
  paper's alpha = 0.0003 suits rewards of a few cm per step; the policy-gradient
  estimate scales with the reward's unit, so changing the unit changes the
  effective learning rate.
"""

from __future__ import annotations

import numpy as np

#: Shoulder position in the body frame (x forward, z up), cm.
SHOULDER_CM = (32.0, 18.0)
#: Upper arm and forearm lengths, cm.
UPPER_ARM_CM = 34.0
FOREARM_CM = 20.0
#: Body box length, cm (the paper does not give it; 40 cm puts the shoulder
#: 8 cm behind the front face).
BODY_LENGTH_CM = 40.0

#: Joint ranges, degrees, as [shoulder, elbow].
JOINT_LOWER_DEG = np.array([-4.0, -120.0])
JOINT_UPPER_DEG = np.array([35.0, 10.0])
#: Mid-range start, degrees (s_0 = [0, 0, 1]).
JOINT_HOME_DEG = 0.5 * (JOINT_LOWER_DEG + JOINT_UPPER_DEG)
#: Nominal turn per control step and half-width of its uniform noise, degrees.
STEP_DEG = 12.0
NOISE_DEG = 4.0

#: One control step's duration, seconds: the servo moves its target over RAMP_TIME_S, then
#: holds it for HOLD_TIME_S (the MuJoCo model runs exactly this; the kinematic model has no
#: clock, its step stands for the same move). The control rate is 1 / CONTROL_STEP_S = 2.5 Hz.
RAMP_TIME_S = 0.3
HOLD_TIME_S = 0.1
CONTROL_STEP_S = RAMP_TIME_S + HOLD_TIME_S

JOINT_NAMES = ("shoulder", "elbow")
NUM_JOINTS = 2
#: Feature vector s = [x1, x2, 1].
STATE_DIM = 3
#: The action: one number per joint in [ACTION_MIN, ACTION_MAX]; its sign is the direction.
ACTION_NAME = "turn_directions"
ACTION_MIN, ACTION_MAX = -1.0, 1.0
#: The observation's one key.
OBS_KEY = "joint_angles"


def normalized_angle(angle_deg, lo_deg, span_deg):
    """x = 2 (j - lo) / (hi - lo) - 1, the learner's view of a joint angle.

    The one home of the formula: plain arithmetic, so the same source serves floats
    (the MuJoCo task's hot path), numpy arrays (`normalize_angles`) and, compiled with
    numba, the kinematic loop (`rlsnac.training.kinematic_loop`), bit for bit alike.
    """
    return 2.0 * (angle_deg - lo_deg) / span_deg - 1.0


def normalize_angles(angles_deg: np.ndarray) -> np.ndarray:
    """Joint angles in degrees (..., 2) -> normalized x in [-1, 1] (..., 2)."""
    angles_deg = np.asarray(angles_deg, dtype=np.float64)
    return normalized_angle(angles_deg, JOINT_LOWER_DEG, JOINT_UPPER_DEG - JOINT_LOWER_DEG)


def angles_of(x: np.ndarray) -> np.ndarray:
    """Normalized x (..., 2) -> joint angles in degrees (..., 2): `normalize_angles`'s
    inverse (up to rounding), for a simulator that reports only its observation."""
    span = JOINT_UPPER_DEG - JOINT_LOWER_DEG
    return JOINT_LOWER_DEG + 0.5 * (np.asarray(x, dtype=np.float64) + 1.0) * span


def features(x: np.ndarray) -> np.ndarray:
    """Normalized joint angles (..., 2) -> learner state s = [x1, x2, 1] (..., 3)."""
    x = np.asarray(x, dtype=np.float64)
    return np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)


def validate_action(action: object) -> np.ndarray:
    """Checks one action and returns its turn directions as float64 (2,) of -1/+1.

    The action spec (`action_spec()` of both simulators) is BoundedArray(float64, (2,),
    [-1, 1]), and every value it describes is accepted: entry a_i turns joint i by
    +1 (raise) if a_i >= 0, else -1 (lower). The learners' a_i in {-1, +1} pass through
    unchanged. Accepts any numeric array-like of shape (2,) with finite entries in
    [-1, 1]; refuses bools (True/False would silently mean +1/+1), NaN and values
    outside the bounds. Raises ValueError naming the bad value.
    """
    arr = np.asarray(action)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise ValueError(
            f"action {action!r} has dtype {arr.dtype}; expected a numeric array of shape (2,) "
            "with entries in [-1, 1]"
        )
    if arr.shape != (NUM_JOINTS,):
        raise ValueError(
            f"action {action!r} has shape {arr.shape}; expected shape (2,) with entries in [-1, 1]"
        )
    arr = arr.astype(np.float64)
    bad = ~((arr >= ACTION_MIN) & (arr <= ACTION_MAX))
    if bad.any():
        raise ValueError(
            f"action {action!r} has entries {arr[bad].tolist()} outside [-1, 1] "
            "(allowed: any number in [-1, 1] per joint; its sign is the turn direction)"
        )
    return np.where(arr >= 0.0, 1.0, -1.0)


def action_spec():
    """The action spec of both simulators: what `validate_action` accepts, exactly."""
    from dm_env import specs

    return specs.BoundedArray((NUM_JOINTS,), np.float64, ACTION_MIN, ACTION_MAX, name=ACTION_NAME)


def observation_spec():
    """The observation spec of both simulators: {"joint_angles": (2,) float64 in [-1, 1]}."""
    import collections

    from dm_env import specs

    return collections.OrderedDict(
        [(OBS_KEY, specs.BoundedArray((NUM_JOINTS,), np.float64, -1.0, 1.0, name=OBS_KEY))]
    )


def as_seed_sequence(seed: int | np.random.SeedSequence) -> np.random.SeedSequence:
    """Accepts a non-negative int or a SeedSequence; everything random derives from it."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed {seed!r} is not an int; expected a non-negative integer")
    if seed < 0:
        raise ValueError(f"seed {seed} is negative; expected a non-negative integer")
    return np.random.SeedSequence(int(seed))

r"""Tabular Q-learning over discretized joint angles (the Berkeley AI course's crawler).

The state is the cell of the joint angles on a `bins` x `bins` grid of the
normalized angles x_i in [-1, 1]; the action is one of the four direction pairs
(k = bit i set: joint i raises). Per step, for each trial:

    a_t = argmax_a Q(c_t, a)  with probability 1 - epsilon, else uniform   (epsilon-greedy)
    Q(c_t, a_t) <- Q(c_t, a_t) + alpha (r_t + gamma max_a Q(c_{t+1}, a) - Q(c_t, a_t))

with Q = 0 at the start and ties broken towards the lowest action index. The
exploration decision and the random action come from the trainer's uniforms
u_t (N, 2) (u_t[:, 0] < epsilon explores, action floor(4 u_t[:, 1])), so the
seeding scheme is the other learners' (`rlsnac.core.seeding.trial_seeds`).

A plain `rlsnac.learners.base.Learner` (it runs step by step, vectorized over trials);
its policy is the table, saved as `q` (trials, bins * bins, 4) in policy.npz and
filmed greedily (`policy_actions`).

Layer: learners.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rlsnac.core import validation
from rlsnac.core.robot import NUM_JOINTS

#: Action k -> turn directions: bit i of k set = joint i raises (+1), else -1.
DIRECTIONS = np.array(
    [[1.0 if (k >> i) & 1 else -1.0 for i in range(NUM_JOINTS)] for k in range(4)]
)


@dataclass(frozen=True)
class QLearnConfig:
    """Tabular Q-learning, epsilon-greedy; defaults from the sweep in docs/comparison.md."""

    alpha: float = 0.5
    """Learning rate alpha of Q <- Q + alpha (r + gamma max Q' - Q), in (0, 1]."""
    gamma: float = 0.9
    """Discount factor gamma, in [0, 1)."""
    epsilon: float = 0.1
    """Exploration: probability of a uniformly random action, in [0, 1]."""
    bins: int = 6
    """Cells per joint of the discretized normalized angles (the table has bins^2 states)."""

    def __post_init__(self):
        validation.in_range("alpha", self.alpha, 0.0, 1.0, True, False)
        validation.in_range("gamma", self.gamma, 0.0, 1.0, False, True)
        validation.in_range("epsilon", self.epsilon, 0.0, 1.0, False, False)
        validation.positive_int("bins", self.bins)


def cells(x: np.ndarray, bins: int) -> np.ndarray:
    """Grid cell (...,) of normalized angles (..., 2) in [-1, 1]."""
    idx = np.clip(np.floor((np.asarray(x)[..., :NUM_JOINTS] + 1.0) * 0.5 * bins), 0, bins - 1)
    idx = idx.astype(np.int64)
    return idx[..., 0] * bins + idx[..., 1]


class QLearner:
    """N independent tabular Q-learners (see the module docstring)."""

    def __init__(self, config: QLearnConfig, num_trials: int):
        if not isinstance(config, QLearnConfig):
            raise ValueError(f"QLearner needs a QLearnConfig, got {type(config).__name__}")
        self.config = config
        self.num_trials = int(num_trials)
        self.q = np.zeros((self.num_trials, config.bins * config.bins, 4))
        self.t = 0
        self._acted: tuple | None = None

    def act(self, s_t: np.ndarray, u_t: np.ndarray) -> np.ndarray:
        """Directions (N, 2) for features (N, 3), epsilon-greedy from uniforms (N, 2)."""
        c = cells(s_t, self.config.bins)
        rows = np.arange(self.num_trials)
        greedy = np.argmax(self.q[rows, c], axis=1)
        explore = u_t[:, 0] < self.config.epsilon
        k = np.where(explore, np.minimum((u_t[:, 1] * 4).astype(np.int64), 3), greedy)
        self._acted = (s_t, k)
        return DIRECTIONS[k]

    def update(self, s_t, a_t, r_t, s_tp1, active=None) -> None:
        """One Q-learning step of every active trial."""
        n, cfg = self.num_trials, self.config
        active = np.ones(n, bool) if active is None else np.asarray(active, bool)
        a_t = np.asarray(a_t, dtype=np.float64)
        k = (a_t > 0).astype(np.int64) @ (1 << np.arange(NUM_JOINTS))
        rows = np.arange(n)[active]
        c, c1, k = cells(s_t, cfg.bins)[active], cells(s_tp1, cfg.bins)[active], k[active]
        r = np.asarray(r_t, dtype=np.float64)[active]
        target = r + cfg.gamma * self.q[rows, c1].max(axis=1)
        self.q[rows, c, k] += cfg.alpha * (target - self.q[rows, c, k])
        self.t += 1

    def healthy(self, limit: float) -> np.ndarray:
        q = self.q.reshape(self.num_trials, -1)
        return np.all(np.abs(q) <= limit, axis=1)  # NaN compares False

    @property
    def theta(self) -> np.ndarray:
        """The logistic policy's parameters do not exist here: zeros (N, 2, 3)."""
        return np.zeros((self.num_trials, NUM_JOINTS, 3))

    def policy_arrays(self) -> dict[str, np.ndarray]:
        """What policy.npz holds for this learner: the Q table (N, bins^2, 4)."""
        return {"q": self.q.copy()}

    def get_state(self) -> dict[str, np.ndarray]:
        return {"q": self.q.copy(), "t": np.array(self.t)}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        q = np.asarray(state["q"], dtype=np.float64)
        if q.shape != self.q.shape:
            raise ValueError(f"state['q'] has shape {q.shape}; expected {self.q.shape}")
        self.q = q.copy()
        self.t = int(state["t"])


def policy_actions(
    run_dir, trial: int, seed: int = 0, greedy: bool = False
) -> Callable[[np.ndarray], np.ndarray]:
    """act(obs (2,)) -> directions (2,): the greedy policy of trial `trial`'s table (greedy
    either way: the learned policy is the table's argmax; exploration is training's)."""
    del seed, greedy
    from pathlib import Path

    path = Path(run_dir) / "policy.npz"
    with np.load(path) as f:
        if "q" not in f:
            raise ValueError(f"{path} holds no Q table")
        q = f["q"]
    if not 0 <= trial < q.shape[0]:
        raise ValueError(f"trial={trial} is outside 0..{q.shape[0] - 1} for {path}")
    table = q[trial]
    bins = int(round(np.sqrt(table.shape[0])))

    def act(obs: np.ndarray) -> np.ndarray:
        return DIRECTIONS[int(np.argmax(table[cells(obs, bins)]))].copy()

    return act

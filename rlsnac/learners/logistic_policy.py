"""The paper's logistic policy, one unit per joint (Section 3).

    pi(a_i = +1 | s) = 1 / (1 + exp(-theta_i^T s)),    s = [x1, x2, 1],

with theta = [theta_1; theta_2] in R^6. (The paper prints theta_0 with five
zeros; two joints with three features each make six parameters, which is what
is meant.) The joints' actions are independent given s, so

    grad_{theta_i} log pi(a | s) = ((a_i + 1) / 2 - pi(a_i = +1 | s)) s.

Shapes: theta (N, 2, 3), s (N, 3), a (N, 2), for N trials at once.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

from rlsnac.core.robot import NUM_JOINTS, STATE_DIM

#: Policy parameters per trial.
THETA_DIM = NUM_JOINTS * STATE_DIM


def _check(theta: np.ndarray, s: np.ndarray) -> int:
    n = theta.shape[0]
    if theta.shape != (n, NUM_JOINTS, STATE_DIM):
        raise ValueError(f"theta has shape {theta.shape}; expected (N, 2, 3)")
    if s.shape != (n, STATE_DIM):
        raise ValueError(f"state has shape {s.shape}; expected ({n}, 3)")
    return n


# Row kernels: one trial's numbers, written as plain loops so that they do not
# depend on how many trials are batched (and so the compiled kinematic loop in
# `rlsnac.training.kinematic_loop` computes exactly what the step-by-step trainer computes).


@njit(cache=True, error_model="numpy")
def prob_row(theta_k: np.ndarray, s: np.ndarray, p: np.ndarray) -> None:
    """p[i] = pi(a_i = +1 | s) for theta_k (2, 3), s (3,); written into p (2,)."""
    for i in range(theta_k.shape[0]):
        logit = 0.0
        for j in range(s.shape[0]):
            logit += theta_k[i, j] * s[j]
        # The tanh form of the logistic cannot overflow.
        p[i] = 0.5 * (1.0 + np.tanh(0.5 * logit))


@njit(cache=True, error_model="numpy")
def act_row(theta_k: np.ndarray, s: np.ndarray, u: np.ndarray, a: np.ndarray, p: np.ndarray):
    """a[i] = +1 if u[i] < pi(a_i = +1 | s) else -1; p gets the probabilities."""
    prob_row(theta_k, s, p)
    for i in range(p.shape[0]):
        a[i] = 1.0 if u[i] < p[i] else -1.0


@njit(cache=True, error_model="numpy")
def grad_row(s: np.ndarray, a: np.ndarray, p: np.ndarray, g: np.ndarray) -> None:
    """g = grad_theta log pi(a | s), (6,) in (joint, feature) order, from p = prob_row."""
    m = s.shape[0]
    for i in range(a.shape[0]):
        coef = 0.5 * (a[i] + 1.0) - p[i]
        for j in range(m):
            g[i * m + j] = coef * s[j]


@njit(cache=True, error_model="numpy")
def _prob_batch(theta, s, p):
    for k in range(theta.shape[0]):
        prob_row(theta[k], s[k], p[k])


@njit(cache=True, error_model="numpy")
def _act_batch(theta, s, u, a, p):
    for k in range(theta.shape[0]):
        act_row(theta[k], s[k], u[k], a[k], p[k])


def as_f64(x) -> np.ndarray:
    """x as a C-contiguous float64 array, the layout the kernels are compiled for."""
    return np.ascontiguousarray(x, dtype=np.float64)


def prob_plus(theta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """pi(a_i = +1 | s) for each joint, (N, 2)."""
    theta, s = as_f64(theta), as_f64(s)
    n = _check(theta, s)
    p = np.empty((n, NUM_JOINTS))
    _prob_batch(theta, s, p)
    return p


def sample(theta: np.ndarray, s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Actions (N, 2) in {-1, +1} from uniforms u ~ U[0, 1) of shape (N, 2)."""
    return sample_with_prob(theta, s, u)[0]


def sample_with_prob(
    theta: np.ndarray, s: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(actions, pi(a_i = +1 | s)), both (N, 2)."""
    theta, s, u = as_f64(theta), as_f64(s), as_f64(u)
    n = _check(theta, s)
    if u.shape != (n, NUM_JOINTS):
        raise ValueError(f"uniforms have shape {u.shape}; expected {(n, NUM_JOINTS)}")
    a, p = np.empty((n, NUM_JOINTS)), np.empty((n, NUM_JOINTS))
    _act_batch(theta, s, u, a, p)
    return a, p


class LogisticActor:
    """The actor both learners share: theta (N, 2, 3) and action sampling.

    `act` remembers the probabilities it used, so that the learner's update of the
    same transition (same theta, same s) does not compute them again. Learners
    update theta in place and call `stepped`, which invalidates that memory.
    """

    theta: np.ndarray
    _theta_version: int = 0

    def act(self, s_t: np.ndarray, u_t: np.ndarray) -> np.ndarray:
        """Actions (N, 2) for states (N, 3), from uniforms (N, 2)."""
        a_t, p_t = sample_with_prob(self.theta, s_t, u_t)
        self._acted = (s_t, self._theta_version, p_t)
        return a_t

    def prob_t(self, s_t: np.ndarray) -> np.ndarray:
        """pi(a_i = +1 | s_t) at the current theta, (N, 2) (from `act` if it was for s_t)."""
        acted = getattr(self, "_acted", None)
        if acted is not None and acted[0] is s_t and acted[1] == self._theta_version:
            return acted[2]
        return self.prob_plus(s_t)

    def prob_plus(self, s_t: np.ndarray) -> np.ndarray:
        """pi(a_i = +1 | s_t) at the current theta, (N, 2)."""
        return prob_plus(self.theta, s_t)

    def stepped(self, t: int) -> None:
        """Records an in-place update of the state, now at step t (forgets `act`'s memory)."""
        self.t = t
        self._theta_version += 1

    def _check_transition(self, s_t, a_t, r_t, s_tp1, active) -> tuple[np.ndarray, ...]:
        """The update's inputs as contiguous float64 (bool for `active`), shapes checked."""
        n = self.num_trials
        s_t, a_t, r_t, s_tp1 = as_f64(s_t), as_f64(a_t), as_f64(r_t), as_f64(s_tp1)
        for name, x, shape in (
            ("s_t", s_t, (n, STATE_DIM)),
            ("a_t", a_t, (n, NUM_JOINTS)),
            ("r_t", r_t, (n,)),
            ("s_tp1", s_tp1, (n, STATE_DIM)),
        ):
            if x.shape != shape:
                raise ValueError(f"{name} has shape {x.shape}; expected {shape}")
        active = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if active.shape != (n,):
            raise ValueError(f"active has shape {active.shape}; expected ({n},)")
        return s_t, a_t, r_t, s_tp1, active


def greedy_uniforms(seed: int, greedy: bool) -> Callable[[], np.ndarray]:
    """The uniforms (1, 2) a logistic policy samples with: fresh ones from `seed`, or, for
    `greedy`, 0.5 each -- a_i = +1 iff u_i < p_i, so u = 0.5 picks the likelier action."""
    if greedy:
        return lambda: np.full((1, NUM_JOINTS), 0.5)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return lambda: rng.random((1, NUM_JOINTS))

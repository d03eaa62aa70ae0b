"""The paper's logistic policy, one unit per joint (Section 3).

    pi(a_i = +1 | s) = 1 / (1 + exp(-theta_i^T s)),    s = [x1, x2, 1],

with theta = [theta_1; theta_2] in R^6. (The paper prints theta_0 with five
zeros; two joints with three features each make six parameters, which is what
is meant.) The joints' actions are independent given s, so

    grad_{theta_i} log pi(a | s) = ((a_i + 1) / 2 - pi(a_i = +1 | s)) s.

Shapes: theta (N, 2, 3), s (N, 3), a (N, 2), for N trials at once.
"""

from __future__ import annotations

import numpy as np

from rlsnac.spec import NUM_JOINTS, STATE_DIM

#: Policy parameters per trial.
THETA_DIM = NUM_JOINTS * STATE_DIM


def _check(theta: np.ndarray, s: np.ndarray) -> int:
    n = theta.shape[0]
    if theta.shape != (n, NUM_JOINTS, STATE_DIM):
        raise ValueError(f"theta has shape {theta.shape}; expected (N, 2, 3)")
    if s.shape != (n, STATE_DIM):
        raise ValueError(f"state has shape {s.shape}; expected ({n}, 3)")
    return n


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function without overflow for any finite x."""
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def prob_plus(theta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """pi(a_i = +1 | s) for each joint, (N, 2)."""
    _check(theta, s)
    # Written as a product and a sum over the last axis (not einsum/matmul) so
    # that the result for one row does not depend on how many rows there are.
    return sigmoid((theta * s[:, None, :]).sum(axis=-1))


def sample(theta: np.ndarray, s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Actions (N, 2) in {-1, +1} from uniforms u ~ U[0, 1) of shape (N, 2)."""
    return sample_with_prob(theta, s, u)[0]


def sample_with_prob(
    theta: np.ndarray, s: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(actions, pi(a_i = +1 | s)), both (N, 2)."""
    p = prob_plus(theta, s)
    if u.shape != p.shape:
        raise ValueError(f"uniforms have shape {u.shape}; expected {p.shape}")
    return np.where(u < p, 1.0, -1.0), p


def grad_log_prob(
    theta: np.ndarray, s: np.ndarray, a: np.ndarray, p: np.ndarray | None = None
) -> np.ndarray:
    """grad_theta log pi(a | s), flattened to (N, 6) in theta's (joint, feature) order.

    `p` = prob_plus(theta, s) if the caller has it already (it saves a recomputation).
    """
    n = _check(theta, s)
    if a.shape != (n, NUM_JOINTS):
        raise ValueError(f"actions have shape {a.shape}; expected ({n}, 2)")
    coef = 0.5 * (a + 1.0) - (prob_plus(theta, s) if p is None else p)  # (N, 2)
    return (coef[:, :, None] * s[:, None, :]).reshape(n, THETA_DIM)


def log_prob(theta: np.ndarray, s: np.ndarray, a: np.ndarray) -> np.ndarray:
    """log pi(a | s), (N,); used by the finite-difference test of the gradient."""
    logits = (theta * s[:, None, :]).sum(axis=-1)
    # log sigmoid(a * logit), computed as -log(1 + exp(-a * logit)).
    return -np.logaddexp(0.0, -a * logits).sum(axis=-1)


class LogisticActor:
    """The actor both learners share: theta (N, 2, 3) and action sampling.

    `act` remembers the probabilities it used, so that the learner's update of the
    same transition (same theta, same s) does not compute them again.
    """

    theta: np.ndarray

    def act(self, s_t: np.ndarray, u_t: np.ndarray) -> np.ndarray:
        """Actions (N, 2) for states (N, 3), from uniforms (N, 2)."""
        a_t, p_t = sample_with_prob(self.theta, s_t, u_t)
        self._acted = (s_t, self.theta, p_t)
        return a_t

    def grad_log_prob_t(self, s_t: np.ndarray, a_t: np.ndarray) -> np.ndarray:
        """grad log pi(a_t | s_t) at the current theta, (N, 6)."""
        acted = getattr(self, "_acted", None)
        p = acted[2] if acted is not None and acted[0] is s_t and acted[1] is self.theta else None
        return grad_log_prob(self.theta, s_t, a_t, p)

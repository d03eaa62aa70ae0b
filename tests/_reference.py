"""Reference implementations the tests compare the package with: batched, checked
wrappers of the package's one-trial kernels and formulas written out directly. The
package itself never needs them (it runs the row kernels), so they live here.
"""

from __future__ import annotations

import numpy as np

from rlsnac.core import robot
from rlsnac.core.robot import NUM_JOINTS, STATE_DIM
from rlsnac.learners import logistic_policy
from rlsnac.learners.nac import rls_row


def rls_update(
    p_tm1: np.ndarray,
    vw_tm1: np.ndarray,
    z_t: np.ndarray,
    d_t: np.ndarray,
    r_t: np.ndarray,
    beta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of eqs. (5) and (6): (P_{t-1}, [v;w]_{t-1}) -> (P_t, [v;w]_t), new arrays.

    Shapes: p (N, K, K), vw, z, d (N, K), r (N,). The package's `rls_row` per trial.
    """
    n, k = np.shape(z_t)
    if np.shape(p_tm1) != (n, k, k) or np.shape(vw_tm1) != (n, k) or np.shape(d_t) != (n, k):
        raise ValueError(
            f"rls_update shapes P{np.shape(p_tm1)} vw{np.shape(vw_tm1)} z{np.shape(z_t)} "
            f"d{np.shape(d_t)} do not agree; expected P (N, K, K), vw/z/d (N, K)"
        )
    if np.shape(r_t) != (n,):
        raise ValueError(f"rewards have shape {np.shape(r_t)}; expected ({n},)")
    p_t = np.array(p_tm1, dtype=np.float64)
    vw_t = np.array(vw_tm1, dtype=np.float64)
    f64 = logistic_policy.as_f64
    z, d, r = f64(z_t), f64(d_t), f64(r_t)
    for row in range(n):
        rls_row(p_t[row], vw_t[row], z[row], d[row], float(r[row]), float(beta))
    return p_t, vw_t


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function without overflow for any finite x."""
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def grad_log_prob(
    theta: np.ndarray, s: np.ndarray, a: np.ndarray, p: np.ndarray | None = None
) -> np.ndarray:
    """grad_theta log pi(a | s) of the logistic policy (`rlsnac.learners.logistic_policy`),
    flattened to (N, 6) in theta's (joint, feature) order: the package's `grad_row` per
    trial. `p` = prob_plus(theta, s) if the caller has it already.
    """
    theta, s, a = (logistic_policy.as_f64(x) for x in (theta, s, a))
    n = theta.shape[0]
    if theta.shape != (n, NUM_JOINTS, STATE_DIM) or s.shape != (n, STATE_DIM):
        raise ValueError(f"theta {theta.shape} / state {s.shape}; expected (N, 2, 3) / (N, 3)")
    if a.shape != (n, NUM_JOINTS):
        raise ValueError(f"actions have shape {a.shape}; expected ({n}, 2)")
    p = logistic_policy.prob_plus(theta, s) if p is None else logistic_policy.as_f64(p)
    g = np.empty((n, logistic_policy.THETA_DIM))
    for row in range(n):
        logistic_policy.grad_row(s[row], a[row], p[row], g[row])
    return g


def log_prob(theta: np.ndarray, s: np.ndarray, a: np.ndarray) -> np.ndarray:
    """log pi(a | s), (N,); used by the finite-difference test of the gradient."""
    logits = (theta * s[:, None, :]).sum(axis=-1)
    # log sigmoid(a * logit), computed as -log(1 + exp(-a * logit)).
    return -np.logaddexp(0.0, -a * logits).sum(axis=-1)


def discrete_of(directions: np.ndarray) -> int:
    """The discrete action 0..3 of turn directions (2,) in {-1, +1}: the inverse of
    `rlsnac.sims.gym_env.directions_of`."""
    d = np.asarray(directions)
    return int(sum(1 << i for i in range(robot.NUM_JOINTS) if d[i] > 0))

r"""RLS-based natural actor-critic, exactly as Park, Kim & Kang (2005) state it.

J. Park, J. Kim and D. Kang, "An RLS-Based Natural Actor-Critic Algorithm for
Locomotion of a Two-Linked Robot Arm", Computational Intelligence and Security
(CIS 2005), LNAI 3801, Springer, 2005, pp. 65-72. Section 2.2, eqs. (3), (5), (6).

Critic features phi(s) = s = [x1, x2, 1] (value V_v(s) = phi(s)^T v) and the
compatible features g_t = grad_theta log pi(a_t | s_t) (advantage
A_w(s, a) = g^T w). With

    x_t = [phi(s_t); g_t]                       (9,)   regressor of the trace
    d_t = [phi(s_t) - gamma phi(s_{t+1}); g_t]  (9,)   TD "difference" features

the paper's Section 2.2 defines

    z_0 = x_0,              z_t = gamma lambda z_{t-1} + x_t              (t >= 1)
    M_0 = delta I + z_0 d_0^T,   M_t = beta M_{t-1} + z_t d_t^T            (t >= 1)
    b_0 = z_0 r_0,               b_t = beta b_{t-1} + z_t r_t
    [v_t; w_t] = M_t^{-1} b_t,   P_t = M_t^{-1}

and computes it recursively (eq. 5, by the matrix inversion lemma, and eq. 6):

    K_t = P_{t-1} z_t / (beta + d_t^T P_{t-1} z_t)                         (5)
    P_t = (P_{t-1} - P_{t-1} z_t d_t^T P_{t-1} / (beta + d_t^T P_{t-1} z_t)) / beta
    [v_t; w_t] = [v_{t-1}; w_{t-1}] + K_t (r_t - d_t^T [v_{t-1}; w_{t-1}])  (6)

t = 0 is the same recursion with beta replaced by 1, P_{-1} = I / delta and
[v_{-1}; w_{-1}] = 0: Sherman-Morrison then gives exactly P_0 = (delta I + z_0
d_0^T)^{-1} and [v_0; w_0] = P_0 z_0 r_0 = M_0^{-1} b_0 (tested against the
direct solve). The actor follows the natural gradient (eq. 3):

    theta_{t+1} = clip(theta_t + alpha w_t, -M, M)

g_t is evaluated with theta_t, the parameters that chose a_t. The regressors
of earlier steps are not recomputed after theta changes (the paper does not).

Shapes: N trials at once; theta (N, 2, 3), P (N, 9, 9), vw and z (N, 9), all
views into one state row per trial (`rlsnac.learners.base.RowLearner`).

The maths is written once, for one trial, in `rls_row` (5, 6) and `nac_row`
(the whole step), compiled with numba; `nac_step` / `nac_healthy` are its
fixed-signature entry points, which `RLSNAC.update` runs over the batch and the
compiled kinematic loop (`rlsnac.training.kinematic_loop`) calls directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from rlsnac.core import validation
from rlsnac.core.robot import NUM_JOINTS, STATE_DIM
from rlsnac.learners import logistic_policy
from rlsnac.learners.base import (
    HEALTHY_SIGNATURE,
    STEP_SIGNATURE,
    RowLearner,
    row_kernel,
    row_within,
)


@dataclass(frozen=True)
class NACConfig:
    """RLS-based natural actor-critic; defaults are the paper's (Section 3)."""

    alpha: float = 3e-4
    """Actor learning rate: theta <- theta + alpha w  (eq. 3). Must be > 0."""
    beta: float = 0.99
    """RLS forgetting factor, in (0, 1]; 1 = no forgetting."""
    gamma: float = 0.99
    """Discount rate, in (0, 1)."""
    lam: float = 0.5
    """Eligibility trace decay lambda, in [0, 1]."""
    delta: float = 10.0
    """M_0 = delta I + z_0 d_0^T initialisation constant, > 0."""
    bound: float = 100.0
    """Bound M on the magnitude of each actor parameter, > 0."""

    def __post_init__(self):
        check_paper_fields(self)


def check_paper_fields(c) -> None:
    """The paper's parameters' ranges (NACConfig, and the learners that extend it)."""
    validation.positive("alpha", c.alpha)
    validation.in_range("beta", c.beta, 0.0, 1.0, True, False)
    validation.in_range("gamma", c.gamma, 0.0, 1.0, True, True)
    validation.in_range("lam", c.lam, 0.0, 1.0, False, False)
    validation.positive("delta", c.delta)
    validation.positive("bound", c.bound)


#: Critic parameters: v (3, state value) then w (6, natural gradient).
CRITIC_DIM = STATE_DIM + logistic_policy.THETA_DIM


@njit(cache=True, error_model="numpy")
def rls_row(
    p: np.ndarray, vw: np.ndarray, z_t: np.ndarray, d_t: np.ndarray, r_t: float, beta: float
) -> None:
    """Eqs. (5) and (6) for one trial, in place: (P_{t-1}, [v;w]_{t-1}) -> (P_t, [v;w]_t)."""
    k = z_t.shape[0]
    pz = np.empty(k)  # P_{t-1} z_t
    dp = np.zeros(k)  # d_t^T P_{t-1}
    denom = beta  # beta + d_t^T P_{t-1} z_t
    td = r_t  # r_t - d_t^T [v;w]_{t-1}
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += p[i, j] * z_t[j]
            dp[j] += d_t[i] * p[i, j]
        pz[i] = acc
    for i in range(k):
        denom += d_t[i] * pz[i]
        td -= d_t[i] * vw[i]
    for i in range(k):
        gain = pz[i] / denom  # K_t
        for j in range(k):
            p[i, j] = (p[i, j] - gain * dp[j]) / beta
        vw[i] += gain * td


@njit(cache=True, error_model="numpy")
def nac_row(
    theta: np.ndarray,
    p: np.ndarray,
    vw: np.ndarray,
    z: np.ndarray,
    s_t: np.ndarray,
    a_t: np.ndarray,
    prob_t: np.ndarray,
    r_t: float,
    s_tp1: np.ndarray,
    first: bool,
    gamma: float,
    lam: float,
    beta: float,
    alpha: float,
    bound: float,
) -> None:
    """One RLS-NAC step for one trial, in place: critic (5, 6), then actor (3).

    theta (2, 3), p (9, 9), vw (9,), z (9,); prob_t = pi(a_i = +1 | s_t) under the
    theta that chose a_t.
    """
    m = s_t.shape[0]
    x_t = np.empty(z.shape[0])
    d_t = np.empty(z.shape[0])
    for j in range(m):
        x_t[j] = s_t[j]
        d_t[j] = s_t[j] - gamma * s_tp1[j]
    logistic_policy.grad_row(s_t, a_t, prob_t, x_t[m:])
    # Element loops, not `d_t[m:] = x_t[m:]`: an array copied into a slice makes numba
    # compile a formatted shape-mismatch error (~3 s of a cold compile).
    for j in range(m, z.shape[0]):
        d_t[j] = x_t[j]
    if first:
        for j in range(z.shape[0]):
            z[j] = x_t[j]
        b = 1.0
    else:
        for j in range(z.shape[0]):
            z[j] = gamma * lam * z[j] + x_t[j]
        b = beta
    rls_row(p, vw, z, d_t, r_t, b)
    for i in range(theta.shape[0]):
        for j in range(m):
            theta[i, j] = min(max(theta[i, j] + alpha * vw[m + i * m + j], -bound), bound)


class NACConstants(NamedTuple):
    """The constants of `nac_row`, in the order of the learner's `cfg` array."""

    gamma: float
    lam: float
    beta: float
    alpha: float
    bound: float


#: Where each constant sits in `cfg` (the kernel reads cfg[GAMMA], ...).
GAMMA, LAM, BETA, ALPHA, BOUND = (NACConstants._fields.index(f) for f in NACConstants._fields)
#: The trial's state row: theta (6), then P (81), [v; w] (9), z (9).
_P0, _VW0, _Z0 = (
    logistic_policy.THETA_DIM,
    logistic_policy.THETA_DIM + CRITIC_DIM**2,
    logistic_policy.THETA_DIM + CRITIC_DIM**2 + CRITIC_DIM,
)
_END = _Z0 + CRITIC_DIM


@row_kernel(STEP_SIGNATURE)
def nac_step(state, cfg, s_t, a_t, prob_t, r_t, s_tp1, first):
    """`nac_row` on one trial's state row (the learner's fixed-signature step)."""
    nac_row(
        state[:_P0].reshape((NUM_JOINTS, STATE_DIM)),
        state[_P0:_VW0].reshape((CRITIC_DIM, CRITIC_DIM)),
        state[_VW0:_Z0],
        state[_Z0:_END],
        s_t, a_t, prob_t, r_t, s_tp1, first,
        cfg[GAMMA], cfg[LAM], cfg[BETA], cfg[ALPHA], cfg[BOUND],
    )  # fmt: skip


@row_kernel(HEALTHY_SIGNATURE)
def nac_healthy(state, cfg, limit):
    """P and [v; w] are finite and <= limit: z is bounded by construction (|features|
    <= 1, so |z| <= 1 / (1 - gamma lambda)), and theta = clip(theta + alpha w) is
    non-finite only if w is."""
    return row_within(state[_P0:_VW0], limit) and row_within(state[_VW0:_Z0], limit)


class RLSNAC(RowLearner):
    """N independent RLS-NAC learners (see the module docstring)."""

    config_type = NACConfig
    layout = {
        "theta": (NUM_JOINTS, STATE_DIM),
        "p": (CRITIC_DIM, CRITIC_DIM),
        "vw": (CRITIC_DIM,),
        "z": (CRITIC_DIM,),
    }
    step_kernel = nac_step
    healthy_kernel = nac_healthy

    @property
    def kernel_config(self) -> NACConstants:
        c = self.config
        return NACConstants(gamma=c.gamma, lam=c.lam, beta=c.beta, alpha=c.alpha, bound=c.bound)

    def initial_row(self) -> np.ndarray:
        """theta_0 = 0, P_{-1} = I / delta, [v; w]_{-1} = 0, z = 0."""
        row = np.zeros(_END)
        row[_P0:_VW0] = (np.eye(CRITIC_DIM) / self.config.delta).ravel()
        return row

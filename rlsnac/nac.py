r"""RLS-based natural actor-critic, exactly as Park, Kim & Kang (2005) state it.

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

Shapes: N trials at once; theta (N, 2, 3), P (N, 9, 9), vw and z (N, 9).
"""

from __future__ import annotations

import numpy as np

from rlsnac import policy
from rlsnac.config import NACConfig
from rlsnac.spec import NUM_JOINTS, STATE_DIM

#: Critic parameters: v (3, state value) then w (6, natural gradient).
CRITIC_DIM = STATE_DIM + policy.THETA_DIM


def rls_update(
    p_tm1: np.ndarray,
    vw_tm1: np.ndarray,
    z_t: np.ndarray,
    d_t: np.ndarray,
    r_t: np.ndarray,
    beta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of eqs. (5) and (6): (P_{t-1}, [v;w]_{t-1}) -> (P_t, [v;w]_t).

    Shapes: p (N, 9, 9), vw, z, d (N, 9), r (N,). Products are written as
    broadcasts and last-axis sums so that each trial's numbers do not depend
    on how many trials are batched.
    """
    n, k = z_t.shape
    if p_tm1.shape != (n, k, k) or vw_tm1.shape != (n, k) or d_t.shape != (n, k):
        raise ValueError(
            f"rls_update shapes P{p_tm1.shape} vw{vw_tm1.shape} z{z_t.shape} d{d_t.shape}"
            " do not agree; expected P (N, K, K), vw/z/d (N, K)"
        )
    if r_t.shape != (n,):
        raise ValueError(f"rewards have shape {r_t.shape}; expected ({n},)")
    pz = (p_tm1 * z_t[:, None, :]).sum(axis=-1)  # P_{t-1} z_t
    dp = (d_t[:, :, None] * p_tm1).sum(axis=1)  # d_t^T P_{t-1}
    denom = beta + (d_t * pz).sum(axis=-1)  # beta + d_t^T P_{t-1} z_t
    gain = pz / denom[:, None]  # K_t
    p_t = (p_tm1 - gain[:, :, None] * dp[:, None, :]) / beta
    td = r_t - (d_t * vw_tm1).sum(axis=-1)
    vw_t = vw_tm1 + gain * td[:, None]
    return p_t, vw_t


def rows_within(limit: float, *arrays: np.ndarray) -> np.ndarray:
    """(N,) bool: row n of every array is finite and bounded by `limit` in magnitude."""
    ok = None
    for x in arrays:
        # NaN compares False and inf exceeds any finite limit: one test covers both.
        row = (np.abs(x) <= limit).reshape(x.shape[0], -1).all(axis=1)
        ok = row if ok is None else ok & row
    return ok


class RLSNAC(policy.LogisticActor):
    """N independent RLS-NAC learners (see the module docstring)."""

    def __init__(self, config: NACConfig, num_trials: int):
        if not isinstance(config, NACConfig):
            raise ValueError(f"RLSNAC needs an NACConfig, got {type(config).__name__}")
        self.config = config
        self.num_trials = int(num_trials)
        n = self.num_trials
        self.theta = np.zeros((n, NUM_JOINTS, STATE_DIM))
        self.p = np.tile(np.eye(CRITIC_DIM) / config.delta, (n, 1, 1))  # P_{-1}
        self.vw = np.zeros((n, CRITIC_DIM))
        self.z = np.zeros((n, CRITIC_DIM))
        self.t = 0

    def update(
        self,
        s_t: np.ndarray,
        a_t: np.ndarray,
        r_t: np.ndarray,
        s_tp1: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """Critic (5, 6) then actor (3) after the transition (s_t, a_t, r_t, s_{t+1}).

        `active` (N,) bool: rows that are False keep their state (stopped trials).
        """
        cfg = self.config
        g_t = self.grad_log_prob_t(s_t, a_t)
        x_t = np.concatenate([s_t, g_t], axis=1)
        d_t = np.concatenate([s_t - cfg.gamma * s_tp1, g_t], axis=1)
        if self.t == 0:
            z_t = x_t
            beta = 1.0
        else:
            z_t = cfg.gamma * cfg.lam * self.z + x_t
            beta = cfg.beta
        # Overflow here is caught by the trainer's healthy() check at this very
        # step and recorded; numpy's own warning would only be noise.
        with np.errstate(over="ignore", invalid="ignore"):
            p_t, vw_t = rls_update(self.p, self.vw, z_t, d_t, np.asarray(r_t, np.float64), beta)
        w_t = vw_t[:, STATE_DIM:].reshape(self.num_trials, NUM_JOINTS, STATE_DIM)
        theta = np.clip(self.theta + cfg.alpha * w_t, -cfg.bound, cfg.bound)
        if active is not None and not active.all():
            keep = ~active
            z_t[keep], p_t[keep], vw_t[keep], theta[keep] = (
                self.z[keep],
                self.p[keep],
                self.vw[keep],
                self.theta[keep],
            )
        self.z, self.p, self.vw, self.theta = z_t, p_t, vw_t, theta
        self.t += 1

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's learner state is finite and <= limit in size.

        P and [v; w] are checked: z is bounded by construction (|features| <= 1, so
        |z| <= 1 / (1 - gamma lambda)), and theta = clip(theta + alpha w) is non-finite
        only if w is.
        """
        return rows_within(limit, self.p, self.vw)

    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "theta": self.theta.copy(),
            "p": self.p.copy(),
            "vw": self.vw.copy(),
            "z": self.z.copy(),
            "t": np.array(self.t),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.theta = np.array(state["theta"], dtype=np.float64)
        self.p = np.array(state["p"], dtype=np.float64)
        self.vw = np.array(state["vw"], dtype=np.float64)
        self.z = np.array(state["z"], dtype=np.float64)
        self.t = int(state["t"])

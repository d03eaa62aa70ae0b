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

The maths is written once, for one trial, in `rls_row` (5, 6) and `nac_row`
(the whole step), compiled with numba; `RLSNAC.update` runs them over the
batch, and the compiled kinematic loop (`rlsnac.fused`) calls them directly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rlsnac import policy
from rlsnac.config import NACConfig
from rlsnac.spec import NUM_JOINTS, STATE_DIM

#: Critic parameters: v (3, state value) then w (6, natural gradient).
CRITIC_DIM = STATE_DIM + policy.THETA_DIM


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
    policy.grad_row(s_t, a_t, prob_t, x_t[m:])
    d_t[m:] = x_t[m:]
    if first:
        z[:] = x_t
        b = 1.0
    else:
        for j in range(z.shape[0]):
            z[j] = gamma * lam * z[j] + x_t[j]
        b = beta
    rls_row(p, vw, z, d_t, r_t, b)
    for i in range(theta.shape[0]):
        for j in range(m):
            theta[i, j] = min(max(theta[i, j] + alpha * vw[m + i * m + j], -bound), bound)


@njit(cache=True, error_model="numpy")
def _nac_batch(theta, p, vw, z, s_t, a_t, prob_t, r_t, s_tp1, active, first, cfg):
    gamma, lam, beta, alpha, bound = cfg
    for k in range(theta.shape[0]):
        if active[k]:
            nac_row(
                theta[k],
                p[k],
                vw[k],
                z[k],
                s_t[k],
                a_t[k],
                prob_t[k],
                r_t[k],
                s_tp1[k],
                first,
                gamma,
                lam,
                beta,
                alpha,
                bound,
            )


@njit(cache=True, error_model="numpy")
def _rls_batch(p, vw, z, d, r, beta):
    for k in range(p.shape[0]):
        rls_row(p[k], vw[k], z[k], d[k], r[k], beta)


def rls_update(
    p_tm1: np.ndarray,
    vw_tm1: np.ndarray,
    z_t: np.ndarray,
    d_t: np.ndarray,
    r_t: np.ndarray,
    beta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of eqs. (5) and (6): (P_{t-1}, [v;w]_{t-1}) -> (P_t, [v;w]_t), new arrays.

    Shapes: p (N, K, K), vw, z, d (N, K), r (N,).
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
    f64 = policy.as_f64
    _rls_batch(p_t, vw_t, f64(z_t), f64(d_t), f64(r_t), float(beta))
    return p_t, vw_t


@njit(cache=True, error_model="numpy")
def row_within(x: np.ndarray, limit: float) -> bool:
    """Every entry of x is finite and <= limit in magnitude (NaN compares False)."""
    for v in x.ravel():
        if not abs(v) <= limit:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _rows_within_batch(x: np.ndarray, limit: float, ok: np.ndarray) -> None:
    for k in range(x.shape[0]):
        ok[k] &= row_within(x[k], limit)


def rows_within(limit: float, *arrays: np.ndarray) -> np.ndarray:
    """(N,) bool: row n of every array is finite and bounded by `limit` in magnitude
    (the same `row_within` test the compiled kinematic loop applies)."""
    ok = np.ones(np.shape(arrays[0])[0], dtype=bool)
    for x in arrays:
        x = np.ascontiguousarray(x, dtype=np.float64)
        _rows_within_batch(x.reshape(x.shape[0], -1), float(limit), ok)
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

    @property
    def kernel_config(self) -> tuple[float, float, float, float, float]:
        """(gamma, lambda, beta, alpha, M), the constants of `nac_row`."""
        c = self.config
        return (c.gamma, c.lam, c.beta, c.alpha, c.bound)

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
        Overflow (covariance wind-up) gives inf/NaN silently; the trainer's
        healthy() check catches it at this very step and records it.
        """
        prob_t = self.prob_t(s_t)
        s_t, a_t, r_t, s_tp1, active = self._check_transition(s_t, a_t, r_t, s_tp1, active)
        _nac_batch(
            self.theta,
            self.p,
            self.vw,
            self.z,
            s_t,
            a_t,
            prob_t,
            r_t,
            s_tp1,
            active,
            self.t == 0,
            self.kernel_config,
        )
        self.stepped(self.t + 1)

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's learner state is finite and <= limit in size.

        P and [v; w] are checked: z is bounded by construction (|features| <= 1, so
        |z| <= 1 / (1 - gamma lambda)), and theta = clip(theta + alpha w) is non-finite
        only if w is.
        """
        # The compiled kinematic loop (`rlsnac.fused._nac_chunk`) checks the same two.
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
        self.stepped(int(state["t"]))

r"""Stochastic gradient ascent (SGA) of Kimura & Kobayashi, the paper's ref. [8].

The same logistic policy as RLS-NAC (see `rlsnac.policy`). Per step:

    e_t = grad_theta log pi(a_t | s_t)                    eligibility
    D_t = e_t + gamma_e D_{t-1},   D_{-1} = 0               eligibility trace
    theta_{t+1} = clip(theta_t + alpha_s (r_t - b_t) D_t, -M, M)
    b_{t+1} = b_t + rho (r_t - b_t),   b_0 = 0              reinforcement baseline

b_t is a running average of the rewards *before* r_t, so the reinforcement
r_t - b_t does not include the reward it judges.

Shapes: theta (N, 2, 3), trace (N, 6), baseline (N,). The step is written once,
for one trial, in `sga_row` (compiled with numba), as in `rlsnac.nac`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rlsnac import policy
from rlsnac.config import SGAConfig
from rlsnac.nac import rows_within
from rlsnac.spec import NUM_JOINTS, STATE_DIM


@njit(cache=True, error_model="numpy")
def sga_row(
    theta: np.ndarray,
    trace: np.ndarray,
    baseline: np.ndarray,
    s_t: np.ndarray,
    a_t: np.ndarray,
    prob_t: np.ndarray,
    r_t: float,
    gamma_e: float,
    alpha: float,
    rho: float,
    bound: float,
) -> None:
    """One SGA step for one trial, in place: theta (2, 3), trace (6,), baseline (1,)."""
    e_t = np.empty(trace.shape[0])
    policy.grad_row(s_t, a_t, prob_t, e_t)
    reinforcement = r_t - baseline[0]
    step = alpha * reinforcement
    m = s_t.shape[0]
    for i in range(theta.shape[0]):
        for j in range(m):
            q = i * m + j
            trace[q] = e_t[q] + gamma_e * trace[q]
            theta[i, j] = min(max(theta[i, j] + step * trace[q], -bound), bound)
    baseline[0] += rho * reinforcement


@njit(cache=True, error_model="numpy")
def _sga_batch(theta, trace, baseline, s_t, a_t, prob_t, r_t, active, cfg):
    gamma_e, alpha, rho, bound = cfg
    for k in range(theta.shape[0]):
        if active[k]:
            sga_row(
                theta[k],
                trace[k],
                baseline[k : k + 1],
                s_t[k],
                a_t[k],
                prob_t[k],
                r_t[k],
                gamma_e,
                alpha,
                rho,
                bound,
            )


class SGA(policy.LogisticActor):
    """N independent SGA learners."""

    def __init__(self, config: SGAConfig, num_trials: int):
        if not isinstance(config, SGAConfig):
            raise ValueError(f"SGA needs an SGAConfig, got {type(config).__name__}")
        self.config = config
        self.num_trials = int(num_trials)
        n = self.num_trials
        self.theta = np.zeros((n, NUM_JOINTS, STATE_DIM))
        self.trace = np.zeros((n, policy.THETA_DIM))
        self.baseline = np.zeros(n)
        self.t = 0

    @property
    def kernel_config(self) -> tuple[float, float, float, float]:
        """(gamma_e, alpha_s, rho, M), the constants of `sga_row`."""
        c = self.config
        return (c.trace, c.alpha, c.baseline_rate, c.bound)

    def update(
        self,
        s_t: np.ndarray,
        a_t: np.ndarray,
        r_t: np.ndarray,
        s_tp1: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """One SGA step; `s_tp1` is unused (kept so both learners share one signature)."""
        prob_t = self.prob_t(s_t)
        s_t, a_t, r_t, s_tp1, active = self._check_transition(s_t, a_t, r_t, s_tp1, active)
        _sga_batch(
            self.theta, self.trace, self.baseline, s_t, a_t, prob_t, r_t, active, self.kernel_config
        )
        self.stepped(self.t + 1)

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's learner state is finite and <= limit in size.

        theta and the baseline are checked: the trace is bounded by construction
        (|e_t| <= |s| <= sqrt(3), so |D| <= sqrt(3) / (1 - gamma_e)), and a non-finite
        reward or baseline reaches theta in the same step.
        """
        # The compiled kinematic loop (`rlsnac.fused._sga_chunk`) checks the same two.
        return rows_within(limit, self.theta, self.baseline)

    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "theta": self.theta.copy(),
            "trace": self.trace.copy(),
            "baseline": self.baseline.copy(),
            "t": np.array(self.t),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.theta = np.array(state["theta"], dtype=np.float64)
        self.trace = np.array(state["trace"], dtype=np.float64)
        self.baseline = np.array(state["baseline"], dtype=np.float64)
        self.stepped(int(state["t"]))

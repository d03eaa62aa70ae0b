r"""Stochastic gradient ascent (SGA) of Kimura & Kobayashi, the paper's ref. [8].

The same logistic policy as RLS-NAC (see `rlsnac.policy`). Per step:

    e_t = grad_theta log pi(a_t | s_t)                    eligibility
    D_t = e_t + gamma_e D_{t-1},   D_{-1} = 0               eligibility trace
    theta_{t+1} = clip(theta_t + alpha_s (r_t - b_t) D_t, -M, M)
    b_{t+1} = b_t + rho (r_t - b_t),   b_0 = 0              reinforcement baseline

b_t is a running average of the rewards *before* r_t, so the reinforcement
r_t - b_t does not include the reward it judges.

Shapes: theta (N, 2, 3), trace (N, 6), baseline (N,).
"""

from __future__ import annotations

import numpy as np

from rlsnac import policy
from rlsnac.config import SGAConfig
from rlsnac.nac import rows_within
from rlsnac.spec import NUM_JOINTS, STATE_DIM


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

    def update(
        self,
        s_t: np.ndarray,
        a_t: np.ndarray,
        r_t: np.ndarray,
        s_tp1: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """One SGA step; `s_tp1` is unused (kept so both learners share one signature)."""
        del s_tp1
        cfg = self.config
        r_t = np.asarray(r_t, dtype=np.float64)
        if r_t.shape != (self.num_trials,):
            raise ValueError(f"rewards have shape {r_t.shape}; expected ({self.num_trials},)")
        e_t = self.grad_log_prob_t(s_t, a_t)
        trace_t = e_t + cfg.trace * self.trace
        reinforcement = r_t - self.baseline
        step = (cfg.alpha * reinforcement)[:, None] * trace_t
        theta = np.clip(
            self.theta + step.reshape(self.num_trials, NUM_JOINTS, STATE_DIM),
            -cfg.bound,
            cfg.bound,
        )
        baseline = self.baseline + cfg.baseline_rate * reinforcement
        if active is not None and not active.all():
            keep = ~active
            trace_t[keep], theta[keep], baseline[keep] = (
                self.trace[keep],
                self.theta[keep],
                self.baseline[keep],
            )
        self.trace, self.theta, self.baseline = trace_t, theta, baseline
        self.t += 1

    def healthy(self, limit: float) -> np.ndarray:
        """(N,) bool: the trial's learner state is finite and <= limit in size.

        theta and the baseline are checked: the trace is bounded by construction
        (|e_t| <= |s| <= sqrt(3), so |D| <= sqrt(3) / (1 - gamma_e)), and a non-finite
        reward or baseline reaches theta in the same step.
        """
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
        self.t = int(state["t"])

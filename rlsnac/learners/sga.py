r"""Stochastic gradient ascent (SGA) of Kimura & Kobayashi, the paper's ref. [8].

The same logistic policy as RLS-NAC (see `rlsnac.learners.logistic_policy`). Per step:

    e_t = grad_theta log pi(a_t | s_t)                    eligibility
    D_t = e_t + gamma_e D_{t-1},   D_{-1} = 0               eligibility trace
    theta_{t+1} = clip(theta_t + alpha_s (r_t - b_t) D_t, -M, M)
    b_{t+1} = b_t + rho (r_t - b_t),   b_0 = 0              reinforcement baseline

b_t is a running average of the rewards *before* r_t, so the reinforcement
r_t - b_t does not include the reward it judges.

H. Kimura and S. Kobayashi, "Reinforcement learning for continuous action
using stochastic gradient ascent", Intelligent Autonomous Systems 5, 1998.

Shapes: theta (N, 2, 3), trace (N, 6), baseline (N,), views into one state row
per trial (`rlsnac.learners.base.RowLearner`). The step is written once, for one
trial, in `sga_row` (compiled with numba), as in `rlsnac.learners.nac`.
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
class SGAConfig:
    """Kimura's stochastic gradient ascent with an eligibility trace and a
    reinforcement baseline. Defaults chosen by the sweep in docs/reproduction.md
    ("Choosing SGA's defaults")."""

    alpha: float = 0.02
    """Learning rate alpha_s: theta <- theta + alpha_s (r_t - b_t) D_t. Must be > 0."""
    trace: float = 0.95
    """Eligibility-trace discount gamma_e in D_t = e_t + gamma_e D_{t-1}, in [0, 1)."""
    baseline_rate: float = 0.003
    """Step size rho of the baseline b_t <- b_{t-1} + rho (r_t - b_{t-1}), in (0, 1]."""
    bound: float = 100.0
    """Bound M on the magnitude of each actor parameter, > 0 (as for RLS-NAC)."""

    def __post_init__(self):
        validation.positive("alpha", self.alpha)
        validation.in_range("trace", self.trace, 0.0, 1.0, False, True)
        validation.in_range("baseline_rate", self.baseline_rate, 0.0, 1.0, True, False)
        validation.positive("bound", self.bound)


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
    logistic_policy.grad_row(s_t, a_t, prob_t, e_t)
    reinforcement = r_t - baseline[0]
    step = alpha * reinforcement
    m = s_t.shape[0]
    for i in range(theta.shape[0]):
        for j in range(m):
            q = i * m + j
            trace[q] = e_t[q] + gamma_e * trace[q]
            theta[i, j] = min(max(theta[i, j] + step * trace[q], -bound), bound)
    baseline[0] += rho * reinforcement


class SGAConstants(NamedTuple):
    """The constants of `sga_row`, in the order of the learner's `cfg` array."""

    trace: float
    alpha: float
    rho: float
    bound: float


#: Where each constant sits in `cfg` (the kernel reads cfg[TRACE], ...).
TRACE, ALPHA, RHO, BOUND = (SGAConstants._fields.index(f) for f in SGAConstants._fields)
#: The trial's state row: theta (6), then the trace D (6), then the baseline b (1).
_D0 = logistic_policy.THETA_DIM
_B0 = 2 * logistic_policy.THETA_DIM


@row_kernel(STEP_SIGNATURE)
def sga_step(state, cfg, s_t, a_t, prob_t, r_t, s_tp1, first):
    """`sga_row` on one trial's state row (s_tp1 and first are not needed by SGA)."""
    sga_row(
        state[:_D0].reshape((NUM_JOINTS, STATE_DIM)),
        state[_D0:_B0],
        state[_B0 : _B0 + 1],
        s_t, a_t, prob_t, r_t,
        cfg[TRACE], cfg[ALPHA], cfg[RHO], cfg[BOUND],
    )  # fmt: skip


@row_kernel(HEALTHY_SIGNATURE)
def sga_healthy(state, cfg, limit):
    """theta and the baseline are finite and <= limit: the trace is bounded by
    construction (|e_t| <= |s| <= sqrt(3), so |D| <= sqrt(3) / (1 - gamma_e)), and a
    non-finite reward or baseline reaches theta in the same step."""
    return row_within(state[:_D0], limit) and row_within(state[_B0 : _B0 + 1], limit)


class SGA(RowLearner):
    """N independent SGA learners."""

    config_type = SGAConfig
    layout = {
        "theta": (NUM_JOINTS, STATE_DIM),
        "trace": (logistic_policy.THETA_DIM,),
        "baseline": (),
    }
    step_kernel = sga_step
    healthy_kernel = sga_healthy

    @property
    def kernel_config(self) -> SGAConstants:
        c = self.config
        return SGAConstants(trace=c.trace, alpha=c.alpha, rho=c.baseline_rate, bound=c.bound)

    def initial_row(self) -> np.ndarray:
        """theta_0 = 0, D_{-1} = 0, b_0 = 0."""
        return np.zeros(_B0 + 1)

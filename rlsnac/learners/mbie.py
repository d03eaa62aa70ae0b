r"""Model-based RL with optimism under uncertainty: MBIE-EB on a grid of the joint angles.

The crawler's state space is small: two joint angles, each moved by 12 deg +- 4 deg per
step within a 39 deg (shoulder) and a 130 deg (elbow) range, so the angles live near a
lattice of 12 deg steps with some 4 x 11 points. Instead of a policy gradient, this
learner counts what it sees on a grid of cells matched to that lattice, plans on the
resulting model and acts greedily on the plan, with optimism where it knows little.

Cells. Joint i's normalized angle x_i in [-1, 1] falls in cell
i_i = min(floor((x_i + 1) b_i / 2), b_i - 1) of b_i = max(1, round(span_i / deg_i)) cells
(spans 39 and 130 deg; fine grid: deg = shoulder_deg, elbow_deg, 13 x 22 cells at the
defaults 3 and 6 deg); the state is c = i_1 b_2 + i_2. Actions are the four direction
pairs, a = bit i set when joint i raises (as `rlsnac.learners.qlearn`). One step turns a
joint by at most 12 + 4 = 16 deg in the action's direction, so the next cell is
c_{t+1} = (i_1 + g_1 d_1, i_2 + g_2 d_2) with g_i = +-1 the direction and
0 <= d_i <= W_i = ceil(16 deg / cell width_i); a move beyond that, or against the
action (possible in MuJoCo only, where a servo lags or overshoots), is counted at the
window's edge. A coarse grid (`coarsen` times the fine cells' size) has its own model.

Model (Dyna's: R. S. Sutton, "Integrated architectures for learning, planning, and
reacting based on approximating dynamic programming", Proc. 7th ICML, 1990, pp. 216-224),
from counts: after the transition (s_t, a_t, r_t, s_{t+1}), c = cell(s_t),
c' = cell(s_{t+1}),

    n_t(c, a_t)        = n_{t-1}(c, a_t) + 1
    rsum_t(c, a_t)     = rsum_{t-1}(c, a_t) + r_t
    n_t(c, a_t, c')    = n_{t-1}(c, a_t, c') + 1,
    R_t(c, a) = rsum_t(c, a) / n_t(c, a),   P_t(c' | c, a) = n_t(c, a, c') / n_t(c, a).

Planning: value iteration on the optimistic model of MBIE-EB (A. L. Strehl, M. L.
Littman, "An analysis of model-based Interval Estimation for Markov Decision Processes",
J. Computer and System Sciences 74(8), 2008, pp. 1309-1331, Section 4: the exploration
bonus beta / sqrt(n)):

    Q_t(c, a) = V_max                                                   if n_t(c, a) = 0,
    Q_t(c, a) = R_t(c, a) + beta / sqrt(n_t(c, a))
                + gamma sum_c' P_t(c' | c, a) V_t(c')                   otherwise,
    V_t(c)    = max_a Q_t(c, a),        V_max = r_max / (1 - gamma),

so an untried pair is worth the most any pair could be worth, the R-max rule (R. I.
Brafman, M. Tennenholtz, "R-max - a general polynomial time algorithm for near-optimal
reinforcement learning", J. Machine Learning Research 3, 2002, pp. 213-231), and a tried
one its estimate plus a bonus that shrinks like 1 / sqrt(n). This is the coarse level's
operator (and the fine one's without a coarse level, with n_t(c, a) < known in place of
n_t(c, a) = 0: R-max's m). With a coarse level, the fine one backs off to it:

    Q_t(c, a) = Q_t^coarse(C(c), a)                                    if n_t(c, a) < known,

C(c) the coarse cell that holds c's centre, the MBIE-EB backup otherwise, so fine cells
start from the coarse plan and its optimism instead of exploring each fine pair
(`factored` = 0).

Factored model (`factored` = 1, the default). Each joint's motion depends only on its
own angle and its own direction bit, so the transition factorizes,
P(c' | c, a) = P_1(i_1' | i_1, a_1) P_2(i_2' | i_2, a_2), and each factor is learned from
its own counts m_i(i_i, a_i, d_i) (13 x 2 x 7 and 22 x 2 x 4 entries at the defaults,
shared by every cell and action that move joint i from cell i_i that way, instead of
1,144 pairs x 28 successors). The reward depends on both joints' start and end angles
and stays per pair; only it is unknown for an untried pair, so the optimism is in the
reward only (R-max with known transitions):

    Q_t(c, a) = V_max                                  if either factor of (c, a) is unseen,
    Q_t(c, a) = r_t(c, a) + gamma sum_{d_1, d_2} P_1(d_1 | i_1, a_1) P_2(d_2 | i_2, a_2)
                V_t(i_1 + g_1 d_1, i_2 + g_2 d_2)      otherwise,
    r_t(c, a) = R_t(c, a) + beta / sqrt(n_t(c, a))     if n_t(c, a) >= known,
    r_t(c, a) = min(r_max, R^c_t(C(c), a) + beta / sqrt(n^c_t(C(c), a)) + pool_bonus)
                                                       if the coarse pair is tried,
    r_t(c, a) = r_max                                  otherwise,

the coarse level pooling the reward of its fine cells (the reward is smooth in the angles
except at contact changes; pool_bonus covers the spread within a coarse cell), and not
planned itself. r_max must bound a single step's reward (a stroke moves the body up to
~7.9 cm, though the gait averages 1.74): r_max = 3 left the stroke's pairs unexplored
and the gait at ~1.69-1.71. With `own_after` > 0 a pair tried that often plans with its
own successor counts (the MBIE-EB backup above) instead. Each
operator is a gamma-contraction in the max norm, so its fixed point Q* exists, is unique
and is what repeated sweeps converge to from any start. Every `plan_every` steps the
learner runs `sweeps` Gauss-Seidel sweeps of the coarse level, then of the fine one,
warm-started from the last plan: with plan_every = 1 and one sweep this is incremental
planning that tracks the model as it changes by one count per step. The reward is a
velocity to be maximised on average; a discount gamma = 0.98 (a horizon of ~50 steps,
longer than the 12-step gait) is used instead of average-reward relative value iteration
because its backup is a contraction whatever the chain's periodicity, and its greedy
policy is gain-optimal for gamma near 1 (Blackwell).

Acting: a_t = argmax_a Q_t(c_t, a); ties (at the start every pair is V_max) are broken
by the trainer's uniform u_t[0]: the j-th tied action, j = floor(u_t[0] x #ties), so
the learner is deterministic from its seed. prob_t[i] = pi(a_i = +1 | s_t) is the share
of tied actions that raise joint i (1 or 0 without a tie).

What it needs, and where it would not carry over (docs/comparison.md): a state that is
(nearly) the two observed angles, small enough to tabulate; the MuJoCo body's pitch and
velocities are not observed and are averaged into the model. A larger or continuous
state, or one that needs generalization between cells, is not for this learner.

State row per trial (`rlsnac.learners.base.RowLearner`): theta (2, 3) (zeros: there is
no logistic policy; the layout starts with it), then per level (fine, coarse: empty
without one) n (S, 4), rsum (S, 4), n_next (S, 4, K) counts by offset
(K = (W_1 + 1)(W_2 + 1)), q (S, 4), v (S,); then the joints' factors
m_1 (b_1, 2, W_1 + 1), m_2 (b_2, 2, W_2 + 1) (fine grid; counted in both modes) and the
step count t. The step for one trial is `mbie_step`, the policy `mbie_act`, the check
`mbie_healthy`: fixed-signature kernels run by the compiled kinematic loop and step by
step alike. Measured: docs/comparison.md; its ablation: docs/history.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from rlsnac.core import robot, validation
from rlsnac.core.errors import UsageError
from rlsnac.core.robot import NUM_JOINTS, STATE_DIM
from rlsnac.learners.base import (
    ACT_SIGNATURE,
    HEALTHY_SIGNATURE,
    STEP_SIGNATURE,
    RowLearner,
    row_kernel,
    row_within,
)

#: The four direction pairs: action k raises joint i iff bit i of k is set.
NUM_ACTIONS = 4
#: The most a joint turns in one step, deg (12 deg nominal + 4 deg noise).
MAX_TURN_DEG = robot.STEP_DEG + robot.NOISE_DEG
_SPANS_DEG = robot.JOINT_UPPER_DEG - robot.JOINT_LOWER_DEG


def _grid(cell_deg: tuple[float, float]) -> tuple[tuple[int, int], tuple[int, int]]:
    """(cells per joint b_i = max(1, round(span_i / cell_deg_i)), reach W_i =
    ceil(16 deg / cell width_i)) of a grid."""
    bins = tuple(max(1, round(float(s) / d)) for s, d in zip(_SPANS_DEG, cell_deg, strict=True))
    spans = zip(bins, _SPANS_DEG, strict=True)
    reach = tuple(math.ceil(MAX_TURN_DEG * b / float(s)) for b, s in spans)
    return bins, reach


@dataclass(frozen=True)
class MBIEConfig:
    """MBIE-EB on a fine grid of the joint angles backed off to a coarse one (see the module
    docstring); the defaults are the ablation's choice (docs/history.md)."""

    shoulder_deg: float = 3.0
    """Fine grid: cell size of the shoulder, deg (cells = max(1, round(39 / shoulder_deg))),
    in [2, 39]."""
    elbow_deg: float = 6.0
    """Fine grid: cell size of the elbow, deg (cells = max(1, round(130 / elbow_deg))),
    in [2, 39]."""
    coarsen: int = 2
    """Coarse grid: cells coarsen times the fine cells' size per joint (2: 6 x 11 cells of
    6.5 x 11.8 deg, the elbow on the lattice of the 12 deg turns); 0 = no coarse level
    (plain MBIE-EB on the fine grid). 0 or an integer >= 2."""
    known: int = 1
    """A fine pair plans with its own model once tried `known` times; before, it takes the
    coarse plan's Q (no coarse level: V_max, R-max's m; factored: its own reward once
    tried `known` times, the pooled one before). A positive integer."""
    gamma: float = 0.98
    """Discount of the planner's value iteration, in (0, 1)."""
    beta: float = 0.5
    """MBIE-EB bonus beta / sqrt(n(c, a)) on a tried pair's reward, cm; >= 0 (0: none)."""
    r_max: float = 8.0
    """Optimism for an untried (coarse) pair: Q = r_max / (1 - gamma) (R-max), cm; >= 0;
    factored: also the most an untried pair's reward can be (the crawler's best single
    step, a stroke, is ~7.9 cm, though its gait averages 1.74)."""
    plan_every: int = 1
    """Replan every plan_every steps (1: after every transition), a positive integer."""
    sweeps: int = 1
    """Gauss-Seidel value-iteration sweeps per plan and level, warm-started; a positive
    integer."""
    factored: int = 1
    """1: plan the fine grid on the factored transition model P_1(i_1' | i_1, a_1)
    P_2(i_2' | i_2, a_2) (each joint's own counts, shared by every cell and action that
    move that joint from that cell that way) instead of per-pair counts; an untried pair
    is then optimistic in its reward only, r_opt + gamma sum P V (V_max while either
    joint's factor is unseen), and the coarse level is a reward pool, not planned. 0:
    per-pair counts and the coarse back-off above. 0 or 1."""
    pool_bonus: float = 1.5
    """Factored only: an untried fine pair's optimistic reward r_opt is
    min(r_max, R_coarse + beta / sqrt(n_coarse) + pool_bonus) of its coarse cell's pair
    once that pair is tried (r_max before, or without a coarse level), cm; >= 0."""
    own_after: int = 0
    """Factored only: a pair tried own_after times plans with its own successor counts
    (the MBIE-EB backup) instead of the factored P_1 P_2; 0 = never. A non-negative
    integer."""

    def __post_init__(self):
        top = float(_SPANS_DEG.min())
        validation.in_range("shoulder_deg", self.shoulder_deg, 2.0, top, False, False)
        validation.in_range("elbow_deg", self.elbow_deg, 2.0, top, False, False)
        validation.nonneg_int("coarsen", self.coarsen)
        if self.coarsen == 1:
            raise UsageError("coarsen=1 is not 0 (no coarse level) or an integer >= 2")
        validation.positive_int("known", self.known)
        validation.in_range("gamma", self.gamma, 0.0, 1.0, True, True)
        validation.in_range("beta", self.beta, 0.0, math.inf, False, True)
        validation.in_range("r_max", self.r_max, 0.0, math.inf, False, True)
        validation.positive_int("plan_every", self.plan_every)
        validation.positive_int("sweeps", self.sweeps)
        validation.nonneg_int("factored", self.factored)
        if self.factored > 1:
            raise UsageError(f"factored={self.factored} is not 0 or 1")
        validation.in_range("pool_bonus", self.pool_bonus, 0.0, math.inf, False, True)
        validation.nonneg_int("own_after", self.own_after)

    @property
    def fine(self) -> tuple[tuple[int, int], tuple[int, int]]:
        """The fine grid's ((b_1, b_2), (W_1, W_2))."""
        return _grid((self.shoulder_deg, self.elbow_deg))

    @property
    def coarse(self) -> tuple[tuple[int, int], tuple[int, int]]:
        """The coarse grid's ((b_1, b_2), (W_1, W_2)); ((0, 0), (0, 0)) without one."""
        if self.coarsen == 0:
            return (0, 0), (0, 0)
        return _grid((self.shoulder_deg * self.coarsen, self.elbow_deg * self.coarsen))

    @property
    def v_max(self) -> float:
        """The value of an untried pair, r_max / (1 - gamma)."""
        return self.r_max / (1.0 - self.gamma)


def level_sizes(bins, reach) -> tuple[int, int, int]:
    """(S, K, width of the level's block: n, rsum (S x 4), n_next (S x 4 x K), q (S x 4),
    v (S)) of a grid; K = (W_1 + 1)(W_2 + 1) successor cells per pair."""
    s = bins[0] * bins[1]
    k = (reach[0] + 1) * (reach[1] + 1)
    return s, k, 4 * s * (3 + k) + s


#: Where each constant sits in the learner's `cfg` array (F*: fine grid, C*: coarse grid,
#: CB1 = 0 without one).
(GAMMA, BETA, VMAX, PLAN_EVERY, SWEEPS, KNOWN,
 FB1, FB2, FW1, FW2, CB1, CB2, CW1, CW2, FACTORED, POOL, OWN) = range(17)  # fmt: skip
_TH = NUM_JOINTS * STATE_DIM  # the unused theta (2, 3) at the row's start
_HUGE = float(np.finfo(np.float64).max)  # row_within(x, _HUGE): x is finite


@njit(cache=True, error_model="numpy")
def cell_index(x: float, b: int) -> int:
    """The cell 0..b-1 of a normalized angle x in [-1, 1] (outside: the nearest end)."""
    i = int(np.floor((x + 1.0) * 0.5 * b))
    return min(max(i, 0), b - 1)


@njit(cache=True, error_model="numpy")
def level(row, start, b1, b2, w1, w2):
    """Views (n, rsum, n_next, q, v) of the level block at row[start:] and its end."""
    s, k = b1 * b2, (w1 + 1) * (w2 + 1)
    o_r = start + 4 * s
    o_x = o_r + 4 * s
    o_q = o_x + 4 * s * k
    o_v = o_q + 4 * s
    end = o_v + s
    return (row[start:o_r].reshape((s, 4)), row[o_r:o_x].reshape((s, 4)),
            row[o_x:o_q].reshape((s, 4, k)), row[o_q:o_v].reshape((s, 4)), row[o_v:end],
            end)  # fmt: skip


@njit(cache=True, error_model="numpy")
def count(n, rsum, n_next, s_t, a, r_t, s_tp1, b1, b2, w1, w2) -> None:
    """The model of one level counts the transition (s_t, a, r_t, s_{t+1})."""
    i1, i2 = cell_index(s_t[0], b1), cell_index(s_t[1], b2)
    j1, j2 = cell_index(s_tp1[0], b1), cell_index(s_tp1[1], b2)
    c = i1 * b2 + i2
    d1 = min(max((j1 - i1) * (1 if a & 1 else -1), 0), w1)  # cells moved the action's way
    d2 = min(max((j2 - i2) * (1 if a & 2 else -1), 0), w2)
    n[c, a] += 1.0
    rsum[c, a] += r_t
    n_next[c, a, d1 * (w2 + 1) + d2] += 1.0


@njit(cache=True, error_model="numpy")
def backup(n, rsum, n_next, v, c, a, gamma, beta, b2, w2) -> float:
    """R + beta / sqrt(n) + gamma sum_c' P(c' | c, a) V(c') of a tried pair (c, a)."""
    cnt = n[c, a]
    i1, i2 = c // b2, c % b2
    g1 = 1 if a & 1 else -1  # the direction of the cell offsets
    g2 = 1 if a & 2 else -1
    k2 = w2 + 1
    acc = 0.0
    for o in range(n_next.shape[2]):
        m = n_next[c, a, o]
        if m != 0.0:
            acc += m * v[(i1 + g1 * (o // k2)) * b2 + i2 + g2 * (o % k2)]
    return rsum[c, a] / cnt + beta / np.sqrt(cnt) + gamma * acc / cnt


@njit(cache=True, error_model="numpy")
def plan(n, rsum, n_next, q, v, sweeps, known, gamma, beta, v_max, b1, b2, w2,
         q_c, cb1, cb2) -> None:  # fmt: skip
    """`sweeps` Gauss-Seidel sweeps of value iteration, in place on q (S, 4), v (S,):

        Q(c, a) = backup(c, a)                     if n(c, a) >= known,
                  Q_coarse(coarse cell of c, a)    else, with a coarse level (cb1 > 0),
                  V_max                            else;

    the coarse cell of c is the one that holds c's centre."""
    for _ in range(sweeps):
        for c in range(v.shape[0]):
            cc = 0
            if cb1 > 0:
                x1 = -1.0 + (2.0 * (c // b2) + 1.0) / b1
                x2 = -1.0 + (2.0 * (c % b2) + 1.0) / b2
                cc = cell_index(x1, cb1) * cb2 + cell_index(x2, cb2)
            best = -np.inf
            for a in range(NUM_ACTIONS):
                if n[c, a] >= known:
                    qa = backup(n, rsum, n_next, v, c, a, gamma, beta, b2, w2)
                elif cb1 > 0:
                    qa = q_c[cc, a]
                else:
                    qa = v_max
                q[c, a] = qa
                best = max(best, qa)
            v[c] = best


@njit(cache=True, error_model="numpy")
def count_joints(m1, m2, s_t, a, s_tp1, b1, b2, w1, w2) -> None:
    """Each joint's factor counts its own move: m_i[i_i, bit i of a, d_i] += 1."""
    i1, i2 = cell_index(s_t[0], b1), cell_index(s_t[1], b2)
    j1, j2 = cell_index(s_tp1[0], b1), cell_index(s_tp1[1], b2)
    a1, a2 = a & 1, (a >> 1) & 1
    d1 = min(max((j1 - i1) * (1 if a1 else -1), 0), w1)
    d2 = min(max((j2 - i2) * (1 if a2 else -1), 0), w2)
    m1[i1, a1, d1] += 1.0
    m2[i2, a2, d2] += 1.0


@njit(cache=True, error_model="numpy")
def plan_factored(n, rsum, n_next, q, v, m1, m2, n_c, rsum_c, sweeps, known, gamma, beta,
                  v_max, pool, own, b1, b2, w2, cb1, cb2) -> None:  # fmt: skip
    """`sweeps` Gauss-Seidel sweeps of value iteration on the factored model, in place:

    Q(c, a) = backup(c, a) (own counts)  if own > 0 and n(c, a) >= own,
              V_max                      else if joint i_1's or i_2's factor is unseen,
              r(c, a) + gamma sum_{d_1, d_2} P_1(d_1 | i_1, a_1) P_2(d_2 | i_2, a_2)
              V(i_1 + g_1 d_1, i_2 + g_2 d_2)   else,
    r(c, a) = R(c, a) + beta / sqrt(n(c, a))    if n(c, a) >= known,
              min(r_max, R_c + beta / sqrt(n_c) + pool) of the coarse cell's pair
                                                if that is tried (cb1 > 0),
              r_max                             else; r_max = V_max (1 - gamma)."""
    r_max = v_max * (1.0 - gamma)
    k1, k2 = m1.shape[2], m2.shape[2]
    for _ in range(sweeps):
        for c in range(v.shape[0]):
            i1, i2 = c // b2, c % b2
            cc = 0
            if cb1 > 0:
                x1 = -1.0 + (2.0 * i1 + 1.0) / b1
                x2 = -1.0 + (2.0 * i2 + 1.0) / b2
                cc = cell_index(x1, cb1) * cb2 + cell_index(x2, cb2)
            best = -np.inf
            for a in range(NUM_ACTIONS):
                a1, a2 = a & 1, (a >> 1) & 1
                g1 = 1 if a1 else -1
                g2 = 1 if a2 else -1
                t1 = 0.0
                for o in range(k1):
                    t1 += m1[i1, a1, o]
                t2 = 0.0
                for o in range(k2):
                    t2 += m2[i2, a2, o]
                if own > 0 and n[c, a] >= own:
                    qa = backup(n, rsum, n_next, v, c, a, gamma, beta, b2, w2)
                elif t1 == 0.0 or t2 == 0.0:
                    qa = v_max
                else:
                    cnt = n[c, a]
                    if cnt >= known:
                        r = rsum[c, a] / cnt + beta / np.sqrt(cnt)
                    elif cb1 > 0 and n_c[cc, a] > 0.0:
                        r = rsum_c[cc, a] / n_c[cc, a] + beta / np.sqrt(n_c[cc, a]) + pool
                        r = min(r, r_max)
                    else:
                        r = r_max
                    acc = 0.0
                    for o1 in range(k1):
                        p1 = m1[i1, a1, o1]
                        if p1 != 0.0:
                            row = (i1 + g1 * o1) * b2 + i2
                            inner = 0.0
                            for o2 in range(k2):
                                p2 = m2[i2, a2, o2]
                                if p2 != 0.0:
                                    inner += p2 * v[row + g2 * o2]
                            acc += p1 * inner
                    qa = r + gamma * acc / (t1 * t2)
                q[c, a] = qa
                best = max(best, qa)
            v[c] = best


@row_kernel(STEP_SIGNATURE)
def mbie_step(state, cfg, s_t, a_t, prob_t, r_t, s_tp1, first):
    """One step for one trial, in place: each level's model and each joint's factor count
    the transition, then (every plan_every steps, counting t from 0) the planner sweeps
    the coarse level, then the fine one (factored: the fine one only). Row: theta (6),
    fine level, coarse level (if any), m_1 (b_1, 2, W_1 + 1), m_2 (b_2, 2, W_2 + 1),
    t (1)."""
    fb1, fb2, fw1, fw2 = int(cfg[FB1]), int(cfg[FB2]), int(cfg[FW1]), int(cfg[FW2])
    cb1, cb2, cw1, cw2 = int(cfg[CB1]), int(cfg[CB2]), int(cfg[CW1]), int(cfg[CW2])
    n, rsum, n_next, q, v, end = level(state, _TH, fb1, fb2, fw1, fw2)
    n_c, rsum_c, n_next_c, q_c, v_c, end_c = level(state, end, cb1, cb2, cw1, cw2)
    o_m2 = end_c + fb1 * 2 * (fw1 + 1)
    end_c = o_m2 + fb2 * 2 * (fw2 + 1)
    m1 = state[o_m2 - fb1 * 2 * (fw1 + 1) : o_m2].reshape((fb1, 2, fw1 + 1))
    m2 = state[o_m2:end_c].reshape((fb2, 2, fw2 + 1))
    a = (1 if a_t[0] >= 0.0 else 0) + (2 if a_t[1] >= 0.0 else 0)
    t = int(state[end_c])
    state[end_c] = t + 1.0
    count(n, rsum, n_next, s_t, a, r_t, s_tp1, fb1, fb2, fw1, fw2)
    count_joints(m1, m2, s_t, a, s_tp1, fb1, fb2, fw1, fw2)
    gamma, beta, v_max, sweeps = cfg[GAMMA], cfg[BETA], cfg[VMAX], int(cfg[SWEEPS])
    if cb1 > 0:
        count(n_c, rsum_c, n_next_c, s_t, a, r_t, s_tp1, cb1, cb2, cw1, cw2)
    if (t + 1) % int(cfg[PLAN_EVERY]) == 0:
        if cfg[FACTORED] != 0.0:
            plan_factored(n, rsum, n_next, q, v, m1, m2, n_c, rsum_c, sweeps, cfg[KNOWN],
                          gamma, beta, v_max, cfg[POOL], cfg[OWN], fb1, fb2, fw2, cb1,
                          cb2)  # fmt: skip
            return
        if cb1 > 0:
            plan(n_c, rsum_c, n_next_c, q_c, v_c, sweeps, 1.0, gamma, beta, v_max,
                 cb1, cb2, cw2, q_c, 0, 0)  # fmt: skip
        plan(n, rsum, n_next, q, v, sweeps, cfg[KNOWN], gamma, beta, v_max,
             fb1, fb2, fw2, q_c, cb1, cb2)  # fmt: skip


@row_kernel(ACT_SIGNATURE)
def mbie_act(state, cfg, s_t, u_t, a_t, prob_t):
    """a_t = argmax_a Q(fine cell of s_t, a), ties broken by u_t[0]; prob_t = the tied
    actions' share of raising each joint."""
    b2 = int(cfg[FB2])
    q = level(state, _TH, int(cfg[FB1]), b2, int(cfg[FW1]), int(cfg[FW2]))[3]
    c = cell_index(s_t[0], int(cfg[FB1])) * b2 + cell_index(s_t[1], b2)
    best = -np.inf
    ties = 0
    for a in range(NUM_ACTIONS):
        if q[c, a] > best:
            best, ties = q[c, a], 1
        elif q[c, a] == best:
            ties += 1
    pick = min(int(u_t[0] * ties), ties - 1)
    up1, up2, seen, chosen = 0, 0, 0, 0
    for a in range(NUM_ACTIONS):
        if q[c, a] == best:
            up1 += a & 1
            up2 += (a >> 1) & 1
            if seen == pick:
                chosen = a
            seen += 1
    a_t[0] = 1.0 if chosen & 1 else -1.0
    a_t[1] = 1.0 if chosen & 2 else -1.0
    prob_t[0] = up1 / ties
    prob_t[1] = up2 / ties


@row_kernel(HEALTHY_SIGNATURE)
def mbie_healthy(state, cfg, limit):
    """The whole row finite, and every level's q, v within limit."""
    if not row_within(state, _HUGE):
        return False
    fb1, fb2 = int(cfg[FB1]), int(cfg[FB2])
    q, v, end = level(state, _TH, fb1, fb2, int(cfg[FW1]), int(cfg[FW2]))[3:]
    q_c, v_c = level(state, end, int(cfg[CB1]), int(cfg[CB2]), int(cfg[CW1]), int(cfg[CW2]))[3:5]
    return (row_within(q, limit) and row_within(v, limit) and row_within(q_c, limit)
            and row_within(v_c, limit))  # fmt: skip


class MBIELearner(RowLearner):
    """N independent MBIE-EB learners on a grid of the joint angles (see the module)."""

    config_type = MBIEConfig
    act_kernel = mbie_act
    step_kernel = mbie_step
    healthy_kernel = mbie_healthy

    def __init__(self, config, num_trials: int):
        if isinstance(config, MBIEConfig):
            self.layout = {"theta": (NUM_JOINTS, STATE_DIM)}
            for prefix, grid in (("", config.fine), ("coarse_", config.coarse)):
                s, k, _ = level_sizes(*grid)
                self.layout.update({
                    f"{prefix}n": (s, NUM_ACTIONS),
                    f"{prefix}rsum": (s, NUM_ACTIONS),
                    f"{prefix}n_next": (s, NUM_ACTIONS, k),
                    f"{prefix}q": (s, NUM_ACTIONS),
                    f"{prefix}v": (s,),
                })  # fmt: skip
            (b1, b2), (w1, w2) = config.fine
            self.layout["joint1"] = (b1, 2, w1 + 1)
            self.layout["joint2"] = (b2, 2, w2 + 1)
            self.layout["count"] = ()
        super().__init__(config, num_trials)

    @property
    def kernel_config(self) -> tuple[float, ...]:
        """In the order GAMMA, BETA, VMAX, PLAN_EVERY, SWEEPS, KNOWN, FB1, FB2, FW1, FW2,
        CB1, CB2, CW1, CW2, FACTORED, POOL, OWN."""
        c = self.config
        (fb, fw), (cb, cw) = c.fine, c.coarse
        return (c.gamma, c.beta, c.v_max, float(c.plan_every), float(c.sweeps),
                float(c.known), *map(float, (*fb, *fw, *cb, *cw)), float(c.factored),
                c.pool_bonus, float(c.own_after))  # fmt: skip

    def initial_row(self) -> np.ndarray:
        """Empty models (all counts 0), Q = V = V_max everywhere, t = 0."""
        parts = [np.zeros(_TH)]
        for grid in (self.config.fine, self.config.coarse):
            s, k, width = level_sizes(*grid)
            block = np.zeros(width)
            block[4 * s * (2 + k) :] = self.config.v_max
            parts.append(block)
        (b1, b2), (w1, w2) = self.config.fine
        parts.append(np.zeros(2 * (b1 * (w1 + 1) + b2 * (w2 + 1)) + 1))
        return np.concatenate(parts)

    def policy_arrays(self) -> dict[str, np.ndarray]:
        """What policy.npz holds: q (N, S, 4) and the grid, bins (N, 2)."""
        return {
            "q": self.q.copy(),
            "bins": np.tile(np.array(self.config.fine[0], dtype=np.int64), (self.num_trials, 1)),
        }


def policy_actions(
    run_dir, trial: int, seed: int = 0, greedy: bool = False
) -> Callable[[np.ndarray], np.ndarray]:
    """act(obs (2,)) -> directions (2,): the greedy policy of trial `trial`'s planned Q
    (the learned policy is the plan's argmax, ties to the lowest action; optimism is
    training's)."""
    del seed, greedy
    from pathlib import Path

    path = Path(run_dir) / "policy.npz"
    with np.load(path) as f:
        if "q" not in f or "bins" not in f:
            raise ValueError(f"{path} holds no planned Q of an mbie run")
        q, bins = f["q"], f["bins"]
    if not 0 <= trial < q.shape[0]:
        raise ValueError(f"trial={trial} is outside 0..{q.shape[0] - 1} for {path}")
    table, (b1, b2) = q[trial], (int(bins[trial, 0]), int(bins[trial, 1]))

    def act(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        a = int(np.argmax(table[cell_index(x[0], b1) * b2 + cell_index(x[1], b2)]))
        return np.array([1.0 if a & 1 else -1.0, 1.0 if a & 2 else -1.0])

    return act

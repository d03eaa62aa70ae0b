r"""RLS-NAC made robust: the paper's algorithm with seven named, switchable departures.

The paper: J. Park, J. Kim, D. Kang, "An RLS-Based Natural Actor-Critic Algorithm
for Locomotion of a Two-Linked Robot Arm", Computational Intelligence and Security
(CIS 2005), LNAI 3801, Springer, 2005, pp. 65-72, doi:10.1007/11596448_9
(`rlsnac.learners.nac` is it, exactly).

Same trace, same least-squares problem, the natural gradient w as the actor's
direction (eq. 3); optionally the paper's policy class (logistic over s, theta 2 x 3,
`rlsnac.learners.logistic_policy`) or a richer one. Each departure has its own config
field, and its "off" value gives back the paper's algorithm (with all off -- reg = rbf =
policy_rbf = max_step = alpha_tau = 0, solve_every = 1, beta = 0.99, bound = 100 -- this
learner computes the same critic as `nac`, by a direct solve instead of the
Sherman-Morrison recursion (5), (6); tested). What each departure buys, measured, is in
docs/robust.md.

1. **Forgetting that cannot wind up** (`reg`, off = 0). The paper's forgetting
   weights the data *and* its regulariser delta I by beta^t:

       M_t = beta^t delta I + sum_k beta^(t-k) z_k d_k^T.

   Once the policy is near-deterministic the compatible features g_t vanish, the
   sum stops exciting those directions, M_t decays like beta^t there and
   P_t = M_t^-1 grows like beta^-t (covariance wind-up, until it overflows). Here only
   the data is forgotten; the regulariser is kept at reg * delta I for ever:

       M_0 = delta I + z_0 d_0^T,
       M_t = beta M_{t-1} + (1 - beta) reg delta I + z_t d_t^T     (t >= 1),
       b_t = beta b_{t-1} + z_t r_t,      [v_t; w_t] = M_t^-1 b_t,

   so that M_t = sum_k beta^(t-k) z_k d_k^T + (beta^t + reg (1 - beta^t)) delta I:
   with reg = 1, an exponentially weighted least-squares problem with a constant
   ridge term delta |[v; w]|^2 (Tikhonov), the standard cure of wind-up in
   regularised RLS (S. Gunnarsson, "Combining tracking and regularization in
   recursive least squares identification", Proc. 35th IEEE CDC, 1996). In an
   unexcited direction M_t tends to reg delta I instead of 0, so w tends to 0 there
   (no information, no step) instead of to noise amplified by beta^-t. The added
   term is full rank, so the Sherman-Morrison recursion (5) no longer applies: M_t
   and b_t are kept and M_t [v; w] = b_t is solved (Gaussian elimination with
   partial pivoting, K^3 / 3 flops). reg = 0 is the paper's forgetting.

2. **Richer critic value features** (`rbf`, off = 0). The paper's state value is
   linear in the normalized angles, V(s) = [x1, x2, 1] v, while the true value of a
   gait is not; with a short trace (lambda = 0.5) the TD target leans on that poor
   V, and the error leaks into w (w and v are fitted jointly). Here
   phi(s) = [x1, x2, 1, rbf_1(s), ..., rbf_{n^2}(s)] with Gaussian bumps on an
   n x n grid over [-1, 1]^2, rbf_ij(s) = exp(-|x - c_ij|^2 / (2 sigma^2)),
   sigma = `rbf_width` times the grid spacing 2 / (n - 1). Only V changes: the
   advantage stays A_w(s, a) = g^T w on the compatible features
   g = grad_theta log pi(a | s), so w is still the natural gradient (compatible A,
   any baseline V: Kakade 2001, below; J. Peters, S. Vijayakumar, S. Schaal,
   "Reinforcement learning for humanoid robotics", Humanoids 2003). rbf = 0 is the
   paper's phi(s) = s.

3. **A bounded natural-gradient step** (`max_step`, off = 0). The paper's actor
   step alpha w (eq. 3) has no scale: early, when the critic has seen a few dozen
   steps, |w| can be large and one step throws theta into a deterministic corner it
   never leaves. Here the step's Euclidean length is capped,

       theta_{t+1} = clip(theta_t + alpha w_t min(1, max_step / (alpha |w_t|)), -M, M),

   the same direction (the natural gradient), a trust-region length: a step of
   length c in theta moves the policy by a KL of at most about c^2 |s|^2 / 16 per
   joint (the logistic's Fisher information is p (1 - p) s s^T <= s s^T / 4), the
   fixed-KL view of the natural-gradient step of J. Peters, S. Schaal, "Natural
   Actor-Critic", Neurocomputing 71 (2008). max_step = 0 is the paper's alpha w.

4. **A richer policy class** (`policy_rbf`, `policy_rbf_width`, off = 0). The
   paper's policy is logistic in s = [x1, x2, 1] per joint: each joint's decision
   boundary is a straight line in the angle plane, which caps what any learner of
   that class reaches (docs/robot.md). Here

       pi(a_i = +1 | s) = sigmoid(theta_i^T psi(s)),
       psi(s) = [x1, x2, 1, rbf_11(s), ..., rbf_nn(s)]     (F = 3 + n^2 features),

   the RBFs of `value_features_row` (Gaussian bumps on an n x n grid over [-1, 1]^2,
   sigma = `policy_rbf_width` grid spacings), theta (2, F). The joints' actions are
   independent given s, so log pi(a | s) = sum_i log sigmoid(a_i theta_i^T psi) and

       g = grad_theta log pi(a | s) = [((a_i + 1) / 2 - pi(a_i = +1 | s)) psi(s)]_i

   (2 F,), the compatible features of this policy (R. S. Sutton, D. McAllester,
   S. Singh, Y. Mansour, "Policy gradient methods for reinforcement learning with
   function approximation", NIPS 12, 2000: an advantage A_w = g^T w fitted by least
   squares gives the exact policy gradient; S. Kakade, "A natural policy gradient",
   NIPS 14, 2001: its w is then the natural gradient F^-1 grad J). The critic keeps
   the advantage part on exactly these features, so w is still the natural gradient
   and the actor rule theta <- theta + alpha w is unchanged; K grows to
   3 + rbf^2 + 2 F. The policy kernel is `robust_act` (the learner's act kernel,
   called by the compiled loop and step by step alike). policy_rbf = 0 is the paper's
   policy over s itself (bit for bit the same code).

5. **The critic solved every R steps** (`solve_every`, off = 1). With the RBF
   policy K = 3 + 9 + 24 = 36, and the direct solve (K^3 / 3 flops) dominates a step.
   M_t and b_t are still updated every step (K^2), exactly as in 1., but
   [v; w] = M_t^-1 b_t is solved only at t = 0, R, 2R, ...; the actor steps every
   step with the latest w. It is the same least-squares estimate, R - 1 steps stale
   at worst, while the critic remembers ~1 / (1 - beta) steps.

6. **A decaying actor step** (`alpha_tau`, off = 0): alpha_t = alpha / (1 + t / tau),
   the Robbins-Monro schedule, to stop theta random-walking late in a long run. Off
   by default: it did not earn its place.

7. **A longer critic memory, and a bound on theta that does not bind** (`beta`,
   `bound`; off = the paper's 0.99 and 100). The least-squares critic forgets with
   beta: it remembers ~1 / (1 - beta) steps, 100 at the paper's 0.99, for K = 36
   unknowns with the RBF policy, so w is the solution of a problem with ~3 samples
   per unknown and random-walks theta. beta = 0.995 doubles the memory; the actor's
   steps are capped (3.), so the policy moves little in 200 steps and the older data
   still describes it. The quieter w lets theta grow further, and there the paper's
   per-coordinate bound M = 100 bites: the broad policy RBFs are strongly correlated,
   so the learned logit is a difference of large weights, and clipping single
   coordinates turns the policy away from the one learned. The default M = 1000 is
   one that runs do not reach.

The defaults, one set for both simulators, are lambda = 1, alpha = 1e-3, reg =
0.001, rbf = 3, max_step = 0.02, policy_rbf = 3, policy_rbf_width = 1.5,
solve_every = 8, beta = 0.995, M = 1000 (gamma and delta the paper's); docs/robust.md
has the ablation table (each departure off in turn), the lambda x alpha grid and the
measurements behind each choice. reg = 0.001 rather than 1: M^-1 then tends to
1 / (reg delta) = 100 in unexcited directions, a ridge too weak to slow learning.

State row per trial (`rlsnac.learners.base.RowLearner`): theta (2 F), M (K, K), b (K),
[v; w] (K), z (K), and the step count t (1) if solve_every > 1 or alpha_tau > 0,
with F = 3 + policy_rbf^2 and K = 3 + rbf^2 + 2 F (v first, then w). The step for
one trial is `robust_row`; `robust_act` / `robust_step` / `robust_healthy` are its
fixed-signature kernels, run by the compiled kinematic loop and step by step alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rlsnac.core import validation
from rlsnac.core.errors import UsageError
from rlsnac.core.robot import NUM_JOINTS, STATE_DIM
from rlsnac.learners import logistic_policy
from rlsnac.learners.base import (
    ACT_SIGNATURE,
    HEALTHY_SIGNATURE,
    STEP_SIGNATURE,
    RowLearner,
    row_kernel,
    row_within,
)
from rlsnac.learners.nac import check_paper_fields


@dataclass(frozen=True)
class RobustNACConfig:
    """RLS-NAC with wind-up-free forgetting, RBF value features and a bounded step;
    each departure from the paper has a field whose 0 switches it off (see the module)."""

    alpha: float = 1e-3
    """Actor learning rate: theta <- theta + alpha w (eq. 3, length capped by max_step). > 0."""
    beta: float = 0.995
    """RLS forgetting factor for the data, in (0, 1]; 1 = no forgetting. The paper's is 0.99;
    0.995 (a memory of ~200 steps for K = 36 unknowns) is departure 7 of the module docstring."""
    gamma: float = 0.99
    """Discount rate, in (0, 1)."""
    lam: float = 1.0
    """Eligibility trace decay lambda, in [0, 1]."""
    delta: float = 10.0
    """Regulariser: M_0 = delta I + z_0 d_0^T, > 0."""
    bound: float = 1000.0
    """Bound M on the magnitude of each actor parameter, > 0. The paper's is 100, which the
    RBF policy's weights outgrow in long runs (departure 7 of the module docstring)."""
    reg: float = 0.001
    """Wind-up-free forgetting: the regulariser kept for ever is reg * delta I, in [0, 1];
    0 = the paper's (it decays like beta^t)."""
    rbf: int = 3
    """Value features: Gaussian RBFs on an rbf x rbf grid over the normalized angles, added
    to phi(s) = s; 0 = the paper's phi(s) = s (else 2..8)."""
    rbf_width: float = 1.0
    """RBF width sigma in grid spacings, > 0."""
    max_step: float = 0.02
    """Cap on the actor step's length |alpha w|; 0 = the paper's uncapped step."""
    policy_rbf: int = 3
    """Policy: logistic over psi = [s, RBFs on a policy_rbf^2 grid]; 0 = the paper's, over s.
    Else 2..8: theta is (2, 3 + policy_rbf^2), and the compatible features follow from it."""
    policy_rbf_width: float = 1.5
    """Policy RBF width sigma in grid spacings, > 0."""
    solve_every: int = 8
    """Critic: solve M_t [v; w] = b_t every solve_every steps; 1 = every step (the paper's).
    M_t and b_t are updated every step, and the actor steps with the latest w."""
    alpha_tau: float = 0.0
    """Decaying actor step: alpha_t = alpha / (1 + t / alpha_tau), >= 0; 0 = constant alpha."""

    def __post_init__(self):
        check_paper_fields(self)
        validation.in_range("reg", self.reg, 0.0, 1.0, False, False)
        validation.nonneg_int("rbf", self.rbf)
        if self.rbf == 1 or self.rbf > 8:
            raise UsageError(f"rbf={self.rbf!r} is not 0 or in 2..8")
        validation.positive("rbf_width", self.rbf_width)
        validation.in_range("max_step", self.max_step, 0.0, np.inf, False, True)
        validation.nonneg_int("policy_rbf", self.policy_rbf)
        if self.policy_rbf == 1 or self.policy_rbf > 8:
            raise UsageError(f"policy_rbf={self.policy_rbf!r} is not 0 or in 2..8")
        validation.positive("policy_rbf_width", self.policy_rbf_width)
        validation.positive_int("solve_every", self.solve_every)
        validation.in_range("alpha_tau", self.alpha_tau, 0.0, np.inf, False, True)

    @property
    def value_dim(self) -> int:
        """Number of value features: 3 + rbf^2."""
        return STATE_DIM + self.rbf**2

    @property
    def policy_dim(self) -> int:
        """Number of policy features per joint: 3 + policy_rbf^2 (3 = the paper's s)."""
        return STATE_DIM + self.policy_rbf**2

    @property
    def theta_dim(self) -> int:
        """Policy parameters = compatible features: 2 (3 + policy_rbf^2)."""
        return NUM_JOINTS * self.policy_dim

    @property
    def critic_dim(self) -> int:
        """K = value features + compatible features (theta_dim; 6 for the paper's policy)."""
        return self.value_dim + self.theta_dim


@njit(cache=True, error_model="numpy")
def value_features_row(s: np.ndarray, n: int, width: float, phi: np.ndarray) -> None:
    """phi = [x1, x2, 1, rbf_11, ..., rbf_nn] of s = [x1, x2, 1] into phi (3 + n^2,)."""
    for j in range(s.shape[0]):
        phi[j] = s[j]
    if n == 0:
        return
    h = 2.0 / (n - 1)
    sig = width * h
    inv = 1.0 / (2.0 * sig * sig)
    for i in range(n):
        d1 = s[0] - (-1.0 + h * i)
        for j in range(n):
            d2 = s[1] - (-1.0 + h * j)
            phi[s.shape[0] + i * n + j] = np.exp(-(d1 * d1 + d2 * d2) * inv)


@njit(cache=True, error_model="numpy")
def compatible_row(s, a, p, n, width, psi, g) -> None:
    """g = grad_theta log pi(a | s) (2 F,) of the logistic policy over psi(s) (F,), the
    features `value_features_row(s, n, width)` (psi = s for n = 0); p = pi(a_i = +1 | s).

    log pi(a | s) = sum_i log sigmoid(a_i theta_i^T psi), so the gradient in theta_i is
    ((a_i + 1) / 2 - p_i) psi (`logistic_policy.grad_row` over psi)."""
    if n == 0:
        logistic_policy.grad_row(s, a, p, g)
    else:
        value_features_row(s, n, width, psi)
        logistic_policy.grad_row(psi, a, p, g)


@njit(cache=True, error_model="numpy")
def solve_row(m: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x = m^-1 b by Gaussian elimination with partial pivoting (m, b left unchanged).

    A singular m gives inf/NaN in x, which the learner's health check catches."""
    k = b.shape[0]
    a = m.copy()
    for i in range(k):
        x[i] = b[i]
    for c in range(k):
        piv = c
        best = abs(a[c, c])
        for i in range(c + 1, k):
            if abs(a[i, c]) > best:
                best = abs(a[i, c])
                piv = i
        if piv != c:
            for j in range(c, k):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
            x[c], x[piv] = x[piv], x[c]
        inv = 1.0 / a[c, c]
        for i in range(c + 1, k):
            f = a[i, c] * inv
            if f != 0.0:
                for j in range(c + 1, k):
                    a[i, j] -= f * a[c, j]
                x[i] -= f * x[c]
    for i in range(k - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, k):
            acc -= a[i, j] * x[j]
        x[i] = acc / a[i, i]


@njit(cache=True, error_model="numpy")
def robust_row(
    theta, m, b, vw, z, s_t, a_t, prob_t, r_t, s_tp1, first,
    gamma, lam, beta, alpha, bound, delta, reg, n_rbf, width, max_step, n_pol, pol_width,
    solve,
):  # fmt: skip
    """One step for one trial, in place: critic (regularised forgetting, direct solve),
    then the actor's capped natural-gradient step. theta (2, F), m (K, K), b, vw, z (K,)."""
    k = z.shape[0]
    n_th = theta.shape[0] * theta.shape[1]
    nv = k - n_th
    psi = np.empty(theta.shape[1])
    x_t = np.empty(k)
    d_t = np.empty(k)
    phi1 = np.empty(nv)
    value_features_row(s_t, n_rbf, width, x_t[:nv])
    value_features_row(s_tp1, n_rbf, width, phi1)
    for j in range(nv):
        d_t[j] = x_t[j] - gamma * phi1[j]
    compatible_row(s_t, a_t, prob_t, n_pol, pol_width, psi, x_t[nv:])
    for j in range(nv, k):  # element loops: see `rlsnac.learners.nac.nac_row`
        d_t[j] = x_t[j]
    if first:
        for j in range(k):
            z[j] = x_t[j]
        b_f = 1.0
        ridge = 0.0  # M_{-1} = delta I is in the initial row
    else:
        for j in range(k):
            z[j] = gamma * lam * z[j] + x_t[j]
        b_f = beta
        ridge = (1.0 - beta) * reg * delta
    for i in range(k):
        for j in range(k):
            m[i, j] = b_f * m[i, j] + z[i] * d_t[j]
        m[i, i] += ridge
        b[i] = b_f * b[i] + z[i] * r_t
    if solve:
        solve_row(m, b, vw)
    norm = 0.0
    for q in range(n_th):
        norm += vw[nv + q] * vw[nv + q]
    scale = alpha
    if max_step > 0.0:
        length = alpha * np.sqrt(norm)
        if length > max_step:
            scale = max_step / np.sqrt(norm)
    m_s = theta.shape[1]
    for i in range(theta.shape[0]):
        for j in range(m_s):
            step = scale * vw[nv + i * m_s + j]
            theta[i, j] = min(max(theta[i, j] + step, -bound), bound)


#: Where each constant of `robust_row` sits in the learner's `cfg` array.
(GAMMA, LAM, BETA, ALPHA, BOUND, DELTA, REG, RBF, WIDTH, MAX_STEP, DIM, POLICY_RBF,
 POLICY_WIDTH, SOLVE_EVERY, ALPHA_TAU) = range(15)  # fmt: skip


@row_kernel(ACT_SIGNATURE)
def robust_act(state, cfg, s_t, u_t, a_t, prob_t):
    """a_t ~ pi(. | s_t), the logistic policy over psi(s_t) with theta = the row's first
    2 F entries (policy_rbf = 0: the paper's `logistic_policy.act_row` over s_t itself)."""
    n = int(cfg[POLICY_RBF])
    f = STATE_DIM + n * n
    theta = state[: NUM_JOINTS * f].reshape((NUM_JOINTS, f))
    if n == 0:
        logistic_policy.act_row(theta, s_t, u_t, a_t, prob_t)
    else:
        psi = np.empty(f)
        value_features_row(s_t, n, cfg[POLICY_WIDTH], psi)
        logistic_policy.act_row(theta, psi, u_t, a_t, prob_t)


@row_kernel(STEP_SIGNATURE)
def robust_step(state, cfg, s_t, a_t, prob_t, r_t, s_tp1, first):
    """`robust_row` on one trial's row: theta (2 F), M (K, K), b (K), [v; w] (K), z (K)."""
    k = int(cfg[DIM])
    n_pol = int(cfg[POLICY_RBF])
    f = STATE_DIM + n_pol * n_pol
    th = NUM_JOINTS * f
    m0 = th + k * k
    solve_every, tau = int(cfg[SOLVE_EVERY]), cfg[ALPHA_TAU]
    solve, alpha = True, cfg[ALPHA]
    if solve_every > 1 or tau > 0.0:  # the row ends with the step count t
        t = state[m0 + 3 * k]
        solve = first or int(t) % solve_every == 0
        if tau > 0.0:
            alpha = alpha / (1.0 + t / tau)
        state[m0 + 3 * k] = t + 1.0
    robust_row(
        state[:th].reshape((NUM_JOINTS, f)),
        state[th:m0].reshape((k, k)),
        state[m0 : m0 + k],
        state[m0 + k : m0 + 2 * k],
        state[m0 + 2 * k : m0 + 3 * k],
        s_t, a_t, prob_t, r_t, s_tp1, first,
        cfg[GAMMA], cfg[LAM], cfg[BETA], alpha, cfg[BOUND], cfg[DELTA], cfg[REG],
        int(cfg[RBF]), cfg[WIDTH], cfg[MAX_STEP], n_pol, cfg[POLICY_WIDTH], solve,
    )  # fmt: skip


@row_kernel(HEALTHY_SIGNATURE)
def robust_healthy(state, cfg, limit):
    """M, b and [v; w] finite and <= limit (z is bounded: |features| <= 1, so
    |z| <= 1 / (1 - gamma lambda); theta is clipped and non-finite only if w is)."""
    k = int(cfg[DIM])
    n_pol = int(cfg[POLICY_RBF])
    th = NUM_JOINTS * (STATE_DIM + n_pol * n_pol)
    return row_within(state[th : th + k * k + 2 * k], limit)


class RobustNAC(RowLearner):
    """N independent robust RLS-NAC learners (see the module docstring)."""

    config_type = RobustNACConfig
    act_kernel = robust_act
    step_kernel = robust_step
    healthy_kernel = robust_healthy

    def __init__(self, config, num_trials: int):
        if isinstance(config, RobustNACConfig):
            k = config.critic_dim
            self.layout = {
                "theta": (NUM_JOINTS, config.policy_dim),
                "m": (k, k),
                "b": (k,),
                "vw": (k,),
                "z": (k,),
            }
            if config.solve_every > 1 or config.alpha_tau > 0.0:
                self.layout["count"] = ()
        super().__init__(config, num_trials)

    @property
    def kernel_config(self) -> tuple[float, ...]:
        """In the order GAMMA, LAM, BETA, ALPHA, BOUND, DELTA, REG, RBF, WIDTH, MAX_STEP, DIM,
        POLICY_RBF, POLICY_WIDTH."""
        c = self.config
        return (c.gamma, c.lam, c.beta, c.alpha, c.bound, c.delta, c.reg, float(c.rbf),
                c.rbf_width, c.max_step, float(c.critic_dim), float(c.policy_rbf),
                c.policy_rbf_width, float(c.solve_every), c.alpha_tau)  # fmt: skip

    def initial_row(self) -> np.ndarray:
        """theta_0 = 0, M_{-1} = delta I, b_{-1} = 0, [v; w]_{-1} = 0, z = 0."""
        k, th = self.config.critic_dim, self.config.theta_dim
        row = np.zeros(th + k * k + 3 * k + ("count" in self.layout))
        row[th : th + k * k] = (self.config.delta * np.eye(k)).ravel()
        return row

    def policy_arrays(self) -> dict[str, np.ndarray]:
        """What policy.npz holds: theta (N, 2, F) and, per trial, the policy's features
        (policy_rbf, policy_rbf_width), so that `policy_actions` can rebuild psi(s)."""
        n, c = self.num_trials, self.config
        return {
            "theta": self.theta.copy(),
            "policy_rbf": np.full(n, c.policy_rbf, dtype=np.int64),
            "policy_rbf_width": np.full(n, c.policy_rbf_width),
        }


def policy_actions(run_dir, trial: int = 0, seed: int = 0, greedy: bool = False):
    """act(obs (2,)) -> directions (2,): trial `trial`'s policy of a nac-robust run
    (its policy.npz), sampled through `robust_act` with a generator seeded by `seed`
    (greedy: its most likely action, `rlsnac.learners.logistic_policy.greedy_uniforms`)."""
    from pathlib import Path

    from rlsnac.core import robot

    path = Path(run_dir) / "policy.npz"
    with np.load(path) as f:
        theta = np.asarray(f["theta"], dtype=np.float64)
        n_pol = int(f["policy_rbf"][trial]) if "policy_rbf" in f else 0
        width = float(f["policy_rbf_width"][trial]) if "policy_rbf_width" in f else 1.0
    if not 0 <= trial < theta.shape[0]:
        raise ValueError(f"trial={trial} is outside 0..{theta.shape[0] - 1} for {path}")
    config = RobustNACConfig(policy_rbf=n_pol, policy_rbf_width=width)
    if theta.shape[1:] != (NUM_JOINTS, config.policy_dim):
        raise ValueError(f"{path}: theta {theta.shape[1:]} does not fit policy_rbf={n_pol}")
    learner = RobustNAC(config, 1)
    learner.theta[0] = theta[trial]
    uniforms = logistic_policy.greedy_uniforms(seed, greedy)

    def act(obs: np.ndarray) -> np.ndarray:
        s = robot.features(np.asarray(obs, dtype=np.float64)[None, :])
        return learner.act(s, uniforms())[0]

    return act

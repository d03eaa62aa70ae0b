"""Learners: the RLS recursion against a direct solve, gradients, bounds, batching."""

import numpy as np
import pytest
from _helpers import random_stream
from _reference import grad_log_prob, log_prob, rls_update, sigmoid

from rlsnac.learners import logistic_policy
from rlsnac.learners.nac import CRITIC_DIM, RLSNAC, NACConfig
from rlsnac.learners.sga import SGA, SGAConfig


@pytest.mark.parametrize("lam,beta", [(0.5, 0.99), (0.9, 0.95), (0.0, 1.0)])
def test_rls_critic_equals_direct_least_squares(lam, beta):
    """[v_t; w_t] from eqs. (5)-(6) equals M_t^{-1} b_t built from the same stream."""
    cfg = NACConfig(alpha=0.05, beta=beta, lam=lam)  # a large alpha so theta really moves
    rng = np.random.default_rng(42)
    steps = 300
    s, r, u = random_stream(rng, 1, steps)
    learner = RLSNAC(cfg, 1)
    m = b = z = None
    worst = 0.0
    for t in range(steps):
        theta_t = learner.theta.copy()
        a_t = learner.act(s[t], u[t])
        learner.update(s[t], a_t, r[t], s[t + 1])
        g = grad_log_prob(theta_t, s[t], a_t)[0]
        x_t = np.concatenate([s[t][0], g])
        d_t = np.concatenate([s[t][0] - cfg.gamma * s[t + 1][0], g])
        if t == 0:
            z = x_t
            m = cfg.delta * np.eye(CRITIC_DIM) + np.outer(z, d_t)
            b = z * r[t][0]
        else:
            z = cfg.gamma * cfg.lam * z + x_t
            m = cfg.beta * m + np.outer(z, d_t)
            b = cfg.beta * b + z * r[t][0]
        direct = np.linalg.solve(m, b)
        rel = np.abs(learner.vw[0] - direct).max() / np.abs(direct).max()
        worst = max(worst, rel)
        if t in (0, 1, steps - 1):
            np.testing.assert_allclose(learner.p[0], np.linalg.inv(m), rtol=1e-6, atol=1e-9)
    assert worst < 1e-8
    assert np.abs(learner.theta).max() > 0.1  # the actor really moved along the way


def test_first_step_is_paper_initialisation():
    cfg = NACConfig()
    rng = np.random.default_rng(0)
    s, r, u = random_stream(rng, 1, 1)
    learner = RLSNAC(cfg, 1)
    a = learner.act(s[0], u[0])
    learner.update(s[0], a, r[0], s[1])
    g = grad_log_prob(np.zeros((1, 2, 3)), s[0], a)[0]
    z0 = np.concatenate([s[0][0], g])
    d0 = np.concatenate([s[0][0] - cfg.gamma * s[1][0], g])
    m0 = cfg.delta * np.eye(9) + np.outer(z0, d0)
    np.testing.assert_allclose(learner.vw[0], np.linalg.solve(m0, z0 * r[0][0]), rtol=1e-12)
    np.testing.assert_allclose(learner.theta.reshape(6), cfg.alpha * learner.vw[0, 3:], rtol=1e-12)


def test_grad_log_prob_equals_finite_differences():
    rng = np.random.default_rng(3)
    n = 8
    theta = rng.normal(0, 2, size=(n, 2, 3))
    s = np.concatenate([rng.uniform(-1, 1, (n, 2)), np.ones((n, 1))], axis=1)
    a = rng.choice([-1.0, 1.0], size=(n, 2))
    g = grad_log_prob(theta, s, a)
    h = 1e-6
    fd = np.zeros_like(g)
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        e = e.reshape(2, 3)
        fd[:, i] = (log_prob(theta + e, s, a) - log_prob(theta - e, s, a)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)


def test_policy_is_numerically_safe_at_huge_logits():
    theta = np.full((1, 2, 3), 1e6)
    s = np.array([[1.0, -1.0, 1.0]])
    with np.errstate(all="raise"):
        p = logistic_policy.prob_plus(theta, s)
        g = grad_log_prob(theta, s, np.array([[1.0, -1.0]]))
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(g))


def test_sampling_frequency_matches_probability():
    theta = np.tile(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -2.0]]), (20000, 1, 1))
    s = np.tile([0.3, -0.2, 1.0], (20000, 1))
    a = logistic_policy.sample(theta, s, np.random.default_rng(0).random((20000, 2)))
    freq = (a == 1).mean(axis=0)
    np.testing.assert_allclose(freq, sigmoid(np.array([1.0, -2.0])), atol=0.01)


@pytest.mark.parametrize(
    "make",
    [
        lambda: RLSNAC(NACConfig(alpha=50.0, bound=2.0), 3),
        lambda: SGA(SGAConfig(alpha=50.0, bound=2.0), 3),
    ],
)
def test_theta_stays_within_bound(make):
    learner = make()
    rng = np.random.default_rng(1)
    s, r, u = random_stream(rng, 3, 200)
    hit = False
    for t in range(200):
        a = learner.act(s[t], u[t])
        learner.update(s[t], a, 10 * r[t], s[t + 1])
        assert np.abs(learner.theta).max() <= 2.0
        hit |= bool(np.isclose(np.abs(learner.theta).max(), 2.0))
    assert hit  # the bound was actually reached, so clipping was exercised


@pytest.mark.parametrize("cls,cfg", [(RLSNAC, NACConfig(alpha=0.01)), (SGA, SGAConfig())])
def test_vectorized_learner_equals_single(cls, cfg):
    rng = np.random.default_rng(9)
    n, steps = 5, 150
    s, r, u = random_stream(rng, n, steps)
    batch = cls(cfg, n)
    singles = [cls(cfg, 1) for _ in range(n)]
    for t in range(steps):
        a = batch.act(s[t], u[t])
        batch.update(s[t], a, r[t], s[t + 1])
        for k, one in enumerate(singles):
            a_k = one.act(s[t][k : k + 1], u[t][k : k + 1])
            np.testing.assert_array_equal(a_k, a[k : k + 1])
            one.update(s[t][k : k + 1], a_k, r[t][k : k + 1], s[t + 1][k : k + 1])
    for k, one in enumerate(singles):
        np.testing.assert_array_equal(one.theta[0], batch.theta[k])


def test_sga_update_by_hand():
    cfg = SGAConfig(alpha=0.1, trace=0.5, baseline_rate=0.2)
    learner = SGA(cfg, 1)
    s = np.array([[0.5, -0.5, 1.0]])
    a = np.array([[1.0, -1.0]])
    learner.update(s, a, np.array([2.0]), s)
    e0 = grad_log_prob(np.zeros((1, 2, 3)), s, a)[0]
    np.testing.assert_allclose(learner.theta.reshape(6), 0.1 * 2.0 * e0)
    assert learner.baseline[0] == pytest.approx(0.4)
    theta1 = learner.theta.copy()
    learner.update(s, a, np.array([1.0]), s)
    e1 = grad_log_prob(theta1, s, a)[0]
    np.testing.assert_allclose(
        learner.theta.reshape(6), theta1.reshape(6) + 0.1 * (1.0 - 0.4) * (e1 + 0.5 * e0)
    )


def test_inactive_rows_are_frozen():
    learner = RLSNAC(NACConfig(alpha=0.1), 2)
    rng = np.random.default_rng(2)
    s, r, u = random_stream(rng, 2, 3)
    learner.update(s[0], learner.act(s[0], u[0]), r[0], s[1])
    frozen = learner.get_state()
    learner.update(s[1], learner.act(s[1], u[1]), r[1], s[2], active=np.array([True, False]))
    np.testing.assert_array_equal(learner.theta[1], frozen["theta"][1])
    np.testing.assert_array_equal(learner.p[1], frozen["p"][1])
    assert not np.array_equal(learner.theta[0], frozen["theta"][0])


def test_rls_update_is_sherman_morrison_of_the_direct_update():
    """rls_update (eqs. 5, 6) on a batch: P_t = (beta M + z d^T)^-1 and
    [v;w]_t = P_t (beta b + z r) when P_{t-1} = M^-1 and [v;w]_{t-1} = M^-1 b."""
    rng = np.random.default_rng(5)
    n, k, beta = 4, CRITIC_DIM, 0.97
    m = rng.normal(size=(n, k, k)) + 5 * np.eye(k)
    b = rng.normal(size=(n, k))
    z, d, r = rng.normal(size=(n, k)), rng.normal(size=(n, k)), rng.normal(size=n)
    p_tm1 = np.linalg.inv(m)
    vw_tm1 = np.linalg.solve(m, b[..., None])[..., 0]
    p_t, vw_t = rls_update(p_tm1, vw_tm1, z, d, r, beta)
    m_t = beta * m + z[:, :, None] * d[:, None, :]
    np.testing.assert_allclose(p_t, np.linalg.inv(m_t), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        vw_t, np.linalg.solve(m_t, (beta * b + z * r[:, None])[..., None])[..., 0], rtol=1e-9
    )
    # Inputs are left alone (it returns new arrays), and bad shapes are refused.
    np.testing.assert_array_equal(p_tm1, np.linalg.inv(m))
    with pytest.raises(ValueError, match="do not agree"):
        rls_update(p_tm1[:, :3], vw_tm1, z, d, r, beta)


def _interleaved_states(monkeypatch, through_dispatcher: bool) -> list[np.ndarray]:
    """Three row learners of different kinds stepped in turn in one process; their states."""
    from rlsnac.learners import base as learner_mod
    from rlsnac.learners.registry import learner_entry

    learner_mod._ENTRY_POINTS.clear()
    if through_dispatcher:
        monkeypatch.setattr(learner_mod, "_call_batch", lambda dispatcher, *a: dispatcher(*a))
    rng = np.random.default_rng(7)
    s, r, u = random_stream(rng, 2, 60)
    learners = []
    for algo in ("nac", "sga", "nac-robust"):
        e = learner_entry(algo)
        learners.append(e.learner(e.config(), 2))
    for t in range(60):
        for lr in learners:
            a = lr.act(s[t], u[t])
            lr.update(s[t], a, r[t], s[t + 1])
            assert lr.healthy(1e100).all()
    return [lr.state.copy() for lr in learners]


def test_cached_entry_points_equal_the_dispatcher_bit_for_bit(monkeypatch):
    """`learner._call_batch` skips the dispatcher's typing once an overload is known; with
    learners of three kinds interleaved, each must still run its own kernel."""
    fast = _interleaved_states(monkeypatch, through_dispatcher=False)
    from rlsnac.learners import base as learner_mod

    # step and healthy of each kind, act of two (nac and sga share the paper's policy)
    assert len(learner_mod._ENTRY_POINTS) == 8
    slow = _interleaved_states(monkeypatch, through_dispatcher=True)
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(f, s)

"""The model-based learner (rlsnac.learners.mbie): its planner against a brute-force oracle,
the plan tracking the current model, optimism, determinism, resume, config errors, and
quick learning on the kinematic crawler."""

import itertools

import numpy as np
import pytest

from rlsnac.core.errors import UsageError
from rlsnac.core.seeding import BlockUniform, trial_seeds
from rlsnac.core.state_files import read_state, write_state
from rlsnac.learners import mbie
from rlsnac.learners.mbie import MBIEConfig, MBIELearner
from rlsnac.sims.kinematic import KinematicCrawler
from rlsnac.training import kinematic_loop
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train

LIMIT = 1.7421198767694266


def _successor(c, a, o, b2, w2):
    g1, g2 = (1 if a & 1 else -1), (1 if a & 2 else -1)
    return (c // b2 + g1 * (o // (w2 + 1))) * b2 + c % b2 + g2 * (o % (w2 + 1))


def _random_model(rng, b1, b2, w1, w2, untried=3):
    """Counts of a tiny MDP on a b1 x b2 grid whose successors stay on the grid."""
    s, k = b1 * b2, (w1 + 1) * (w2 + 1)
    n_next = np.zeros((s, 4, k))
    for c, a, o in itertools.product(range(s), range(4), range(k)):
        j = _successor(c, a, o, b2, w2)
        i1 = c // b2 + (1 if a & 1 else -1) * (o // (w2 + 1))
        i2 = c % b2 + (1 if a & 2 else -1) * (o % (w2 + 1))
        if 0 <= i1 < b1 and 0 <= i2 < b2 and 0 <= j < s:
            n_next[c, a, o] = rng.integers(0, 4)
    for c, a in rng.choice(s * 4, untried, replace=False).reshape(-1, 1) // [4, 1] % [s, 4]:
        n_next[c, a] = 0.0  # some pairs never tried
    n = n_next.sum(axis=2)
    rsum = rng.normal(1.0, 1.0, (s, 4)) * n
    return n, rsum, n_next


def _brute_force_v(n, rsum, n_next, gamma, beta, v_max, b2, w2, known=1, q_c=None):
    """max over all 4^S deterministic policies of V^pi, each solved exactly (a linear system),
    for the optimistic model of the module docstring."""
    s, k = n_next.shape[0], n_next.shape[2]
    best = np.full(s, -np.inf)
    for pi in itertools.product(range(4), repeat=s):
        p, r = np.zeros((s, s)), np.zeros(s)
        for c, a in enumerate(pi):
            if n[c, a] >= known:
                r[c] = rsum[c, a] / n[c, a] + beta / np.sqrt(n[c, a])
                for o in range(k):
                    if n_next[c, a, o]:
                        p[c, _successor(c, a, o, b2, w2)] += gamma * n_next[c, a, o] / n[c, a]
            else:
                r[c] = v_max if q_c is None else q_c[0, a]  # the coarse grid is one cell
        best = np.maximum(best, np.linalg.solve(np.eye(s) - p, r))
    return best


@pytest.mark.parametrize("coarse", [False, True])
def test_planner_equals_brute_force_oracle(coarse):
    rng = np.random.default_rng(0)
    b1, b2, w1, w2 = 2, 3, 1, 1
    n, rsum, n_next = _random_model(rng, b1, b2, w1, w2)
    gamma, beta, v_max, known = 0.9, 0.3, 25.0, (2 if coarse else 1)
    q_c = rng.normal(10.0, 2.0, (1, 4))
    q = np.full((b1 * b2, 4), v_max)
    v = np.full(b1 * b2, v_max)
    mbie.plan(n, rsum, n_next, q, v, 400, float(known), gamma, beta, v_max, b1, b2, w2,
              q_c, 1 if coarse else 0, 1)  # fmt: skip
    want = _brute_force_v(n, rsum, n_next, gamma, beta, v_max, b2, w2, known,
                          q_c if coarse else None)  # fmt: skip
    np.testing.assert_allclose(v, want, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(v, q.max(axis=1))


def _reference_q(learner, trial, gamma, beta, v_max):
    """Value iteration to convergence, in numpy, on the learner's current (fine) model."""
    c = learner.config
    (b1, b2), (w1, w2) = c.fine
    n, rsum, n_next = learner.n[trial], learner.rsum[trial], learner.n_next[trial]
    s, k = n.shape[0], n_next.shape[2]
    succ = np.array([[[_successor(x, a, o, b2, w2) % s for o in range(k)] for a in range(4)]
                     for x in range(s)])  # fmt: skip
    tried = n >= 1
    safe = np.where(tried, n, 1.0)
    v = np.full(s, v_max)
    for _ in range(3000):
        q = rsum / safe + beta / np.sqrt(safe) + gamma * (n_next * v[succ]).sum(axis=2) / safe
        q = np.where(tried, q, v_max)
        v = q.max(axis=1)
    return q


def test_planned_q_is_the_fixed_point_of_the_current_model():
    """With enough sweeps per step the learner's Q is, at every step, the optimistic
    model's fixed point for the counts so far (not for an older model)."""
    cfg = MBIEConfig(shoulder_deg=13.0, elbow_deg=13.0, coarsen=0, sweeps=400, gamma=0.9,
                     factored=0)  # fmt: skip
    learner = MBIELearner(cfg, 1)
    seeds = trial_seeds(0, 1)
    sim = KinematicCrawler([seeds[0][0]])
    uniforms = BlockUniform([seeds[0][1]], (2,))
    active, rewards = np.ones(1, bool), np.zeros((1, 1))
    for t in range(250):
        kinematic_loop.advance(learner, sim, uniforms, t, t + 1, 1e100, active, rewards)
        if t in (40, 249):
            want = _reference_q(learner, 0, cfg.gamma, cfg.beta, cfg.v_max)
            np.testing.assert_allclose(learner.q[0], want, rtol=1e-9, atol=1e-9)


def _reference_q_factored(learner, trial, gamma, beta, v_max, pool, own=0):
    """Value iteration to convergence, in numpy, on the learner's factored model: each
    joint's own moves, every untried pair's reward from its coarse pair (or r_max)."""
    c = learner.config
    (b1, b2), _ = c.fine
    (cb1, cb2), _ = c.coarse
    r_max = v_max * (1.0 - gamma)
    n, rsum = learner.n[trial], learner.rsum[trial]
    n_c, rsum_c = learner.coarse_n[trial], learner.coarse_rsum[trial]
    m1, m2 = learner.joint1[trial], learner.joint2[trial]
    n_next, w2 = learner.n_next[trial], c.fine[1][1]
    s = b1 * b2
    p = np.zeros((s, 4, s))  # P(c' | c, a) = P_1 P_2
    seen = np.zeros((s, 4), bool)
    r = np.full((s, 4), r_max)
    for x, a in itertools.product(range(s), range(4)):
        i1, i2, a1, a2 = x // b2, x % b2, a & 1, a >> 1
        t1, t2 = m1[i1, a1].sum(), m2[i2, a2].sum()
        seen[x, a] = t1 > 0 and t2 > 0
        for o1, o2 in itertools.product(range(m1.shape[2]), range(m2.shape[2])):
            w = m1[i1, a1, o1] * m2[i2, a2, o2]
            if w:
                j = (i1 + (2 * a1 - 1) * o1) * b2 + i2 + (2 * a2 - 1) * o2
                p[x, a, j] += w / (t1 * t2)
        cc = mbie.cell_index(-1 + (2 * i1 + 1) / b1, cb1) * cb2 + mbie.cell_index(
            -1 + (2 * i2 + 1) / b2, cb2)  # fmt: skip
        if own and n[x, a] >= own:  # its own successor counts
            seen[x, a] = True
            p[x, a] = 0.0
            for o in np.flatnonzero(n_next[x, a]):
                p[x, a, _successor(x, a, o, b2, w2)] += n_next[x, a, o] / n[x, a]
        if n[x, a] >= 1:
            r[x, a] = rsum[x, a] / n[x, a] + beta / np.sqrt(n[x, a])
        elif n_c[cc, a] > 0:
            r[x, a] = min(r_max, rsum_c[cc, a] / n_c[cc, a] + beta / np.sqrt(n_c[cc, a]) + pool)
    v = np.full(s, v_max)
    for _ in range(3000):
        q = np.where(seen, r + gamma * p @ v, v_max)
        v = q.max(axis=1)
    return q


@pytest.mark.parametrize("own", [0, 2])
def test_factored_plan_is_the_fixed_point_of_the_factored_model(own):
    """The same for the factored model: the fine plan is, at every step, the fixed point
    of the joints' own transition counts (a pair's own once tried `own` times) and the
    pooled optimism."""
    cfg = MBIEConfig(shoulder_deg=6.5, elbow_deg=13.0, sweeps=400, gamma=0.9, pool_bonus=0.2,
                     factored=1, own_after=own)  # fmt: skip
    learner = MBIELearner(cfg, 1)
    seeds = trial_seeds(3, 1)
    sim = KinematicCrawler([seeds[0][0]])
    uniforms = BlockUniform([seeds[0][1]], (2,))
    active, rewards = np.ones(1, bool), np.zeros((1, 1))
    for t in range(300):
        kinematic_loop.advance(learner, sim, uniforms, t, t + 1, 1e100, active, rewards)
        if t in (30, 299):
            want = _reference_q_factored(learner, 0, cfg.gamma, cfg.beta, cfg.v_max, 0.2, own)
            np.testing.assert_allclose(learner.q[0], want, rtol=1e-9, atol=1e-9)


def test_optimism_prefers_untried_actions():
    """After one transition the tried pair's Q falls below V_max, the other three stay at
    V_max (through the coarse plan), and the policy picks one of them."""
    cfg = MBIEConfig()
    learner = MBIELearner(cfg, 1)
    s = np.array([[0.0, 0.0, 1.0]])
    a = learner.act(s, np.array([[0.0, 0.0]]))
    learner.update(s, a, np.array([0.5]), s)
    (b1, b2), _ = cfg.fine
    cell = mbie.cell_index(0.0, b1) * b2 + mbie.cell_index(0.0, b2)
    tried = int(a[0, 0] > 0) + 2 * int(a[0, 1] > 0)
    q = learner.q[0, cell]
    assert q[tried] < cfg.v_max
    assert [q[x] for x in range(4) if x != tried] == [cfg.v_max] * 3
    for u in (0.0, 0.4, 0.99):
        b = learner.act(s, np.array([[u, 0.0]]))
        assert int(b[0, 0] > 0) + 2 * int(b[0, 1] > 0) != tried


def _run(seed, steps=600, trials=2, **kw):
    cfg = TrainConfig(sim="kinematic", algo="mbie", trials=trials, steps=steps, seed=seed,
                      learner=MBIEConfig(**kw))  # fmt: skip
    return train(cfg)


def test_same_seed_same_rewards_bit_for_bit():
    a, b, c = _run(0), _run(0), _run(1)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    assert not np.array_equal(a.rewards, c.rewards)


def test_resume_from_a_state_file_is_bit_identical(tmp_path):
    """A learner written to a checkpoint file mid-run and read back into a new one goes
    on exactly as the one that never stopped."""
    cfg = MBIEConfig()
    seeds = trial_seeds(5, 2)

    def parts():
        sim = KinematicCrawler([e for e, _ in seeds])
        return sim, BlockUniform([p for _, p in seeds], (2,))

    whole = MBIELearner(cfg, 2)
    sim, u = parts()
    ref = np.zeros((2, 900))
    kinematic_loop.advance(whole, sim, u, 0, 900, 1e100, np.ones(2, bool), ref)

    first = MBIELearner(cfg, 2)
    sim, u = parts()
    out = np.zeros((2, 900))
    kinematic_loop.advance(first, sim, u, 0, 377, 1e100, np.ones(2, bool), out[:, :377])
    write_state(tmp_path / "learner.npz", first.get_state())
    second = MBIELearner(cfg, 2)
    second.set_state(read_state(tmp_path / "learner.npz"))
    tail = np.zeros((2, 900 - 377))
    kinematic_loop.advance(second, sim, u, 377, 900, 1e100, np.ones(2, bool), tail)
    out[:, 377:] = tail
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_array_equal(second.state, whole.state)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("shoulder_deg", 1.0, r"shoulder_deg=1.0 is outside \[2, 39\]"),
        ("elbow_deg", float("nan"), "elbow_deg=nan is not finite"),
        ("coarsen", 1, "coarsen=1 is not 0"),
        ("coarsen", -2, "coarsen=-2 is not a non-negative integer"),
        ("known", 0, "known=0 is not a positive integer"),
        ("gamma", 1.0, r"gamma=1.0 is outside \(0, 1\)"),
        ("beta", -0.1, "beta=-0.1 is outside"),
        ("r_max", float("inf"), "r_max=inf is not finite"),
        ("plan_every", 2.5, "plan_every=2.5 is not a positive integer"),
        ("sweeps", 0, "sweeps=0 is not a positive integer"),
        ("factored", 2, "factored=2 is not 0 or 1"),
        ("pool_bonus", -1.0, "pool_bonus=-1.0 is outside"),
        ("own_after", -1, "own_after=-1 is not a non-negative integer"),
    ],
)
def test_bad_config_is_refused_in_one_line(field, value, message):
    with pytest.raises(UsageError, match=message) as err:
        MBIEConfig(**{field: value})
    assert "\n" not in str(err.value)


def test_learns_quickly_on_the_kinematic_crawler():
    """Every trial walks at >= 90 % of the limit over steps 5,000-6,000."""
    res = _run(0, steps=6000, trials=2)
    tail = res.rewards[:, -1000:].mean(axis=1)
    assert (tail >= 0.9 * LIMIT).all(), tail

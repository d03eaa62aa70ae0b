"""The robust RLS-NAC (rlsnac.learners.nac_robust): each departure from the paper against an oracle.

The critic against a direct solve of its own normal equations (built here in numpy
from the same stream), the value features against their formula, the all-off learner
against the paper's, the capped step, no wind-up over a long near-deterministic
stretch (where the paper's forgetting does wind up), resume bit for bit.
"""

import numpy as np
import pytest
from _helpers import ROOT, random_stream

from rlsnac.core.errors import UsageError
from rlsnac.learners.nac import RLSNAC, NACConfig
from rlsnac.learners.nac_robust import RobustNAC, RobustNACConfig
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train


def _phi(s, n, width):
    """The value features by their formula (an independent numpy version)."""
    if n == 0:
        return s.copy()
    c = np.linspace(-1.0, 1.0, n)
    c1, c2 = np.meshgrid(c, c, indexing="ij")
    sig = width * 2.0 / (n - 1)
    bumps = np.exp(-((s[0] - c1) ** 2 + (s[1] - c2) ** 2) / (2 * sig**2))
    return np.concatenate([s, bumps.ravel()])


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(lam=0.5, rbf=4, rbf_width=0.7, reg=0.3, beta=0.95),
        dict(lam=0.0, rbf=0, reg=1.0, beta=1.0),
        dict(policy_rbf=0, solve_every=1, max_step=0.0),
        dict(policy_rbf=3, policy_rbf_width=0.8),
        dict(lam=0.5, policy_rbf=2, policy_rbf_width=1.3, solve_every=3, alpha_tau=40.0),
    ],
    ids=[
        "defaults",
        "rbf4-reg",
        "no-rbf-no-forgetting",
        "paper-policy",
        "policy-rbf3",
        "policy-rbf2-every3",
    ],  # fmt: skip
)
def test_critic_equals_direct_solve_of_its_normal_equations(kw):
    """M_0 = delta I + z_0 d_0^T, M_t = beta M_{t-1} + (1 - beta) reg delta I + z_t d_t^T,
    b_t = beta b_{t-1} + z_t r_t, [v; w]_t = M_t^-1 b_t, with phi = [s, RBFs]; and the
    closed form M_t = sum beta^(t-k) z_k d_k^T + (beta^t + reg (1 - beta^t)) delta I.
    With policy_rbf the compatible features are those of the policy over psi(s) (by their
    formula here); with solve_every R, [v; w] is the solve of step R floor(t / R) and the
    actor steps with alpha / (1 + t / alpha_tau)."""
    cfg = RobustNACConfig(alpha=0.05, **kw)
    rng = np.random.default_rng(11)
    steps = 300
    s, r, u = random_stream(rng, 1, steps)
    learner = RobustNAC(cfg, 1)
    k = cfg.critic_dim
    data = np.zeros((k, k))
    worst = 0.0
    direct = np.zeros(k)
    for t in range(steps):
        theta_t = learner.theta.copy()
        a_t = learner.act(s[t], u[t])
        learner.update(s[t], a_t, r[t], s[t + 1])
        g = _grad_log_pi(theta_t[0], s[t][0], a_t[0], cfg)
        phi_t = _phi(s[t][0], cfg.rbf, cfg.rbf_width)
        phi_1 = _phi(s[t + 1][0], cfg.rbf, cfg.rbf_width)
        x_t = np.concatenate([phi_t, g])
        d_t = np.concatenate([phi_t - cfg.gamma * phi_1, g])
        if t == 0:
            z = x_t
            m = cfg.delta * np.eye(k) + np.outer(z, d_t)
            b = z * r[t][0]
        else:
            z = cfg.gamma * cfg.lam * z + x_t
            m = cfg.beta * m + (1 - cfg.beta) * cfg.reg * cfg.delta * np.eye(k) + np.outer(z, d_t)
            b = cfg.beta * b + z * r[t][0]
        data = (cfg.beta if t else 1.0) * data + np.outer(z, d_t)
        if t % cfg.solve_every == 0:
            direct = np.linalg.solve(m, b)
        worst = max(worst, np.abs(learner.vw[0] - direct).max() / np.abs(direct).max())
        alpha_t = cfg.alpha / (1.0 + t / cfg.alpha_tau) if cfg.alpha_tau else cfg.alpha
        w = direct[-cfg.theta_dim :]
        if cfg.max_step and alpha_t * np.linalg.norm(w) > cfg.max_step:
            alpha_t = cfg.max_step / np.linalg.norm(w)
        step = np.clip(theta_t[0] + alpha_t * w.reshape(2, -1), -100, 100)
        np.testing.assert_allclose(learner.theta[0], step, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(learner.z[0], z, rtol=1e-12, atol=1e-12)
    assert worst < 1e-8
    ridge = (cfg.beta ** (steps - 1) + cfg.reg * (1 - cfg.beta ** (steps - 1))) * cfg.delta
    np.testing.assert_allclose(learner.m[0], data + ridge * np.eye(k), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(learner.b[0], b, rtol=1e-12)
    assert np.abs(learner.theta).max() > 0.1  # the actor really moved along the way


def _psi(s, cfg):
    return _phi(s, cfg.policy_rbf, cfg.policy_rbf_width)


def _log_pi(theta, s, a, cfg):
    """log pi(a | s) = sum_i log sigmoid(a_i theta_i^T psi(s)), by its formula."""
    return float(-np.logaddexp(0.0, -a * (theta @ _psi(s, cfg))).sum())


def _grad_log_pi(theta, s, a, cfg):
    """grad_theta log pi(a | s) (2 F,) by its formula: ((a_i + 1) / 2 - sigmoid) psi."""
    psi = _psi(s, cfg)
    p = 1.0 / (1.0 + np.exp(-(theta @ psi)))
    return np.outer((a + 1.0) / 2.0 - p, psi).ravel()


@pytest.mark.parametrize("n, width", [(0, 1.0), (2, 1.0), (3, 0.7), (5, 1.5)])
def test_policy_compatible_features_are_finite_differences_of_log_pi(n, width):
    """The learner's own kernels: pi(a_i = +1 | s) from its act kernel (`robust_act`) and
    g from `compatible_row` (what the critic regresses on), against central differences
    of log pi(a | s) over theta (2, 3 + n^2), for every action and random theta, s."""
    from rlsnac.learners.nac_robust import compatible_row

    cfg = RobustNACConfig(policy_rbf=n, policy_rbf_width=width)
    learner = RobustNAC(cfg, 1)
    rng = np.random.default_rng(7 + n)
    f, h = cfg.policy_dim, 1e-6
    for _ in range(5):
        theta = rng.normal(0.0, 2.0, size=(2, f))
        learner.theta[0] = theta
        s = np.array([[*rng.uniform(-1, 1, 2), 1.0]])
        p = learner.prob_plus(s)
        logits = theta @ _psi(s[0], cfg)
        np.testing.assert_allclose(p[0], 1.0 / (1.0 + np.exp(-logits)), rtol=1e-12)
        for a in ([1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]):
            a = np.array(a)
            g = np.empty(2 * f)
            compatible_row(s[0], a, p[0], n, width, np.empty(f), g)
            fd = np.empty(2 * f)
            for q in range(2 * f):
                e = np.zeros(2 * f)
                e[q] = h
                up = _log_pi(theta + e.reshape(2, f), s[0], a, cfg)
                down = _log_pi(theta - e.reshape(2, f), s[0], a, cfg)
                fd[q] = (up - down) / (2 * h)
            np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)


#: sha256 of the rewards of `_reference_run(name)`, recorded with nac-robust's code before
#: policy_rbf, solve_every and alpha_tau existed (their "off" values are that code).
FIRST_LEARNER_REWARDS = {
    "defaults": "4e107e9d3da07d097022d28d9430e9b02a989b93ace51db06c4b8effea8d0308",
    "lam05_rbf4": "3183dc35dd84fa4315df8d035b3175c319a9e7bdeb006222e2a05eba0ee68070",
}


#: nac-robust's first defaults (only departures 1 and 2 on) where they differ from today's
#: (the rest are unchanged).
FIRST_DEFAULTS = dict(
    lam=0.9, max_step=0.0, policy_rbf=0, solve_every=1, alpha_tau=0.0, beta=0.99, bound=100.0
)


def _reference_run(name):
    learner, trials, steps, seed = {
        "defaults": (RobustNACConfig(**FIRST_DEFAULTS), 3, 4000, 5),
        "lam05_rbf4": (
            RobustNACConfig(
                **{**FIRST_DEFAULTS, "lam": 0.5, "rbf": 4, "rbf_width": 0.7, "max_step": 0.002}
            ),
            2,
            3000,
            7,
        ),  # fmt: skip
    }[name]
    cfg = TrainConfig(algo="nac-robust", trials=trials, steps=steps, seed=seed, learner=learner)
    return train(cfg).rewards


@pytest.mark.parametrize("name", list(FIRST_LEARNER_REWARDS))
def test_new_departures_off_are_the_first_learner_bit_for_bit(name):
    """policy_rbf = 0, solve_every = 1, alpha_tau = 0, beta = 0.99, bound = 100 give
    nac-robust as it was before policy_rbf, solve_every and alpha_tau existed, exactly."""
    import hashlib

    r = np.ascontiguousarray(_reference_run(name))
    assert hashlib.sha256(r.tobytes()).hexdigest() == FIRST_LEARNER_REWARDS[name]


def test_value_features_are_the_formula():
    from rlsnac.learners.nac_robust import value_features_row

    rng = np.random.default_rng(4)
    for n, width in [(0, 1.0), (2, 0.5), (3, 1.0), (5, 1.7)]:
        for _ in range(5):
            s = np.array([*rng.uniform(-1, 1, 2), 1.0])
            out = np.empty(3 + n * n)
            value_features_row(s, n, width, out)
            np.testing.assert_allclose(out, _phi(s, n, width), rtol=1e-14)


def test_all_departures_off_is_the_papers_critic_and_actor():
    """reg = 0, rbf = 0, max_step = 0: the paper's RLS-NAC (direct solve vs Sherman-Morrison)."""
    kw = dict(alpha=0.01, beta=0.97, gamma=0.99, lam=0.7, delta=10.0, bound=100.0)
    robust = RobustNAC(RobustNACConfig(reg=0.0, rbf=0, max_step=0.0, **PAPER_POLICY, **kw), 3)
    paper = RLSNAC(NACConfig(**kw), 3)
    rng = np.random.default_rng(8)
    s, r, u = random_stream(rng, 3, 200)
    for t in range(200):
        a = paper.act(s[t], u[t])
        robust.update(s[t], a, r[t], s[t + 1])  # the same actions, so the same stream
        paper.update(s[t], a, r[t], s[t + 1])
        np.testing.assert_allclose(robust.vw, paper.vw, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(robust.theta, paper.theta, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(
        np.linalg.inv(robust.m), paper.p, rtol=1e-6, atol=1e-8 * np.abs(paper.p).max()
    )


#: The paper's policy (theta 2 x 3), the critic solved every step.
PAPER_POLICY = dict(policy_rbf=0, solve_every=1)


def test_actor_step_length_is_capped():
    cap = 0.01
    learner = RobustNAC(RobustNACConfig(alpha=5.0, max_step=cap, **PAPER_POLICY), 2)
    free = RobustNAC(RobustNACConfig(alpha=5.0, max_step=0.0, **PAPER_POLICY), 2)
    rng = np.random.default_rng(2)
    s, r, u = random_stream(rng, 2, 100)
    capped = 0
    for t in range(100):
        before = learner.theta.copy()
        free.set_state(learner.get_state())
        a = learner.act(s[t], u[t])
        learner.update(s[t], a, 10 * r[t], s[t + 1])
        free.update(s[t], a, 10 * r[t], s[t + 1])
        step = (learner.theta - before).reshape(2, 6)
        w = learner.vw[:, -6:]
        length = np.linalg.norm(step, axis=1)
        assert (length <= cap * (1 + 1e-12)).all()
        # Same direction as alpha w; the plain step where alpha |w| <= cap.
        long = 5.0 * np.linalg.norm(w, axis=1) > cap
        capped += long.sum()
        np.testing.assert_allclose(
            step[long], cap * w[long] / np.linalg.norm(w[long], axis=1)[:, None]
        )
        np.testing.assert_allclose(learner.theta[~long], free.theta[~long])
    assert capped > 0


def _deterministic_stretch(cfg, steps):
    """A near-deterministic policy (|theta^T s| ~ 30) visiting a few states, alpha tiny: the
    compatible features are ~1e-13 and excite nothing. Returns max |w| and health per step."""
    learner = RobustNAC(cfg, 1)
    learner.theta[0] = [[0.0, 0.0, 30.0], [0.0, 0.0, -30.0]]
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(8, 2))
    states = np.concatenate([x, np.ones((8, 1))], axis=1)
    worst, healthy = 0.0, True
    for t in range(steps):
        s_t, s_1 = states[t % 8][None], states[(t + 1) % 8][None]
        a = learner.act(s_t, rng.random((1, 2)))
        learner.update(s_t, a, np.array([1.0 + 0.1 * rng.normal()]), s_1)
        healthy = bool(learner.healthy(1e12)[0])
        if not healthy:
            break
        worst = max(worst, np.abs(learner.vw[0, -6:]).max())
    return worst, healthy, t


def test_no_wind_up_over_a_long_deterministic_stretch():
    """20,000 steps (beta^t = 1e-87): the paper's forgetting (reg = 0) lets M decay to 0 in
    the unexcited directions and the critic blows up; reg > 0 keeps M >= reg delta I there."""
    kw = dict(alpha=1e-9, rbf=0, max_step=0.0, beta=0.99, **PAPER_POLICY)
    worst, healthy, t = _deterministic_stretch(RobustNACConfig(reg=0.0, **kw), 20_000)
    assert not healthy  # the test really has wind-up to prevent
    worst, healthy, t = _deterministic_stretch(RobustNACConfig(reg=0.001, **kw), 20_000)
    assert healthy and t == 19_999 and worst < 1.0


def test_config_is_validated():
    for bad in (dict(rbf=1), dict(rbf=9), dict(rbf=-1), dict(reg=1.5), dict(max_step=-1.0),
                dict(rbf_width=0.0), dict(lam=1.2), dict(policy_rbf=1), dict(policy_rbf=9),
                dict(policy_rbf=-1), dict(policy_rbf=2.5), dict(policy_rbf_width=0.0),
                dict(solve_every=0), dict(solve_every=1.5), dict(alpha_tau=-1.0)):  # fmt: skip
        with pytest.raises(UsageError):
            RobustNACConfig(**bad)
    with pytest.raises(ValueError, match="needs a RobustNACConfig"):
        RobustNAC(NACConfig(), 1)


@pytest.mark.parametrize(
    "learner",
    [RobustNACConfig(), RobustNACConfig(policy_rbf=3, solve_every=3, alpha_tau=300.0)],
    ids=["defaults", "policy-rbf3-every3-tau"],
)
def test_resume_from_a_mid_run_checkpoint_is_bit_identical(tmp_path, learner):
    """A run killed after its step-800 checkpoint (the newest generation, at step 1000,
    removed) resumes from step 800 to the same rewards and learner state, bit for bit
    (with policy_rbf, theta (2, 12); with solve_every / alpha_tau, the row's step count)."""
    from rlsnac.core.state_files import read_state
    from rlsnac.training.checkpoints import generations

    cfg = TrainConfig(algo="nac-robust", trials=3, steps=1000, seed=5, learner=learner)
    plain = train(cfg)
    train(cfg, run_dir=tmp_path, checkpoint_every=400)
    folder = tmp_path / "checkpoints" / "unit-000"
    newest, older = generations(folder)
    assert int(read_state(older)["t"]) == 800
    newest.unlink()
    resumed = train(cfg, run_dir=tmp_path, resume=True)
    assert resumed.resumed_from_step == [800] * 3
    np.testing.assert_array_equal(resumed.rewards, plain.rewards)
    for key, value in plain.learner_state["0"].items():
        np.testing.assert_array_equal(resumed.learner_state["0"][key], value, err_msg=key)


def test_trains_on_mujoco_step_by_step():
    res = train(
        TrainConfig(sim="mujoco", algo="nac-robust", trials=2, steps=60, learner=RobustNACConfig()),
        workers=1,
    )
    assert np.isfinite(res.rewards).all() and not res.events
    assert res.learner_state["0"]["m"].shape == (2, 36, 36)
    learner = RobustNACConfig(policy_rbf=2, solve_every=2)
    res = train(
        TrainConfig(sim="mujoco", algo="nac-robust", trials=2, steps=60, learner=learner),
        workers=1,
    )
    assert np.isfinite(res.rewards).all() and not res.events
    assert res.theta.shape == (2, 2, 7) and res.learner_state["0"]["m"].shape == (2, 26, 26)
    assert np.abs(res.theta).max() > 0


def test_policy_npz_and_policy_actions_with_rbf_policy(tmp_path):
    """policy.npz of a policy_rbf run holds theta (N, 2, F) and the features; the registry's
    `policy_actions` replays trial k's policy: the same actions as the learner's act kernel."""
    from rlsnac.core import robot
    from rlsnac.learners.nac_robust import policy_actions
    from rlsnac.training.run_dir import write_run

    learner = RobustNACConfig(policy_rbf=3, policy_rbf_width=0.8, solve_every=4)
    res = train(TrainConfig(algo="nac-robust", trials=2, steps=2000, seed=1, learner=learner))
    write_run(res, tmp_path)
    with np.load(tmp_path / "policy.npz") as f:
        assert f["theta"].shape == (2, 2, 12)
        assert list(f["policy_rbf"]) == [3, 3] and list(f["policy_rbf_width"]) == [0.8, 0.8]
    act = policy_actions(tmp_path, trial=1, seed=3)
    replay = RobustNAC(learner, 1)
    replay.theta[0] = res.theta[1]
    rng = np.random.default_rng(np.random.SeedSequence(3))
    for obs in np.random.default_rng(0).uniform(-1, 1, size=(50, 2)):
        s = robot.features(obs[None, :])
        expected = replay.act(s, rng.random((1, 2)))[0]
        np.testing.assert_array_equal(act(obs), expected)


def test_paper_learner_unchanged_committed_fig1_regenerates_exactly():
    """`--algo nac` is the paper, untouched: renders/fig1_kinematic.json's final velocities."""
    import json

    from rlsnac.training.run_stats import velocity_stats

    meta = json.loads((ROOT / "renders" / "fig1_kinematic.json").read_text())
    cfg = TrainConfig.from_dict(meta["configs"]["nac"]["config"])
    assert cfg.algo == "nac" and cfg.learner == NACConfig()
    res = train(cfg)
    assert (
        velocity_stats(res.rewards, 1000)["per_trial"] == meta["final_velocity"]["nac"]["per_trial"]
    )


def test_ablation_cells_are_direct_runs_with_the_column_overrides(tmp_path):
    import dataclasses
    import json

    from rlsnac.experiments import ablation
    from rlsnac.training.run_stats import velocity_stats

    cols = [("k", "kinematic", 2, 300, {"lam": 0.5, "alpha": 1e-3}, 1)]
    rows = ablation.ablation(cols, rows=[ablation.ROWS[1], ablation.ROWS[-1]], progress=None)
    for (_, algo, learner), row in zip([ablation.ROWS[1], ablation.ROWS[-1]], rows, strict=True):
        cfg = TrainConfig(algo=algo, trials=2, steps=300, seed=0,
                          learner=dataclasses.replace(learner, lam=0.5, alpha=1e-3))  # fmt: skip
        st = velocity_stats(train(cfg).rewards, 1000)
        assert row["cells"]["k"]["mean"] == st["mean"] and row["algo"] == algo
    ablation.write_ablation(rows, tmp_path / "abl", {"x": 1})
    md = (tmp_path / "abl.md").read_text()
    assert md.count("\n") == 4 and "reg = 0" in md
    assert json.loads((tmp_path / "abl.json").read_text())["meta"] == {"x": 1}


def test_fig1_robust_writes_the_three_learners(tmp_path):
    from rlsnac.experiments import ablation

    meta = ablation.fig1_robust("kinematic", tmp_path, trials=2, steps=300, smooth=50)
    assert set(meta["final_velocity"]) == {"nac", "nac-robust", "sga"}
    with np.load(tmp_path / "fig1_robust_kinematic.npz") as f:
        direct = train(TrainConfig(algo="nac-robust", trials=2, steps=300,
                                   learner=RobustNACConfig())).rewards  # fmt: skip
        np.testing.assert_array_equal(f["rewards_nac-robust"], direct)
    assert (tmp_path / "fig1_robust_kinematic.png").stat().st_size > 10_000


def test_default_bound_does_not_bind_where_the_papers_would():
    """Departure 7: with beta = 0.995 the RBF policy's weights outgrow the paper's bound
    M = 100 within 200k steps (clipping coordinates there turned long runs away from the
    learned policy, docs/robust.md); the default bound stays far out of reach."""
    cfg = RobustNACConfig()
    res = train(TrainConfig(algo="nac-robust", trials=2, steps=200_000, seed=0, learner=cfg))
    reach = np.abs(res.theta).reshape(2, -1).max(axis=1)
    assert (reach > 100.0).all(), reach  # the paper's M would have clipped every trial
    assert (reach < 0.5 * cfg.bound).all(), reach


def test_readme_and_docs_headline_numbers():
    """The kinematic headline (10 x 20k, seed 0, defaults; and --lam 0.5) as README and
    docs/robust.md print it."""
    from rlsnac.training.run_stats import velocity_stats

    readme, docs = (ROOT / "README.md").read_text(), (ROOT / "docs" / "robust.md").read_text()
    for lam, text in [(None, "1.718 ± 0.009"), (0.5, "1.683 ± 0.023")]:
        learner = RobustNACConfig() if lam is None else RobustNACConfig(lam=lam)
        st = velocity_stats(train(TrainConfig(algo="nac-robust", learner=learner)).rewards, 1000)
        assert f"{st['mean']:.3f} ± {st['std']:.3f}" == text
        assert text in docs
        if lam is None:  # the README quotes the defaults' headline only
            assert text in readme

"""The robust RLS-NAC (rlsnac.nac_robust): each departure from the paper against an oracle.

The critic against a direct solve of its own normal equations (built here in numpy
from the same stream), the value features against their formula, the all-off learner
against the paper's, the capped step, no wind-up over a long near-deterministic
stretch (where the paper's forgetting does wind up), resume bit for bit.
"""

from pathlib import Path

import numpy as np
import pytest

from rlsnac import policy
from rlsnac.config import NACConfig, TrainConfig
from rlsnac.errors import UsageError
from rlsnac.nac import RLSNAC
from rlsnac.nac_robust import RobustNAC, RobustNACConfig
from rlsnac.train import train


def _random_stream(rng, n, steps):
    x = rng.uniform(-1, 1, size=(steps + 1, n, 2))
    s = np.concatenate([x, np.ones((steps + 1, n, 1))], axis=-1)
    r = rng.normal(1.0, 2.0, size=(steps, n))
    u = rng.random((steps, n, 2))
    return s, r, u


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
    ],
    ids=["defaults", "rbf4-reg", "no-rbf-no-forgetting"],
)
def test_critic_equals_direct_solve_of_its_normal_equations(kw):
    """M_0 = delta I + z_0 d_0^T, M_t = beta M_{t-1} + (1 - beta) reg delta I + z_t d_t^T,
    b_t = beta b_{t-1} + z_t r_t, [v; w]_t = M_t^-1 b_t, with phi = [s, RBFs]; and the
    closed form M_t = sum beta^(t-k) z_k d_k^T + (beta^t + reg (1 - beta^t)) delta I."""
    cfg = RobustNACConfig(alpha=0.05, **kw)
    rng = np.random.default_rng(11)
    steps = 300
    s, r, u = _random_stream(rng, 1, steps)
    learner = RobustNAC(cfg, 1)
    k = cfg.critic_dim
    data = np.zeros((k, k))
    worst = 0.0
    for t in range(steps):
        theta_t = learner.theta.copy()
        a_t = learner.act(s[t], u[t])
        learner.update(s[t], a_t, r[t], s[t + 1])
        g = policy.grad_log_prob(theta_t, s[t], a_t)[0]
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
        direct = np.linalg.solve(m, b)
        worst = max(worst, np.abs(learner.vw[0] - direct).max() / np.abs(direct).max())
        np.testing.assert_allclose(learner.z[0], z, rtol=1e-12, atol=1e-12)
    assert worst < 1e-8
    ridge = (cfg.beta ** (steps - 1) + cfg.reg * (1 - cfg.beta ** (steps - 1))) * cfg.delta
    np.testing.assert_allclose(learner.m[0], data + ridge * np.eye(k), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(learner.b[0], b, rtol=1e-12)
    assert np.abs(learner.theta).max() > 0.1  # the actor really moved along the way


def test_value_features_are_the_formula():
    from rlsnac.nac_robust import value_features_row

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
    robust = RobustNAC(RobustNACConfig(reg=0.0, rbf=0, max_step=0.0, **kw), 3)
    paper = RLSNAC(NACConfig(**kw), 3)
    rng = np.random.default_rng(8)
    s, r, u = _random_stream(rng, 3, 200)
    for t in range(200):
        a = paper.act(s[t], u[t])
        robust.update(s[t], a, r[t], s[t + 1])  # the same actions, so the same stream
        paper.update(s[t], a, r[t], s[t + 1])
        np.testing.assert_allclose(robust.vw, paper.vw, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(robust.theta, paper.theta, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(
        np.linalg.inv(robust.m), paper.p, rtol=1e-6, atol=1e-8 * np.abs(paper.p).max()
    )


def test_actor_step_length_is_capped():
    cap = 0.01
    learner = RobustNAC(RobustNACConfig(alpha=5.0, max_step=cap), 2)
    free = RobustNAC(RobustNACConfig(alpha=5.0, max_step=0.0), 2)
    rng = np.random.default_rng(2)
    s, r, u = _random_stream(rng, 2, 100)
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
    kw = dict(alpha=1e-9, rbf=0, max_step=0.0)
    worst, healthy, t = _deterministic_stretch(RobustNACConfig(reg=0.0, **kw), 20_000)
    assert not healthy  # the test really has wind-up to prevent
    worst, healthy, t = _deterministic_stretch(RobustNACConfig(reg=0.001, **kw), 20_000)
    assert healthy and t == 19_999 and worst < 1.0


def test_config_is_validated():
    for bad in (dict(rbf=1), dict(rbf=9), dict(rbf=-1), dict(reg=1.5), dict(max_step=-1.0),
                dict(rbf_width=0.0), dict(lam=1.2)):  # fmt: skip
        with pytest.raises(UsageError):
            RobustNACConfig(**bad)
    with pytest.raises(ValueError, match="needs a RobustNACConfig"):
        RobustNAC(NACConfig(), 1)


def test_resume_from_a_mid_run_checkpoint_is_bit_identical(tmp_path):
    """A run killed after its step-800 checkpoint (the newest generation, at step 1000,
    removed) resumes from step 800 to the same rewards and learner state, bit for bit."""
    from rlsnac.rundir import generations
    from rlsnac.statefile import read_state

    cfg = TrainConfig(algo="nac-robust", trials=3, steps=1000, seed=5, learner=RobustNACConfig())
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
    assert res.learner_state["0"]["m"].shape == (2, 18, 18)


def test_paper_learner_unchanged_committed_fig1_regenerates_exactly():
    """`--algo nac` is the paper, untouched: renders/fig1_kinematic.json's final velocities."""
    import json

    from rlsnac.rundir import velocity_stats

    meta = json.loads((Path(__file__).parents[1] / "renders" / "fig1_kinematic.json").read_text())
    cfg = TrainConfig.from_dict(meta["configs"]["nac"]["config"])
    assert cfg.algo == "nac" and cfg.learner == NACConfig()
    res = train(cfg)
    assert (
        velocity_stats(res.rewards, 1000)["per_trial"] == meta["final_velocity"]["nac"]["per_trial"]
    )


def test_ablation_cells_are_direct_runs_with_the_column_overrides(tmp_path):
    import dataclasses
    import json

    from rlsnac import ablation
    from rlsnac.rundir import velocity_stats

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
    from rlsnac import ablation

    meta = ablation.fig1_robust("kinematic", tmp_path, trials=2, steps=300, smooth=50)
    assert set(meta["final_velocity"]) == {"nac", "nac-robust", "sga"}
    with np.load(tmp_path / "fig1_robust_kinematic.npz") as f:
        direct = train(TrainConfig(algo="nac-robust", trials=2, steps=300,
                                   learner=RobustNACConfig())).rewards  # fmt: skip
        np.testing.assert_array_equal(f["rewards_nac-robust"], direct)
    assert (tmp_path / "fig1_robust_kinematic.png").stat().st_size > 10_000


def test_readme_and_docs_headline_numbers():
    """The kinematic headline (10 x 20k, seed 0, defaults; and --lam 0.5) as README and
    docs/robust.md print it."""
    from rlsnac.rundir import velocity_stats

    root = Path(__file__).parents[1]
    readme, docs = (root / "README.md").read_text(), (root / "docs" / "robust.md").read_text()
    for lam, text in [(None, "1.691 ± 0.011"), (0.5, "1.633 ± 0.013")]:
        learner = RobustNACConfig() if lam is None else RobustNACConfig(lam=lam)
        st = velocity_stats(train(TrainConfig(algo="nac-robust", learner=learner)).rewards, 1000)
        assert f"{st['mean']:.3f} ± {st['std']:.3f}" == text
        assert text in docs and text.split(" ±")[0] in readme

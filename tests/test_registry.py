"""A new learner is one module plus one registry line: a toy learner, added through
`rlsnac.learners.registry.LEARNERS` alone, trains on both simulators, through the compiled
kinematic loop and step by step, and gets its CLI flags from its config dataclass."""

import json
from dataclasses import dataclass

import numpy as np
import pytest
from numba import cfunc

from rlsnac.cli.train import train_main
from rlsnac.learners import logistic_policy, registry
from rlsnac.learners.base import HEALTHY_SIGNATURE, STEP_SIGNATURE, RowLearner, row_within
from rlsnac.sims.registry import SIMULATORS
from rlsnac.training import kinematic_loop
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train


@dataclass(frozen=True)
class ToyConfig:
    """Plain REINFORCE without a baseline: theta <- theta + rate r_t grad log pi."""

    rate: float = 0.01
    """Step size of the toy learner."""


@cfunc(STEP_SIGNATURE)
def toy_step(state, cfg, s_t, a_t, prob_t, r_t, s_tp1, first):
    g = np.empty(6)
    logistic_policy.grad_row(s_t, a_t, prob_t, g)
    for q in range(6):
        state[q] += cfg[0] * r_t * g[q]
    state[6] += 1.0  # steps seen, so the test can tell the learner really ran


@cfunc(HEALTHY_SIGNATURE)
def toy_healthy(state, cfg, limit):
    return row_within(state[:6], limit)


class Toy(RowLearner):
    config_type = ToyConfig
    layout = {"theta": (2, 3), "seen": ()}
    step_kernel = toy_step
    healthy_kernel = toy_healthy

    @property
    def kernel_config(self):
        return (self.config.rate,)

    def initial_row(self):
        return np.zeros(7)


@pytest.fixture
def toy(monkeypatch):
    """The toy learner, registered in this process only: its runs stay in this process
    (workers=1, or the kinematic sim's one unit). A learner module registered in the
    registry's source reaches worker processes and Ray too (tests/test_recipes.py)."""
    monkeypatch.setitem(
        registry.LEARNERS, "toy", registry.LearnerEntry(ToyConfig, Toy, "Toy", "a test learner")
    )
    return "toy"


@pytest.mark.parametrize("sim", list(SIMULATORS))
def test_toy_learner_trains_on_every_simulator(toy, sim):
    cfg = TrainConfig(sim=sim, algo=toy, trials=2, steps=130, learner=ToyConfig(rate=0.05))
    res = train(cfg, workers=1)
    assert np.isfinite(res.rewards).all()
    assert np.abs(res.theta).max() > 0  # it learned something
    seen = [state["seen"] for state in res.learner_state.values()]
    assert np.concatenate(seen).tolist() == [130.0, 130.0]
    other = train(cfg.__class__(**{**cfg.__dict__, "learner": ToyConfig(rate=0.0)}), workers=1)
    assert not np.array_equal(other.theta, res.theta)  # the config reaches the kernel


def test_toy_learner_runs_compiled_and_step_by_step_alike(toy):
    cfg = TrainConfig(sim="kinematic", algo=toy, trials=3, steps=200, learner=ToyConfig())
    assert kinematic_loop.supports(Toy(ToyConfig(), 1))
    fast = train(cfg, compiled=True)
    slow = train(cfg, compiled=False)
    np.testing.assert_array_equal(fast.rewards, slow.rewards)
    np.testing.assert_array_equal(fast.theta, slow.theta)


def test_toy_learner_gets_cli_flags_from_its_config(toy, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--algo", toy, "--rate", "0.2", "--trials", "1", "--steps", "50", "--out", str(out),
            "--quiet"]  # fmt: skip
    assert train_main(argv) == 0
    saved = json.loads((out / "config.json").read_text())["config"]
    assert saved["algo"] == "toy" and saved["learner"] == {"rate": 0.2}
    assert train_main(["--algo", "nac", "--rate", "0.2", "--out", str(tmp_path / "x")]) == 2
    assert "--rate applies to --algo toy, not nac" in capsys.readouterr().err


# --- contracts every registered learner meets (parameters come from the registry) ---------

ROW_LEARNERS = [
    name
    for name, entry in registry.LEARNERS.items()
    if isinstance(entry.learner, type) and issubclass(entry.learner, RowLearner)
]


@pytest.mark.parametrize("algo", ROW_LEARNERS)
def test_every_row_learner_runs_compiled_and_step_by_step_alike(algo):
    cfg = TrainConfig(
        sim="kinematic", algo=algo, trials=3, steps=300, learner=registry.learner_config(algo)
    )
    fast, slow = train(cfg, compiled=True), train(cfg, compiled=False)
    np.testing.assert_array_equal(fast.rewards, slow.rewards)
    np.testing.assert_array_equal(fast.theta, slow.theta)
    for key, state in fast.learner_state.items():
        for name, value in state.items():
            np.testing.assert_array_equal(value, slow.learner_state[key][name], err_msg=name)


@pytest.mark.parametrize("algo", ROW_LEARNERS)
def test_every_row_learner_state_round_trips(algo):
    entry = registry.LEARNERS[algo]
    a = entry.learner(entry.config(), 2)
    rng = np.random.default_rng(0)
    s = np.concatenate([rng.uniform(-1, 1, (2, 2)), np.ones((2, 1))], axis=1)
    for _ in range(5):
        act = a.act(s, rng.random((2, 2)))
        a.update(s, act, rng.normal(size=2), s)
    b = entry.learner(entry.config(), 2)
    b.set_state(a.get_state())
    np.testing.assert_array_equal(b.state, a.state)
    assert b.t == a.t == 5
    assert a.healthy(1e100).all()
    a.state[0, :] = np.nan  # a broken trial is seen, and only that one
    assert a.healthy(1e100).tolist() == [False, True]

"""The compiled kinematic loop (rlsnac.fused) against the step-by-step trainer.

The step-by-step loop is the readable one: learner.act, sim.step, learner.update,
learner.healthy, one step at a time (it is what MuJoCo units run). The compiled
loop must give the same numbers bit for bit, including where a guard stops a
trial and across chunk and checkpoint boundaries.
"""

import numpy as np
import pytest

from rlsnac import spec
from rlsnac.config import NACConfig, SGAConfig, TrainConfig
from rlsnac.kinematic import GEOMETRY, KinematicCrawler
from rlsnac.rng import BLOCK, BlockUniform, trial_seeds
from rlsnac.train import train

CASES = {
    "nac": TrainConfig(algo="nac", trials=4, steps=1500, seed=3, learner=NACConfig(lam=0.9)),
    "sga": TrainConfig(algo="sga", trials=4, steps=1500, seed=3, learner=SGAConfig()),
    "nac-no-noise": TrainConfig(algo="nac", trials=3, steps=700, seed=1, noise=False),
    # Wind-up (beta 0.8): some trials' P overflows and the guard stops them.
    "nac-windup": TrainConfig(
        algo="nac", trials=6, steps=3000, seed=0, learner=NACConfig(alpha=0.01, beta=0.8)
    ),
    # A tight bound on |theta| stops SGA trials at different steps.
    "sga-bound": TrainConfig(
        algo="sga", trials=5, steps=1200, seed=2, learner=SGAConfig(), max_abs_state=3.0
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_loop_equals_step_by_step(name):
    cfg = CASES[name]
    fast = train(cfg, compiled=True)
    slow = train(cfg, compiled=False)
    np.testing.assert_array_equal(fast.rewards, slow.rewards)
    np.testing.assert_array_equal(fast.theta, slow.theta)
    assert fast.events == slow.events
    for key, value in slow.learner_state["0"].items():
        np.testing.assert_array_equal(fast.learner_state["0"][key], value, err_msg=key)
    if name in ("nac-windup", "sga-bound"):
        # The case really exercises the guard, with trials stopping at different steps.
        steps = {e["step"] for e in fast.events}
        assert 0 < len(fast.events) < cfg.trials and len(steps) == len(fast.events)
    else:
        assert np.isfinite(fast.rewards).all() and not fast.events


def test_compiled_loop_does_not_depend_on_checkpoint_chunks(tmp_path):
    """Checkpoints every 37 steps cut the compiled loop into odd chunks: same rewards."""
    cfg = CASES["nac"]
    plain = train(cfg)
    chunked = train(cfg, run_dir=tmp_path, checkpoint_every=37)
    np.testing.assert_array_equal(plain.rewards, chunked.rewards)


def test_block_take_equals_single_draws():
    seeds = [s for s, _ in trial_seeds(7, 3)]
    one, many = BlockUniform(seeds, (2,)), BlockUniform(seeds, (2,))
    sizes = [5, BLOCK - 3, 1, 2 * BLOCK + 11, 0, 64]  # across and exactly at refills
    for m in sizes:
        chunk = many.take(m)
        assert chunk.shape == (3, m, 2)
        singles = [one.next() for _ in range(m)]
        expected = np.stack(singles, axis=1) if m else np.empty((3, 0, 2))
        np.testing.assert_array_equal(chunk, expected)


def test_kernel_geometry_is_the_spec():
    """The kernels take their constants as an argument (numba's cache would freeze
    globals); they must be the robot of rlsnac.spec."""
    assert (GEOMETRY.z0, GEOMETRY.l1, GEOMETRY.l2) == (
        spec.SHOULDER_CM[1],
        spec.UPPER_ARM_CM,
        spec.FOREARM_CM,
    )
    assert (GEOMETRY.lo1, GEOMETRY.lo2) == tuple(spec.JOINT_LOWER_DEG)
    assert (GEOMETRY.hi1, GEOMETRY.hi2) == tuple(spec.JOINT_UPPER_DEG)
    assert (GEOMETRY.step_deg, GEOMETRY.noise_deg) == (spec.STEP_DEG, spec.NOISE_DEG)
    sim = KinematicCrawler([np.random.SeedSequence(0)], substeps=64)
    assert sim.geometry.substeps == 64 and sim.geometry._replace(substeps=32) == GEOMETRY


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
@pytest.mark.parametrize("algo", ["nac", "sga"])
def test_warm_up_compiles_what_a_run_calls(sim, algo):
    """After `warm_up`, a run compiles nothing more: the argument types (layouts
    included) are the run's, so compile time stays out of the run's timing."""
    from rlsnac import fused

    cfg = TrainConfig(sim=sim, algo=algo, trials=3, steps=70, learner=CASES[algo].learner)
    from rlsnac.train import make_learner

    jit = fused.warm_up(lambda n: make_learner(cfg, n), kinematic=sim == "kinematic")
    assert jit["seconds"] >= 0 and jit["compiled"] >= 0

    def misses():
        return sum(len(d.stats.cache_misses) for d in fused._dispatchers())

    assert len(fused._dispatchers()) >= 15  # the count covers the package's kernels
    before = misses()
    res = train(cfg, workers=1)
    assert misses() == before
    assert res.jit is not None and res.jit["compiled"] == 0
    assert np.isfinite(res.rewards).all()

"""The compiled kinematic loop (rlsnac.training.kinematic_loop) against the step-by-step trainer.

The step-by-step loop is the readable one: learner.act, sim.step, learner.update,
learner.healthy, one step at a time (it is what MuJoCo units run). The compiled
loop must give the same numbers bit for bit, including where a guard stops a
trial and across chunk and checkpoint boundaries.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _helpers import ROOT, env_with, script

from rlsnac.core import robot
from rlsnac.core.seeding import BLOCK, BlockUniform, trial_seeds
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.nac_robust import RobustNACConfig
from rlsnac.learners.sga import SGAConfig
from rlsnac.sims.kinematic import GEOMETRY, KinematicCrawler
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train

CASES = {
    "nac": TrainConfig(algo="nac", trials=4, steps=1500, seed=3, learner=NACConfig(lam=0.9)),
    "sga": TrainConfig(algo="sga", trials=4, steps=1500, seed=3, learner=SGAConfig()),
    "nac-no-noise": TrainConfig(algo="nac", trials=3, steps=700, seed=1, noise=False),
    # Wind-up (beta 0.8): some trials' P overflows and the guard stops them.
    "nac-windup": TrainConfig(
        algo="nac", trials=6, steps=3000, seed=0, learner=NACConfig(alpha=0.01, beta=0.8)
    ),
    "nac-robust": TrainConfig(
        algo="nac-robust", trials=4, steps=1500, seed=3, learner=RobustNACConfig()
    ),
    "nac-robust-rbf4-capped": TrainConfig(
        algo="nac-robust",
        trials=3,
        steps=1000,
        seed=4,
        learner=RobustNACConfig(lam=0.5, rbf=4, rbf_width=0.7, reg=0.1, max_step=0.002),
    ),
    # The paper's forgetting (reg 0) with beta 0.8 winds up: the guard stops some trials.
    "nac-robust-windup": TrainConfig(
        algo="nac-robust",
        trials=6,
        steps=3000,
        seed=0,
        learner=RobustNACConfig(
            alpha=0.01, beta=0.8, reg=0.0, rbf=0, policy_rbf=0, solve_every=1, max_step=0.0
        ),
    ),
    # The logistic policy over RBF features (theta 2 x 12), the critic solved every 3 steps
    # and a decaying actor step.
    "nac-robust-policy-rbf": TrainConfig(
        algo="nac-robust",
        trials=3,
        steps=1500,
        seed=6,
        learner=RobustNACConfig(
            lam=0.5, policy_rbf=3, policy_rbf_width=0.8, solve_every=3, alpha_tau=500.0
        ),
    ),
    # The same with the paper's forgetting and beta 0.8: the guard stops some trials.
    "nac-robust-policy-rbf-windup": TrainConfig(
        algo="nac-robust",
        trials=6,
        steps=3000,
        seed=0,
        learner=RobustNACConfig(
            alpha=0.01, beta=0.8, reg=0.0, rbf=0, policy_rbf=2, solve_every=1, max_step=0.0
        ),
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
    if name in ("nac-windup", "nac-robust-windup", "nac-robust-policy-rbf-windup", "sga-bound"):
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
    globals); they must be the robot of rlsnac.core.robot."""
    assert (GEOMETRY.z0, GEOMETRY.l1, GEOMETRY.l2) == (
        robot.SHOULDER_CM[1],
        robot.UPPER_ARM_CM,
        robot.FOREARM_CM,
    )
    assert (GEOMETRY.lo1, GEOMETRY.lo2) == tuple(robot.JOINT_LOWER_DEG)
    assert (GEOMETRY.hi1, GEOMETRY.hi2) == tuple(robot.JOINT_UPPER_DEG)
    assert (GEOMETRY.step_deg, GEOMETRY.noise_deg) == (robot.STEP_DEG, robot.NOISE_DEG)
    sim = KinematicCrawler([np.random.SeedSequence(0)], substeps=64)
    assert sim.geometry.substeps == 64 and sim.geometry._replace(substeps=32) == GEOMETRY


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
@pytest.mark.parametrize("algo", ["nac", "nac-robust", "sga"])
def test_warm_up_compiles_what_a_run_calls(sim, algo):
    """After `warm_up`, a run compiles nothing more: the argument types (layouts
    included) are the run's, so compile time stays out of the run's timing."""
    from rlsnac.training import kinematic_loop

    cfg = TrainConfig(sim=sim, algo=algo, trials=3, steps=70, learner=CASES[algo].learner)
    from rlsnac.training.trainer import make_learner

    jit = kinematic_loop.warm_up(lambda n: make_learner(cfg, n), kinematic=sim == "kinematic")
    assert set(jit) == {"seconds", "compiled"}  # what it does: test_warm_up_from_a_cold_cache

    def misses():
        return sum(len(d.stats.cache_misses) for d in kinematic_loop._dispatchers())

    assert len(kinematic_loop._dispatchers()) >= 15  # the count covers the package's kernels
    before = misses()
    res = train(cfg, workers=1)
    assert misses() == before
    assert res.jit is not None and res.jit["compiled"] == 0
    assert np.isfinite(res.rewards).all()


# --- warm-up from a cold numba cache, in fresh processes ---------------------------------
# In this process the kernels are long compiled or loaded, so warm_up has nothing left to
# do here; only a process with an empty NUMBA_CACHE_DIR shows what it compiles.


_PROBE = """
import json, sys
from rlsnac.training import kinematic_loop
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.sga import SGAConfig
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import make_learner, train


def misses():
    return sum(len(d.stats.cache_misses) for d in kinematic_loop._dispatchers())


def signatures():
    return {f"{d.py_func.__module__}.{d.__name__}": sorted(map(str, d.signatures))
            for d in kinematic_loop._dispatchers()}


out = {}
for case in sys.argv[1:]:
    sim, algo = case.split("-")
    learner = NACConfig(lam=0.9) if algo == "nac" else SGAConfig()
    cfg = TrainConfig(sim=sim, algo=algo, trials=3, steps=70, learner=learner)
    jit = kinematic_loop.warm_up(lambda n: make_learner(cfg, n), kinematic=sim == "kinematic")
    warm, before = signatures(), misses()
    res = train(cfg, workers=1)
    out[case] = {"jit": jit, "warm": warm, "run": signatures(),
                 "run_compiled": misses() - before, "run_jit": res.jit}
print(json.dumps(out))
"""

#: (sim-algo, a kernel its run calls), run in this order in one process.
COLD_CASES = {
    "kinematic-sga": "rlsnac.training.kinematic_loop._chunk",
    "mujoco-sga": "rlsnac.learners.base._batch_step",
}


def _probe(cache: Path) -> dict:
    """One fresh process with NUMBA_CACHE_DIR=`cache`: warm_up then train, for each case."""
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, *COLD_CASES],
        capture_output=True, text=True, timeout=300, env=env_with(NUMBA_CACHE_DIR=str(cache)),
        cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _train_cli(cache: Path, out: Path) -> tuple[str, dict]:
    """train.py --sim mujoco --algo sga in a fresh process with NUMBA_CACHE_DIR=`cache`."""
    proc = subprocess.run(
        [*script("train"), "--sim", "mujoco", "--algo", "sga", "--trials", "2",
         "--steps", "50", "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=300, env=env_with(NUMBA_CACHE_DIR=str(cache)),
        cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stderr, json.loads((out / "summary.json").read_text())


def test_warm_up_from_a_cold_cache(tmp_path):
    """From an empty numba cache: train.py compiles its own learner's kernels only, notes
    the compile and summary.json counts it;
    warm_up compiles each later run's missing kernels for the run's argument types, so the
    run after it compiles nothing and adds no signature; a second process loads them all
    and train.py notes nothing. (One cache for all, so each kernel compiles once: the
    MuJoCo run compiles the step-by-step kernels, the kinematic run then the compiled
    loop's.)"""
    cache = tmp_path / "cache"
    err, summary = _train_cli(cache, tmp_path / "cold")
    # The SGA run compiled SGA's row kernels (when first used), no other learner's.
    cached = {f.name.split(".")[0] for f in cache.rglob("*.nbi")}
    assert "sga" in cached and not cached & {"nac", "nac_robust", "mbie", "qlearn"}, cached
    n = summary["kernels_compiled"]
    assert n > 0
    assert f"note: numba compiled {n} kernels for this machine in" in err
    assert summary["kernel_warmup_s"] > 0
    cold_runs = _probe(cache)
    warm_runs = _probe(cache)
    assert cold_runs["kinematic-sga"]["jit"]["compiled"] > 0  # the compiled loop's kernels
    for case, kernel in COLD_CASES.items():
        cold, warm = cold_runs[case], warm_runs[case]
        assert cold["warm"][kernel], f"{kernel} has no compiled signature after warm_up"
        assert cold["run_compiled"] == 0, case
        assert cold["run"] == cold["warm"]  # every kernel the run called had its types already
        assert cold["run_jit"]["compiled"] == 0  # train()'s own warm-up found them compiled
        assert warm["jit"]["compiled"] == 0 and warm["run_compiled"] == 0, case
        # The kernels the run calls directly were loaded from the cache, with the same types
        # (the kernels they call are linked into their cached code and stay unloaded).
        loaded = {k: v for k, v in warm["warm"].items() if v}
        assert loaded and all(cold["warm"][k] == v for k, v in loaded.items()), case
    err, summary = _train_cli(cache, tmp_path / "warm")
    assert summary["kernels_compiled"] == 0
    assert "note:" not in err

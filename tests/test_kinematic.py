"""Kinematic crawler: geometry, motor, the pinned-tip rule, oracles, determinism."""

import numpy as np
import pytest

from rlsnac.core import robot
from rlsnac.core.seeding import BlockUniform, trial_seeds
from rlsnac.sims.kinematic import KinematicCrawler, KinematicEnv, body_displacement, tip_position


def test_tip_formula_at_known_angles():
    # Straight arm along +x: shoulder (32, 18) + 34 + 20.
    np.testing.assert_allclose(tip_position([0.0, 0.0]), [86.0, 18.0], atol=1e-12)
    # Upper arm 30 deg up, forearm pointing straight down (30 - 120 = -90 deg).
    expected = [32 + 34 * np.cos(np.pi / 6), 18 + 34 * 0.5 - 20]
    np.testing.assert_allclose(tip_position([30.0, -120.0]), expected, atol=1e-12)
    # Batched shapes.
    assert tip_position(np.zeros((5, 2))).shape == (5, 2)


def _reference_displacement(start, end, n=200_000):
    """Tiny obvious oracle: sample the move finely, sum -dx where both ends touch."""
    u = np.linspace(0, 1, n + 1)[:, None]
    path = np.asarray(start) + u * (np.asarray(end) - np.asarray(start))
    tip = tip_position(path)
    touching = tip[:, 1] <= 0
    dx = np.diff(tip[:, 0])
    return -dx[touching[:-1] & touching[1:]].sum()


MOVES = [
    ([-4.0, -40.0], [-4.0, -56.0]),  # elbow down into contact, tip drawn back
    ([-4.0, -60.0], [-4.0, -120.0]),  # whole stroke in contact (clipped end)
    ([-4.0, -110.0], [8.0, -98.0]),  # shoulder lifts the tip off mid-move
    ([5.0, -70.0], [-4.0, -82.0]),  # lowering into contact
    ([15.5, -55.0], [27.5, -43.0]),  # never touches
]


@pytest.mark.parametrize("start,end", MOVES)
def test_displacement_matches_fine_sampling_oracle(start, end):
    fast = body_displacement(np.array([start]), np.array([end]))[0]
    assert fast == pytest.approx(_reference_displacement(start, end), abs=2e-3)


def test_displacement_does_not_change_with_finer_sampling():
    rng = np.random.default_rng(1)
    lo, hi = robot.JOINT_LOWER_DEG, robot.JOINT_UPPER_DEG
    start = rng.uniform(lo, hi, size=(500, 2))
    start[:, 0] = rng.uniform(-4, 6, size=500)  # near the ground, where contact happens
    end = np.clip(start + rng.choice([-1, 1], size=(500, 2)) * rng.uniform(8, 16, (500, 2)), lo, hi)
    coarse = body_displacement(start, end, substeps=32)
    fine = body_displacement(start, end, substeps=4096)
    assert np.count_nonzero(coarse) > 50  # the sample really exercises contact
    np.testing.assert_allclose(coarse, fine, atol=1e-9)


def test_pinned_tip_while_in_contact():
    # Shoulder at its lower limit, elbow sweeping down through contact: the
    # tip's world x must not move while it touches; the body's must.
    sim = KinematicCrawler(trial_seeds(0, 1)[0][:1], noise=False)
    sim.angles_deg = np.array([[-4.0, -60.0]])
    world_tip = []
    for _ in range(4):
        start = sim.angles_deg.copy()
        assert tip_position(start[0])[1] < 0  # in contact before and after each step
        x0 = sim.body_x_cm[0]
        r = sim.step(np.array([[-1.0, -1.0]]))
        assert tip_position(sim.angles_deg[0])[1] < 0 or sim.angles_deg[0, 1] == -120
        assert sim.body_x_cm[0] - x0 == pytest.approx(r[0])
        world_tip.append(sim.body_x_cm[0] + tip_position(sim.angles_deg[0])[0])
    assert r[0] != 0 or sim.angles_deg[0, 1] == -120
    assert sim.body_x_cm[0] > 10.0  # the body slid forward by a clear amount
    np.testing.assert_allclose(world_tip, world_tip[0], atol=1e-9)


def test_body_never_moves_without_contact():
    sim = KinematicCrawler(trial_seeds(0, 1)[0][:1])
    sim.angles_deg = np.array([[30.0, 0.0]])  # tip far above the ground
    r = sim.step(np.array([[-1.0, 1.0]]))
    assert r[0] == 0.0


@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_clipping_at_both_ends_of_both_ranges(joint, direction):
    sim = KinematicCrawler([np.random.SeedSequence(3)])
    a = np.ones((1, 2))
    a[0, joint] = direction
    for _ in range(20):  # far more than the range / 8 deg needs
        sim.step(a)
    limit = robot.JOINT_UPPER_DEG if direction > 0 else robot.JOINT_LOWER_DEG
    assert sim.angles_deg[0, joint] == limit[joint]
    assert sim.observe()[0, joint] == direction


def test_step_is_12_deg_plus_noise_in_commanded_direction():
    sim = KinematicCrawler([np.random.SeedSequence(5)])
    moves = []
    for k in range(200):
        sim.angles_deg = np.array([[15.5, -55.0]])  # mid-range: no clipping
        a = np.array([[1.0, -1.0]]) if k % 2 else np.array([[-1.0, 1.0]])
        before = sim.angles_deg.copy()
        sim.step(a)
        moves.append((sim.angles_deg - before)[0] * a[0])
    moves = np.array(moves)
    assert moves.min() >= 8.0 and moves.max() <= 16.0
    assert moves.std() > 1.0  # noise really is drawn


def test_noise_free_step_is_exactly_12_deg():
    sim = KinematicCrawler([np.random.SeedSequence(5)], noise=False)
    sim.step(np.array([[1.0, -1.0]]))
    np.testing.assert_array_equal(sim.angles_deg[0], robot.JOINT_HOME_DEG + [12.0, -12.0])


def test_block_draws_equal_single_draws():
    ss = np.random.SeedSequence(11)
    stream = BlockUniform([ss], (2,))
    blocked = np.array([stream.next()[0] for _ in range(2500)])
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(11)))
    single = np.array([gen.random(2) for _ in range(2500)])
    np.testing.assert_array_equal(blocked, single)


def _rollout(env, actions):
    env.reset()
    out = [env.step(a) for a in actions]
    return np.array([ts.reward for ts in out]), np.array(
        [ts.observation["joint_angles"] for ts in out]
    )


def test_vectorized_equals_single_trial():
    seeds = [env for env, _ in trial_seeds(7, 4)]
    rng = np.random.default_rng(0)
    actions = rng.choice([-1.0, 1.0], size=(300, 4, 2))
    batch = KinematicCrawler(seeds)
    r_batch = np.array([batch.step(a) for a in actions])  # (T, N)
    for k in range(4):
        r_single, _ = _rollout(KinematicEnv(seeds[k]), actions[:, k])
        np.testing.assert_array_equal(r_batch[:, k], r_single)
    assert np.abs(r_batch).sum() > 0


def test_env_rejects_bad_actions():
    env = KinematicEnv(0)
    env.reset()
    for bad in ([1, 1, 1], [1.5, 1], [np.nan, 1], [True, False], ["a", "b"], [[1, 1]]):
        with pytest.raises(ValueError, match="action"):
            env.step(np.array(bad))
    env.step(np.array([1, -1]))  # ints are fine
    env.step([1.0, -1.0])  # and lists of floats

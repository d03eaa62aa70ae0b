"""MuJoCo crawler: compiled model, actuation, contacts, failures (models/crawler.xml).

Thresholds come from the project brief (joint limits +-1 deg, tracking 2 deg, tip slip 3 % of
the body's travel, gait >= 1 cm per control step), not from recorded runs.
"""

from __future__ import annotations

import os
import pickle
import re
from collections.abc import Iterator
from pathlib import Path

import dm_env
import mujoco
import numpy as np
import pytest
from _helpers import ROOT, rollout

from rlsnac.core import robot
from rlsnac.sims import mujoco_crawler

DEG = np.pi / 180.0
LO, HI = robot.JOINT_LOWER_DEG, robot.JOINT_UPPER_DEG


def _random_actions(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).choice([-1.0, 1.0], size=(n, 2))


def _gait_actions(n: int) -> np.ndarray:
    gait = np.array(mujoco_crawler.CRAWL_GAIT, dtype=np.float64)
    return gait[np.arange(n) % len(gait)]


def _substeps(
    env: mujoco_crawler.CrawlerEnv, action: np.ndarray
) -> Iterator[mujoco_crawler.Physics]:
    """One control step, yielding the physics after every substep.

    Runs the env's own ramp (`before_step` + `phase_ctrls` / `phase_steps`) one substep at a
    time through `Physics.step_segments`, the same C calls `env.step` makes in bulk.
    """
    task, physics = env.task, env.physics
    task.before_step(action, physics)
    for ctrl, n in zip(task.phase_ctrls, task.phase_steps, strict=True):
        for _ in range(n):
            physics.step_segments(ctrl[None], (1,))
            yield physics


def _variant(tmp_path: Path, name: str, *subs: tuple[str, str]) -> str:
    """models/crawler.xml with regex substitutions, written to tmp_path; returns the path."""
    xml = mujoco_crawler.MODEL_PATH.read_text()
    for pattern, repl in subs:
        xml, n = re.subn(pattern, repl, xml)
        assert n > 0, f"pattern {pattern!r} not in the model"
    path = tmp_path / name
    path.write_text(xml)
    return str(path)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(mujoco_crawler.MODEL_PATH))


# --- the compiled model ---------------------------------------------------------------------


def test_joint_ranges_match_spec(model):
    for i, name in enumerate(robot.JOINT_NAMES):
        jnt = model.joint(name)
        assert jnt.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert jnt.limited[0]
        np.testing.assert_allclose(jnt.range, [LO[i] * DEG, HI[i] * DEG], rtol=0, atol=1e-6)
        # The servo's target (activation) is clipped to exactly the joint range.
        act = model.actuator(name)
        assert act.trnid[0] == jnt.id
        assert model.actuator_actlimited[act.id]
        np.testing.assert_allclose(act.actrange, jnt.range, rtol=0, atol=1e-12)


def test_names_exist(model):
    names = {
        mujoco.mjtObj.mjOBJ_JOINT: ["shoulder", "elbow", "root_x", "root_z", "root_pitch"],
        mujoco.mjtObj.mjOBJ_ACTUATOR: ["shoulder", "elbow"],
        mujoco.mjtObj.mjOBJ_GEOM: ["floor", "tip"],
        mujoco.mjtObj.mjOBJ_BODY: ["torso"],
        mujoco.mjtObj.mjOBJ_CAMERA: ["fixed", "tracking"],
        mujoco.mjtObj.mjOBJ_KEY: ["home"],
    }
    for kind, required in names.items():
        for name in required:
            assert mujoco.mj_name2id(model, kind, name) >= 0, f"{kind.name} {name!r} missing"
    geoms = [model.geom(i).name for i in range(model.ngeom)]
    assert all(geoms), "every geom is named"
    assert any(g.startswith("body") and model.geom_contype[model.geom(g).id] for g in geoms)
    assert model.vis.global_.offwidth >= 640 and model.vis.global_.offheight >= 480


def test_only_tip_floor_and_body_floor_collide(model):
    def collide(a: int, b: int) -> bool:
        return bool(
            (model.geom_contype[a] & model.geom_conaffinity[b])
            or (model.geom_contype[b] & model.geom_conaffinity[a])
        )

    floor = model.geom("floor").id
    for a in range(model.ngeom):
        for b in range(a + 1, model.ngeom):
            if collide(a, b):
                pair = {model.geom(a).name, model.geom(b).name}
                assert floor in (a, b), f"{pair} collide"
                other = (pair - {"floor"}).pop()
                assert other == "tip" or other.startswith("body"), f"{pair} collide"
    # Tip grips, body slides: MuJoCo combines friction by max at equal priority.
    tip, body = model.geom("tip").id, model.geom("body_rear_edge").id
    assert max(model.geom_friction[tip, 0], model.geom_friction[floor, 0]) >= 1.0
    assert max(model.geom_friction[body, 0], model.geom_friction[floor, 0]) <= 0.1


def test_hinges_turn_up_for_positive_angles(model):
    data = mujoco.MjData(model)
    tip = model.geom("tip").id
    mujoco.mj_forward(model, data)
    z0 = data.geom_xpos[tip, 2]
    for name in robot.JOINT_NAMES:
        data.qpos[:] = 0.0
        data.qpos[model.joint(name).qposadr[0]] = 5 * DEG
        mujoco.mj_forward(model, data)
        assert data.geom_xpos[tip, 2] > z0, f"+5 deg on {name} should raise the tip"


def test_tip_matches_spec_kinematics(model):
    """The tip sphere's centre is the spec's tip point (body frame, cm)."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(LO, HI)
        data.qpos[:] = 0.0
        for name, angle in zip(robot.JOINT_NAMES, q, strict=True):
            data.qpos[model.joint(name).qposadr[0]] = angle * DEG
        mujoco.mj_forward(model, data)
        j1, j12 = q[0] * DEG, (q[0] + q[1]) * DEG
        x = robot.SHOULDER_CM[0] + robot.UPPER_ARM_CM * np.cos(j1) + robot.FOREARM_CM * np.cos(j12)
        z = robot.SHOULDER_CM[1] + robot.UPPER_ARM_CM * np.sin(j1) + robot.FOREARM_CM * np.sin(j12)
        np.testing.assert_allclose(data.geom_xpos[model.geom("tip").id][[0, 2]] * 100, [x, z])


def test_home_keyframe_is_mid_range_and_settles_on_the_floor(model):
    key = model.key("home")
    for name, home in zip(robot.JOINT_NAMES, robot.JOINT_HOME_DEG, strict=True):
        assert key.qpos[model.joint(name).qposadr[0]] == pytest.approx(home * DEG, abs=1e-12)
        assert key.act[model.actuator(name).actadr[0]] == pytest.approx(home * DEG, abs=1e-12)
    env = mujoco_crawler.load(0)
    ts = env.reset()
    physics = env.physics
    np.testing.assert_allclose(ts.observation["joint_angles"], [0.0, 0.0], atol=1e-2)
    np.testing.assert_allclose(physics.joint_targets_deg(), robot.JOINT_HOME_DEG, atol=1e-12)
    assert abs(physics.named.data.qpos["root_z"].item()) < 1e-3  # resting, not falling
    assert abs(physics.body_pitch_deg()) < 0.5
    assert np.abs(physics.data.qvel).max() < 1e-3
    assert not physics.tip_in_contact()
    assert physics.data.time == 0.0


# --- actuation --------------------------------------------------------------------------------


def test_targets_advance_by_turn_and_clip_to_range():
    """The servo target moves by a (12 deg + eps), clipped; eps is the seed's U[-4, 4] stream."""
    n, seed = 400, 5
    env = mujoco_crawler.load(seed)
    env.reset()
    eps = np.random.RandomState(np.random.MT19937(np.random.SeedSequence(seed))).uniform(
        -robot.NOISE_DEG, robot.NOISE_DEG, size=(n, 2)
    )
    # One (n, 2) draw is the same stream as n single (2,) draws, as the task relies on.
    singles = np.random.RandomState(np.random.MT19937(np.random.SeedSequence(seed)))
    np.testing.assert_array_equal(
        eps, [singles.uniform(-robot.NOISE_DEG, robot.NOISE_DEG, 2) for _ in range(n)]
    )
    target = robot.JOINT_HOME_DEG.copy()
    clipped = 0
    for a, e in zip(_random_actions(n, 1), eps, strict=True):
        env.step(a)
        unclipped = target + a * (robot.STEP_DEG + e)
        target = np.clip(unclipped, LO, HI)
        clipped += int(np.any(unclipped != target))
        np.testing.assert_allclose(env.physics.joint_targets_deg(), target, rtol=0, atol=1e-9)
    assert clipped > 20  # the limits were exercised


def test_substep_driver_follows_env_step_exactly():
    """The per-substep tests below measure the very trajectory `env.step` produces."""
    bulk, fine = mujoco_crawler.load(3), mujoco_crawler.load(3)
    bulk.reset()
    fine.reset()
    for a in _random_actions(40, 0):
        bulk.step(a)
        for _ in _substeps(fine, a):
            pass
        np.testing.assert_array_equal(bulk.physics.data.qpos, fine.physics.data.qpos)
        np.testing.assert_array_equal(bulk.physics.data.act, fine.physics.data.act)


def test_joint_limits_hold_at_every_substep():
    worst = np.zeros(2)
    env = mujoco_crawler.load(11)
    env.reset()
    for a in _random_actions(1000, 2):
        for physics in _substeps(env, a):
            q = physics.joint_angles_deg()
            worst = np.maximum(worst, np.maximum(LO - q, q - HI))
    print(f"max joint overshoot past a limit [shoulder, elbow]: {worst} deg")
    assert np.all(worst <= 1.0)


def test_joint_reaches_target_by_end_of_step():
    errors = []
    for actions, seed in ((_random_actions(600, 3), 0), (_gait_actions(110), 1)):
        env = mujoco_crawler.load(seed)
        env.reset()
        for a in actions:
            env.step(a)
            physics = env.physics
            errors.append(np.abs(physics.joint_angles_deg() - physics.joint_targets_deg()))
    worst = np.max(errors, axis=0)
    print(f"max |angle - target| at the end of a control step: {worst} deg")
    assert np.all(worst <= 2.0)


# --- crawling ---------------------------------------------------------------------------------


@pytest.mark.parametrize("noise", [False, True])
def test_gait_crawls_and_tip_does_not_slip(noise):
    n = 10 * len(mujoco_crawler.CRAWL_GAIT)
    env = mujoco_crawler.load(7, noise=noise)
    env.reset()
    physics = env.physics
    dt = physics.model.opt.timestep
    x0 = physics.body_x()
    slip = 0.0
    contact_substeps = 0
    for a in _gait_actions(n):
        for physics in _substeps(env, a):
            if physics.tip_in_contact():
                slip += physics.tip_contact_point_velocity()[0] * dt
                contact_substeps += 1
    travel = physics.body_x() - x0
    print(f"noise={noise}: {100 * travel / n:.3f} cm/step, net tip slip {100 * slip:.3f} cm")
    assert contact_substeps > 0.2 * n * sum(env.task.phase_steps)  # the tip bears load
    assert travel / n >= 0.01  # >= 1 cm per control step
    assert abs(slip) <= 0.03 * travel


@pytest.mark.parametrize("noise", [False, True])
def test_gait_rewards_are_forward_cm(noise):
    n = 5 * len(mujoco_crawler.CRAWL_GAIT)
    env = mujoco_crawler.load(3, noise=noise)
    env.reset()
    x0 = env.physics.body_x()
    rewards = [env.step(a).reward for a in _gait_actions(n)]
    np.testing.assert_allclose(sum(rewards), 100 * (env.physics.body_x() - x0), atol=1e-9)
    assert np.mean(rewards) >= 1.0


def test_random_policy_does_not_crawl():
    env = mujoco_crawler.load(4)
    env.reset()
    rewards = [env.step(a).reward for a in _random_actions(1500, 4)]
    print(f"random policy: {np.mean(rewards):+.3f} cm/step")
    assert abs(np.mean(rewards)) < 0.3


def test_no_warnings_in_5000_random_steps():
    env = mujoco_crawler.load(12)
    env.reset()
    obs, rewards = [], []
    for a in _random_actions(5_000, 12):
        ts = env.step(a)
        obs.append(ts.observation["joint_angles"])
        rewards.append(ts.reward)
    obs = np.array(obs)
    assert obs.dtype == np.float64 and obs.shape == (5_000, 2)
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= 1.0)
    assert np.all(np.isfinite(rewards))
    assert not any(env.physics.warning_counts().values())
    assert env.physics.data.time == pytest.approx(5_000 * env.control_timestep())


def test_fast_observation_is_bit_identical_to_spec_normalization():
    env = mujoco_crawler.load(0)
    env.reset()
    physics = env.physics
    rng = np.random.default_rng(0)
    # Random angles, exact limits, and excursions past them (the last must be clipped).
    angles = np.concatenate(
        [rng.uniform(LO - 2.0, HI + 2.0, size=(500, 2)), [LO, HI, LO - 0.5, HI + 0.5]]
    )
    for q in angles:
        physics.named.data.qpos[list(robot.JOINT_NAMES)] = np.deg2rad(q)
        expected = np.clip(robot.normalize_angles(physics.joint_angles_deg()), -1.0, 1.0)
        np.testing.assert_array_equal(physics._observation_fast(), expected)
        np.testing.assert_array_equal(env.task.get_observation(physics)["joint_angles"], expected)


def test_accessors_agree_with_mujoco():
    env = mujoco_crawler.load(0)
    env.reset()
    physics = env.physics
    checked = 0
    for a in _gait_actions(11):
        env.step(a)
        np.testing.assert_array_equal(physics._arm_angles_deg_fast(), physics.joint_angles_deg())
        assert physics._body_x_fast() == physics.body_x()
        np.testing.assert_array_equal(
            physics._observation_fast(),
            np.clip(robot.normalize_angles(physics.joint_angles_deg()), -1.0, 1.0),
        )
        assert physics.body_x() == physics.named.data.xpos["torso", "x"]
        # Contact and contact-point slip velocity against MuJoCo's own constraint rows.
        d = physics.data.ptr
        tip = physics.model.name2id("tip", "geom")
        tip_contacts = [c for c in d.contact if tip in (c.geom1, c.geom2)]
        assert physics.tip_in_contact() == bool(tip_contacts)
        for c in tip_contacts:
            tangents = c.frame.reshape(3, 3)[1:]  # rows 2, 3 of the contact frame
            rel = d.efc_vel[c.efc_address + 1 : c.efc_address + 3]  # geom2 relative to geom1
            sign = 1.0 if c.geom2 == tip else -1.0
            v = physics.tip_contact_point_velocity()
            # MuJoCo's contact point sits mid-penetration, |dist| / 2 above the sphere's
            # lowest point: the rotation then adds at most |omega| |dist| / 2 of velocity.
            omega = physics.data.object_velocity("tip", "geom")[1]
            atol = np.linalg.norm(omega) * abs(c.dist) / 2 + 1e-12
            np.testing.assert_allclose(sign * tangents[:, :2] @ v, rel, rtol=0, atol=atol)
            checked += 1
    assert checked > 0  # the gait's drag steps were checked


# --- determinism, seeds, actions ----------------------------------------------------------


def test_same_seed_bit_identical_different_seed_differs():
    actions = _random_actions(60, 5)
    o1, r1 = rollout(mujoco_crawler.load(21), actions)
    o2, r2 = rollout(mujoco_crawler.load(np.random.SeedSequence(21)), actions)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, r3 = rollout(mujoco_crawler.load(22), actions)
    assert not np.array_equal(o1, o3) and not np.array_equal(r1, r3)


def test_reset_seed_reseeds_and_plain_reset_continues_the_stream():
    actions = _random_actions(40, 6)
    fresh = rollout(mujoco_crawler.load(9), actions)
    env = mujoco_crawler.load(0)
    first = rollout(env, actions)
    second = rollout(env, actions)  # plain reset: same start, new noise
    assert not np.array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[0][0], second[0][0])
    reseeded = rollout(env, actions, seed=9)
    np.testing.assert_array_equal(reseeded[0], fresh[0])
    np.testing.assert_array_equal(reseeded[1], fresh[1])
    again = rollout(env, actions, seed=np.random.SeedSequence(9))
    np.testing.assert_array_equal(again[0], fresh[0])


def _converter_reseed(env: mujoco_crawler.CrawlerEnv, how: str, seed: int) -> None:
    """What Gymnasium converters (shimmy-style dm_control wrappers) do on reset(seed)."""
    task = env.task
    if how == "assign-private":
        task._random = np.random.RandomState(seed)
    elif how == "assign-property":
        task.random = np.random.RandomState(seed)
    else:  # "seed-in-place"
        task.random.seed(seed)


@pytest.mark.parametrize("how", ["assign-private", "assign-property", "seed-in-place"])
def test_replacing_the_task_random_like_converters_is_deterministic(how):
    """dm_control's convention: a converter re-seeds `task._random`, then resets; the same
    seed and actions must give the same episode every time (no turns of the old stream)."""
    actions = _random_actions(30, 14)
    env = mujoco_crawler.load(0)
    rollout(env, actions)  # a block of the old stream is queued now
    runs = []
    for _ in range(3):
        _converter_reseed(env, how, 42)
        runs.append(rollout(env, actions))
        for a in actions[:7]:  # and leave the block part-used, as a converter would
            env.step(a)
    for obs, rewards in runs[1:]:
        np.testing.assert_array_equal(obs, runs[0][0])
        np.testing.assert_array_equal(rewards, runs[0][1])
    # The first step's turns are the first draws of the new stream (not the old block).
    env.task.random = np.random.RandomState(42)
    env.reset()
    env.step(np.array([1.0, 1.0]))
    eps = np.random.RandomState(42).uniform(-robot.NOISE_DEG, robot.NOISE_DEG, 2)
    turn = env.task.phase_ctrls[0] / env.task._rate_per_deg
    np.testing.assert_allclose(turn, robot.STEP_DEG + eps, rtol=1e-12)
    # A different seed differs; a fresh env with the same converter seed is the same.
    _converter_reseed(env, how, 43)
    assert not np.array_equal(rollout(env, actions)[1], runs[0][1])
    fresh = mujoco_crawler.load(123)
    _converter_reseed(fresh, how, 42)
    np.testing.assert_array_equal(rollout(fresh, actions)[1], runs[0][1])


def test_assigning_task_random_mid_episode_takes_effect_at_the_next_step():
    env = mujoco_crawler.load(0)
    env.reset()
    for a in _random_actions(5, 15):
        env.step(a)
    env.task.random = np.random.RandomState(7)
    draws = np.random.RandomState(7).uniform(-robot.NOISE_DEG, robot.NOISE_DEG, (3, 2))
    for e in draws:
        env.step(np.array([1.0, -1.0]))
        turn = env.task.phase_ctrls[0] / env.task._rate_per_deg * np.array([1.0, -1.0])
        np.testing.assert_allclose(turn, robot.STEP_DEG + e, rtol=1e-12)
    assert env.task.random is env.task._random
    with pytest.raises(ValueError, match="RandomState"):
        env.task.random = np.random.default_rng(0)


def test_reset_seed_is_assigning_the_seeds_random_state():
    actions = _random_actions(30, 16)
    env = mujoco_crawler.load(0)
    rollout(env, actions)
    env.task._random = np.random.RandomState(np.random.MT19937(np.random.SeedSequence(9)))
    by_assignment = rollout(env, actions)
    np.testing.assert_array_equal(by_assignment[1], rollout(env, actions, seed=9)[1])
    # A plain reset with the stream untouched still continues it (no flush).
    plain = mujoco_crawler.load(9)
    rollout(plain, actions)
    cont = rollout(plain, actions)
    env.reset(seed=9)
    for a in actions:
        env.step(a)
    np.testing.assert_array_equal(rollout(env, actions)[1], cont[1])


def test_get_state_set_state_continues_bit_for_bit():
    actions = _random_actions(600, 13)
    env = mujoco_crawler.load(5)
    env.reset()
    for a in actions[:300]:
        env.step(a)
    state = pickle.loads(pickle.dumps(env.get_state()))  # as a checkpoint would
    expected = [env.step(a) for a in actions[300:]]  # crosses a noise-block refill
    restored = mujoco_crawler.load(5)
    restored.set_state(state)
    got = [restored.step(a) for a in actions[300:]]
    assert [ts.reward for ts in got] == [ts.reward for ts in expected]
    np.testing.assert_array_equal(
        [ts.observation["joint_angles"] for ts in got],
        [ts.observation["joint_angles"] for ts in expected],
    )
    np.testing.assert_array_equal(restored.physics.data.qpos, env.physics.data.qpos)


def test_noise_free_does_not_depend_on_seed():
    actions = _random_actions(30, 7)
    o1, r1 = rollout(mujoco_crawler.load(1, noise=False), actions)
    o2, r2 = rollout(mujoco_crawler.load(2, noise=False), actions)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize(
    "bad",
    [
        np.array([1.0, 1.0, 1.0]),
        np.array([1.5, 1.0]),
        np.array([np.nan, 1.0]),
        np.array([1.0, -1.25]),
        np.array([True, False]),
        [[1.0, -1.0]],
        "ab",
    ],
    ids=["shape3", "above", "nan", "below", "bool", "nested", "str"],
)
def test_invalid_action_raises_value_error(bad):
    env = mujoco_crawler.load(0)
    env.reset()
    t0 = env.physics.data.time
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    assert env.physics.data.time == t0  # nothing was simulated


@pytest.mark.parametrize(
    "action",
    [
        np.array([1.0, -1.0]),
        np.array([-1.0, -1.0]),
        [1, -1],
        (1.0, 1.0),
        np.array([1, -1], dtype=np.int32),
        np.array([1.0, 1.0], dtype=np.float32),
        np.array([[1.0, -1.0], [1.0, 1.0]])[:, 0],  # a strided view
    ],
)
def test_action_shortcut_agrees_with_spec(action):
    np.testing.assert_array_equal(
        mujoco_crawler._validate_action(action), robot.validate_action(action)
    )


def test_specs_and_time_limit():
    env = mujoco_crawler.load(0, time_limit=10 * mujoco_crawler.CONTROL_TIMESTEP)
    assert env.action_spec().shape == (2,)
    assert env.observation_spec()["joint_angles"].shape == (2,)
    assert env.control_timestep() == pytest.approx(mujoco_crawler.CONTROL_TIMESTEP)
    env.reset()
    types = [env.step(np.array([1.0, 1.0])).step_type for _ in range(11)]
    assert types[:9] == [dm_env.StepType.MID] * 9
    assert types[9:] == [dm_env.StepType.LAST, dm_env.StepType.FIRST]
    endless = mujoco_crawler.load(0)
    endless.reset()
    assert all(endless.step(np.array([-1.0, 1.0])).mid() for _ in range(30))


# --- failures ---------------------------------------------------------------------------------


def test_huge_velocity_raises_physics_failure_and_env_resets():
    env = mujoco_crawler.load(0)
    env.reset()
    for a in _gait_actions(3):
        env.step(a)
    env.physics.named.data.qvel["elbow"] = 1e12
    with pytest.raises(mujoco_crawler.PhysicsFailure, match="mjWARN_BADQVEL") as info:
        env.step(np.array([1.0, 1.0]))
    assert isinstance(info.value, RuntimeError)
    assert "t=1.2000 s" in str(info.value)  # when: the failed step started after 3 steps
    ts = env.step(np.array([1.0, 1.0]))  # the env resets instead of reporting motion
    assert ts.first()
    assert env.step(np.array([1.0, 1.0])).mid()


def test_absurd_gains_raise_physics_failure(tmp_path):
    # kp 1e6 N m/rad, unbounded torque: the explicit (Euler) servo damping diverges.
    path = _variant(
        tmp_path,
        "stiff.xml",
        (r'kp="\d+"', 'kp="1000000"'),
        (r'forcerange="[^"]*"', 'forcerange="-1e12 1e12"'),
    )
    env = mujoco_crawler.load(0, model_path=path)
    with pytest.raises(mujoco_crawler.PhysicsFailure, match="mjWARN_BADQ"):
        env.reset()  # already the settling at the home keyframe diverges
        for a in _random_actions(20, 8):
            env.step(a)


def _bad_model(tmp_path: Path, kind: str) -> str:
    if kind == "missing":
        return str(tmp_path / "missing.xml")
    if kind == "malformed":
        (tmp_path / "broken.xml").write_text("<mujoco><worldbody>")
        return str(tmp_path / "broken.xml")
    if kind == "not-a-crawler":
        (tmp_path / "empty.xml").write_text("<mujoco/>")
        return str(tmp_path / "empty.xml")
    if kind == "wrong-range":
        return _variant(tmp_path, "range.xml", (r'range="-4 35"', 'range="-5 35"'))
    if kind == "bad-timestep":
        return _variant(tmp_path, "dt.xml", (r'timestep="0.005"', 'timestep="0.007"'))
    raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind", ["missing", "malformed", "not-a-crawler", "wrong-range", "bad-timestep"]
)
def test_bad_model_file_raises_value_error_naming_the_path(tmp_path, kind):
    path = _bad_model(tmp_path, kind)
    with pytest.raises(ValueError) as info:
        mujoco_crawler.load(0, model_path=path)
    message = str(info.value)
    assert path in message
    assert "\n" not in message


def test_packaged_model_is_the_repository_model(tmp_path):
    """A wheel carries rlsnac/sims/models/crawler.xml (a symlink in git, package data in
    pyproject) as a real file, so a non-editable install finds the very model the
    repository holds: build a wheel, install it elsewhere, load the model from there."""
    import shutil
    import subprocess
    import sys

    assert (ROOT / "rlsnac" / "sims" / "models" / "crawler.xml").is_symlink()
    # Build from a copy, so the checkout gets no build/ or *.egg-info.
    src = tmp_path / "src"
    shutil.copytree(
        ROOT, src, symlinks=True,
        ignore=shutil.ignore_patterns(".git", "__pycache__", ".pytest_cache", "build", "*.egg-info",
                                      "runs", "renders"),
    )  # fmt: skip
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    # The build backend of pyproject's [build-system] from this venv (`.[test]` pins it), not
    # an isolated build env that pip would first create and fill (~3 s).
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w",
                    str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    (wheel,) = (tmp_path / "dist").glob("rlsnac-*.whl")
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    packaged = site / "rlsnac" / "sims" / "models" / "crawler.xml"
    assert packaged.is_file() and not packaged.is_symlink()
    assert packaged.read_bytes() == (ROOT / "models" / "crawler.xml").read_bytes()
    # ... and the policies that set the limits (rlsnac/data/policies/), byte for byte.
    kept = sorted((ROOT / "rlsnac" / "data" / "policies").glob("*/*"))
    assert kept and all(
        (site / f.relative_to(ROOT)).read_bytes() == f.read_bytes() for f in kept
    ), kept
    # Outside the checkout, the installed package loads its own copy.
    code = (
        "import mujoco, rlsnac.sims.mujoco_crawler as c; print(c.MODEL_PATH); "
        "m = mujoco.MjModel.from_xml_path(str(c.MODEL_PATH)); print(m.nbody)"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    path, nbody = proc.stdout.split()
    assert Path(path) == packaged.resolve() and int(nbody) > 1
    assert mujoco.MjModel.from_xml_path(str(packaged)).nbody == int(nbody)

"""The Gymnasium env: registration, the env checker, seeding, episodes, rendering."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from _helpers import SIMS
from _reference import discrete_of
from gymnasium.utils.env_checker import check_env

import rlsnac
from rlsnac.core import robot
from rlsnac.sims import gym_env


def _walk(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        assert not terminated
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


def test_check_env_passes_with_rgb_array(sim):
    env = gymnasium.make(gym_env.ENV_ID, sim=sim, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures
        check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_render_mode_none_returns_nothing():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    env.reset(seed=0)
    assert env.unwrapped.render() is None


def test_reset_seed_reproducible_and_matches_make_env(sim):
    actions = np.random.default_rng(1).integers(0, 4, size=25)
    env = gymnasium.make(gym_env.ENV_ID, sim=sim)
    o1, r1 = _walk(env, actions, seed=7)
    o2, r2 = _walk(env, actions, seed=7)  # the same env, re-seeded
    o3, r3 = _walk(gymnasium.make(gym_env.ENV_ID, sim=sim), actions, seed=7)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(r1, r3)
    np.testing.assert_array_equal(o1, o3)
    _, r4 = _walk(env, actions, seed=8)
    assert not np.array_equal(r1, r4)
    # The same dynamics as the dm_env env of the same seed, action k = its directions.
    dm = rlsnac.make_env(sim, seed=7)
    dm.reset()
    ref = [dm.step(gym_env.directions_of(a)).reward for a in actions]
    np.testing.assert_array_equal(r1, ref)


def test_discrete_actions_are_the_four_direction_pairs():
    dirs = {tuple(gym_env.directions_of(k)) for k in range(4)}
    assert dirs == {(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)}
    for k in range(4):
        assert discrete_of(gym_env.directions_of(k)) == k


def test_box_actions_use_the_sign():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic", actions="box")
    box = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    env.reset(seed=2), box.reset(seed=2)
    for a in ([0.3, -0.7], [0.0, 1.0], [-1.0, -0.01]):
        r = env.step(np.array(a))[1]
        assert r == box.step(discrete_of(np.where(np.array(a) >= 0, 1, -1)))[1]


def test_continuing_never_terminates_and_time_limit_only_truncates():
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic")
    assert env.spec.max_episode_steps is None
    env.reset(seed=0)
    for _ in range(300):
        _, _, terminated, truncated, _ = env.step(3)
        assert not terminated and not truncated
    env = gymnasium.make(gym_env.ENV_ID, sim="kinematic", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(1)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs, [0.0, 0.0])  # back at the start, no reward


def test_bad_arguments_are_clear():
    with pytest.raises(ValueError, match="sim"):
        gym_env.CrawlerGymEnv(sim="pybullet")
    with pytest.raises(ValueError, match="actions"):
        gym_env.CrawlerGymEnv(actions="multi")
    env = gym_env.CrawlerGymEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="Discrete"):
        env.step(4)


def test_registration_imports_neither_torch_nor_mujoco():
    code = (
        "import sys, gymnasium, rlsnac\n"
        "assert 'rlsnac/Crawler-v0' in gymnasium.registry\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('torch', 'mujoco', 'dm_control',"
        " 'stable_baselines3')]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --- Gymnasium's MuJoCo conventions: info, render_fps, options, version history ----------


def test_info_carries_position_velocity_turn_and_reward(sim):
    env = gymnasium.make(gym_env.ENV_ID, sim=sim)
    _, info = env.reset(seed=3)
    keys = {"x_position", "x_velocity", "turn_deg", "reward_forward"}
    assert set(info) == keys
    assert info["x_velocity"] == info["reward_forward"] == 0.0
    np.testing.assert_array_equal(info["turn_deg"], [0.0, 0.0])
    x = info["x_position"]
    if sim == "kinematic":
        assert x == 0.0
    dm = env.unwrapped.dm_env
    clipped = 0
    # Shoulder up and elbow down for 6 steps (both reach a limit), then a random walk.
    actions = [3 if k % 2 else 1 for k in range(6)] + list(
        np.random.default_rng(4).integers(0, 4, size=30)
    )
    for a in actions:
        before = dm.angles_deg if sim == "kinematic" else dm.physics.joint_targets_deg()
        _, reward, _, _, info = env.step(a)
        assert set(info) == keys
        assert info["x_velocity"] == info["reward_forward"] == reward
        # x_position moves by the reward (cm per control step), up to rounding of x in cm.
        assert info["x_position"] - x == pytest.approx(reward, abs=1e-9)
        x = info["x_position"]
        turn = info["turn_deg"]
        assert turn.shape == (2,) and turn.dtype == np.float64
        # a (12 + eps), eps in [-4, 4], clipped to the range: the same sign as a or zero.
        d = gym_env.directions_of(a)
        unclipped = np.abs(turn) >= robot.STEP_DEG - robot.NOISE_DEG - 1e-9
        assert np.all(np.abs(turn) <= robot.STEP_DEG + robot.NOISE_DEG + 1e-9)
        assert np.all((np.sign(turn) == d) | (turn == 0.0) | (np.abs(turn) < 1e-9))
        end = np.clip(before + turn, robot.JOINT_LOWER_DEG, robot.JOINT_UPPER_DEG)
        at_limit = np.isclose(end, robot.JOINT_LOWER_DEG) | np.isclose(end, robot.JOINT_UPPER_DEG)
        assert np.all(unclipped | at_limit)  # a short turn only where a limit cut it
        clipped += int(np.any(~unclipped))
        after = dm.angles_deg if sim == "kinematic" else dm.physics.joint_targets_deg()
        np.testing.assert_allclose(after - before, turn, rtol=0, atol=1e-9)
    assert clipped >= 2  # the limits were exercised


def test_render_fps_is_the_simulators_control_rate():
    for sim in SIMS:
        env = gymnasium.make(gym_env.ENV_ID, sim=sim)
        assert env.metadata["render_fps"] == pytest.approx(2.5)
    env = gymnasium.make(gym_env.ENV_ID, sim="mujoco")
    env.reset(seed=0)
    dm = env.unwrapped.dm_env  # dm_control's own control step: substeps x model timestep
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(1.0 / dm.control_timestep())
    assert gym_env.CrawlerGymEnv.metadata["render_fps"] == pytest.approx(2.5)


def test_gymnasium_named_options_and_the_ones_that_do_not_apply():
    from rlsnac.sims import mujoco_crawler

    with pytest.raises(ValueError, match="one view"):
        gym_env.CrawlerGymEnv(sim="kinematic", camera_name="fixed")
    with pytest.raises(ValueError, match="both"):
        gym_env.CrawlerGymEnv(sim="mujoco", camera_name="fixed", camera_id=1)
    with pytest.raises(ValueError, match="camera_name"):
        gym_env.CrawlerGymEnv(sim="mujoco", camera_name="overhead")
    with pytest.raises(ValueError, match="camera_id"):
        gym_env.CrawlerGymEnv(sim="mujoco", camera_id=-1)
    with pytest.raises(ValueError, match="xml_file"):
        gym_env.CrawlerGymEnv(sim="kinematic", xml_file="crawler.xml")
    with pytest.raises(TypeError, match="'frame_skip' .=5.: it does not apply here: a control"):
        gymnasium.make(gym_env.ENV_ID, sim="mujoco", frame_skip=5)
    actions = [1, 2, 3, 0, 1]
    _, r1 = _walk(gymnasium.make(gym_env.ENV_ID, sim="mujoco"), actions, seed=5)
    custom = gymnasium.make(gym_env.ENV_ID, sim="mujoco", xml_file=str(mujoco_crawler.MODEL_PATH))
    _, r2 = _walk(custom, actions, seed=5)
    np.testing.assert_array_equal(r1, r2)


def test_camera_options_choose_the_mujoco_camera(gl):
    frames = {}
    for label, kw in (("default", {}), ("tracking", {"camera_name": "tracking"}),
                      ("fixed", {"camera_name": "fixed"}), ("id0", {"camera_id": 0})):  # fmt: skip
        env = gymnasium.make(gym_env.ENV_ID, sim="mujoco", render_mode="rgb_array",
                             width=96, height=64, **kw)  # fmt: skip
        env.reset(seed=0)
        for _ in range(3):
            env.step(1)
        frames[label] = env.render()
        assert frames[label].shape == (64, 96, 3)
        env.close()
    np.testing.assert_array_equal(frames["default"], frames["tracking"])
    assert not np.array_equal(frames["fixed"], frames["tracking"])
    np.testing.assert_array_equal(frames["id0"], frames["fixed"])  # the model's camera 0


def test_version_history_and_register_envs_are_documented():
    from pathlib import Path

    doc = gym_env.CrawlerGymEnv.__doc__
    assert "## Version History" in doc and "* v0:" in doc
    docs = Path(__file__).resolve().parents[1] / "docs"
    page = (docs / "reference.md").read_text()
    assert "## Version History" in page and "* v0:" in page
    assert "gymnasium.register_envs(rlsnac)" in (docs / "howto-rl-tools.md").read_text()
    assert "gymnasium.register_envs(rlsnac)" in gym_env.__doc__
    gymnasium.register_envs(rlsnac)  # Gymnasium's no-op, as documented

"""The registered ids: an id per simulator with episodes that end, the continuing id as it
was, the `rlsnac:` module prefix, bad options refused in one line, pickling, and
`make_vec` in every vectorization mode."""

import pickle
import re
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rlsnac  # noqa: F401 - registers the ids
from rlsnac.sims import gym_env

IDS = gym_env.SIM_ENV_IDS


def _episode(env, seed, policy=lambda k: k % 4):
    """Steps one episode to its end; (rewards, terminated flags, truncated flags)."""
    env.reset(seed=seed)
    rewards, terms, truncs = [], [], []
    for k in range(gym_env.MAX_EPISODE_STEPS + 5):
        _, r, te, tr, _ = env.step(policy(k))
        rewards.append(r), terms.append(te), truncs.append(tr)
        if te or tr:
            break
    return np.array(rewards), np.array(terms), np.array(truncs)


def test_an_id_per_simulator_with_a_time_limit(sim):
    env = gymnasium.make(IDS[sim])
    assert env.spec.max_episode_steps == gym_env.MAX_EPISODE_STEPS == 1000
    assert env.unwrapped.sim == sim
    rewards, terms, truncs = _episode(env, seed=3)
    # Truncated (not terminated) at exactly the limit, so learners bootstrap past it.
    assert len(rewards) == 1000 and truncs[-1] and not truncs[:-1].any() and not terms.any()
    # The same dynamics as the continuing id on that simulator, step for step.
    cont = gymnasium.make(gym_env.ENV_ID, sim=sim)
    cont.reset(seed=3)
    ref = [cont.step(k % 4)[1] for k in range(1000)]
    np.testing.assert_array_equal(rewards, ref)


def test_a_per_simulator_id_refuses_another_sim():
    for make in (gymnasium.make, lambda i, **kw: gymnasium.make_vec(i, num_envs=2, **kw)):
        with pytest.raises(ValueError) as err:
            make(IDS["mujoco"], sim="kinematic")
        assert str(err.value) == (
            "sim='kinematic': rlsnac/CrawlerMujoco-v0 is the mujoco crawler; use "
            "rlsnac/CrawlerKinematic-v0"
        )
        assert make(IDS["kinematic"], sim="kinematic").unwrapped.sim == "kinematic"  # the same


def test_the_continuing_id_keeps_its_documented_form():
    spec = gymnasium.spec(gym_env.ENV_ID)
    assert spec.max_episode_steps is None and spec.kwargs == {}
    env = gymnasium.make(gym_env.ENV_ID)
    assert env.unwrapped.sim == "kinematic"  # the documented default
    env.reset(seed=0)
    for _ in range(1200):
        assert env.step(3)[2:4] == (False, False)


def test_module_prefix_works_without_importing_rlsnac():
    code = (
        "import sys, gymnasium\n"
        "assert 'rlsnac' not in sys.modules\n"
        "env = gymnasium.make('rlsnac:rlsnac/CrawlerKinematic-v0')\n"
        "assert env.spec.max_episode_steps == 1000 and env.unwrapped.sim == 'kinematic'\n"
        "env.reset(seed=0); print(env.step(1)[1])\n"
        "envs = gymnasium.make_vec('rlsnac:rlsnac/CrawlerKinematic-v0', num_envs=2)\n"
        "print(type(envs).__name__, envs.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    reward, kind = out.stdout.split("\n")[:2]
    env = gymnasium.make(IDS["kinematic"])
    env.reset(seed=0)
    assert float(reward) == env.step(1)[1]
    assert kind == "CrawlerVectorEnv 1000"


BAD = [
    ({"noise": "false"}, "noise='false' is not True or False (a string is not read as a bool)"),
    ({"noise": 0}, "noise=0 is not True or False"),
    ({"width": 0}, "width=0; expected a positive integer (pixels)"),
    ({"height": -5}, "height=-5; expected a positive integer (pixels)"),
    ({"width": 32.5}, "width=32.5; expected a positive integer"),
    ({"render_mode": "human"}, "render_mode='human' is not offered"),
]
#: Unknown keywords: TypeErrors as Python's own (clients probe options by that error).
UNKNOWN = [
    ({"frame_skip": 5}, "'frame_skip' (=5): it does not apply here: a control step is one"),
    ({"reset_noise_scale": 0.1}, "'reset_noise_scale' (=0.1): it does not apply here: the st"),
    ({"ctrl_cost_weight": 0.1}, "'ctrl_cost_weight' (=0.1): it does not apply here: the rewa"),
    ({"colour": "red"}, "'colour' (='red'); allowed: "),
]


@pytest.mark.parametrize(
    ("kwargs", "message", "error"),
    [(*b, ValueError) for b in BAD] + [(*u, TypeError) for u in UNKNOWN],
    ids=[
        "noise-str",
        "noise-int",
        "width-0",
        "height-neg",
        "width-float",
        "human",
        "frame_skip",
        "reset_noise_scale",
        "ctrl_cost_weight",
        "unknown",
    ],
)
def test_bad_options_are_refused_in_one_line(kwargs, message, error):
    for make in (gymnasium.make, lambda i, **kw: gymnasium.make_vec(i, num_envs=2, **kw)):
        with pytest.raises(error) as err:
            make(IDS["kinematic"], **kwargs)
        text = str(err.value)
        assert "\n" not in text and message in text, text
        if error is TypeError:
            assert "got an unexpected keyword argument" in text


def test_human_rendering_names_what_to_use_instead():
    with pytest.raises(ValueError) as err:
        gymnasium.make(IDS["mujoco"], render_mode="human")
    assert "render_mode='rgb_array'" in str(err.value) and "RecordVideo" in str(err.value)
    # "rgb_array_list" keeps Gymnasium's meaning: every frame since the last reset.
    env = gymnasium.make(IDS["kinematic"], render_mode="rgb_array_list", width=40, height=30)
    env.reset(seed=0)
    env.step(1), env.step(2)
    frames = env.render()
    assert len(frames) == 3 and frames[0].shape == (30, 40, 3)


def test_an_xml_error_keeps_mujocos_reason_and_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco>\n<worldbody>\n<body>\n<geom size='0.1'/>\n</bdy>\n</worldbody>\n")
    with pytest.raises(ValueError) as err:
        gymnasium.make(IDS["mujoco"], xml_file=str(bad)).reset(seed=0)
    text = str(err.value)
    assert "\n" not in text
    assert "XML_ERROR_MISMATCHED_ELEMENT" in text and "Line number=3" in text, text


def test_envs_pickle_and_continue_bit_for_bit(sim):
    env = gymnasium.make(IDS[sim])
    env.reset(seed=4)
    for k in range(7):
        env.step(k % 4)
    copy = pickle.loads(pickle.dumps(env))
    a = [env.step(k % 4)[1] for k in range(20)]
    b = [copy.step(k % 4)[1] for k in range(20)]
    np.testing.assert_array_equal(a, b)
    fresh = pickle.loads(pickle.dumps(gymnasium.make(IDS[sim])))  # before any reset too
    other = gymnasium.make(IDS[sim])
    fresh.reset(seed=4), other.reset(seed=4)
    assert [fresh.step(2)[1] for _ in range(5)] == [other.step(2)[1] for _ in range(5)]


MODES = [("sync", None), ("async", "fork"), ("async", "spawn")]


@pytest.mark.parametrize(("mode", "context"), MODES, ids=["sync", "fork", "spawn"])
def test_make_vec_modes_end_episodes_like_the_single_env(mode, context):
    kw = {} if context is None else {"vector_kwargs": {"context": context}}
    envs = gymnasium.make_vec(IDS["kinematic"], num_envs=2, vectorization_mode=mode, **kw)
    envs.reset(seed=10)
    single = [gymnasium.make(IDS["kinematic"]) for _ in range(2)]
    for k, env in enumerate(single):
        env.reset(seed=10 + k)  # Sync/AsyncVectorEnv seed env k with seed + k
    for t in range(1000):
        _, rewards, _, truncated, _ = envs.step(np.array([t % 4, (t + 1) % 4]))
        ref = [single[k].step((t + k) % 4) for k in range(2)]
        np.testing.assert_array_equal(rewards, [r[1] for r in ref])
        assert list(truncated) == [r[3] for r in ref] == [t == 999] * 2
    envs.close()


def test_make_vec_spawn_builds_the_mujoco_env():
    envs = gymnasium.make_vec(IDS["mujoco"], num_envs=2, vectorization_mode="async",
                              vector_kwargs={"context": "spawn"})  # fmt: skip
    envs.reset(seed=1)
    rewards = np.array([envs.step(np.array([1, 2]))[1] for _ in range(4)])
    envs.close()
    env = gymnasium.make(IDS["mujoco"])
    env.reset(seed=1)
    np.testing.assert_array_equal(rewards[:, 0], [env.step(1)[1] for _ in range(4)])


def test_native_vector_env_by_default_with_the_limit_and_autoreset_mode(sim):
    envs = gymnasium.make_vec(IDS[sim], num_envs=2)
    assert type(envs).__name__ == "CrawlerVectorEnv" and envs.sim == sim
    assert envs.max_episode_steps == 1000
    # The attribute Gymnasium's own vector envs have (TorchRL's GymWrapper reads it).
    assert envs.autoreset_mode is AutoresetMode.NEXT_STEP == envs.metadata["autoreset_mode"]
    envs.reset(seed=0)
    flags = [envs.step(np.array([1, 2]))[3].tolist() for _ in range(1001)]
    assert flags[999] == [True, True] and not any(any(f) for f in flags[:999])
    assert flags[1000] == [False, False]  # the autoreset step


def test_sb3_sees_the_limit_as_a_truncation():
    """SB3 bootstraps from the value of the last observation when its info says
    `TimeLimit.truncated` (its on-policy rollout; DQN's replay `timeouts`): what its
    DummyVecEnv sets from `truncated and not terminated`."""
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(IDS["kinematic"], n_envs=1, seed=0)
    venv.reset()
    for t in range(1000):
        _, _, dones, infos = venv.step(np.array([t % 4]))
    assert dones[0] and infos[0]["TimeLimit.truncated"] is True
    assert infos[0]["episode"]["l"] == 1000  # SB3's Monitor logged the episode
    assert "terminal_observation" in infos[0]


def test_autoreset_disabled_resets_only_the_masked_envs(sim):
    envs = gymnasium.make_vec(IDS[sim], num_envs=3, autoreset_mode=AutoresetMode.DISABLED,
                              max_episode_steps=4)  # fmt: skip
    assert envs.autoreset_mode is AutoresetMode.DISABLED == envs.metadata["autoreset_mode"]
    obs0, _ = envs.reset(seed=1)
    for _ in range(4):
        obs, _, _, truncated, _ = envs.step(np.array([3, 3, 3]))
    assert truncated.all()
    with pytest.raises(RuntimeError, match=r"envs \[0, 1, 2\] ended .*reset_mask"):
        envs.step(np.array([0, 0, 0]))
    mask = np.array([True, False, True])
    with pytest.raises(ValueError, match="not with a partial reset_mask"):
        envs.reset(seed=2, options={"reset_mask": mask})
    after, _ = envs.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(after[mask], obs0[mask])  # back at the start
    np.testing.assert_array_equal(after[~mask], obs[~mask])  # untouched
    with pytest.raises(RuntimeError, match=r"envs \[1\] ended"):
        envs.step(np.array([0, 0, 0]))
    envs.reset(options={"reset_mask": ~mask})
    _, rewards, _, truncated, _ = envs.step(np.array([1, 2, 1]))
    assert not truncated.any()
    # Each env's noise stream went on across its reset: env 0 now equals a single env of
    # its seed that walked 4 steps, reset without a seed, and took this step.
    from rlsnac.core.seeding import trial_seeds

    single = gym_env.CrawlerGymEnv(sim, dm_seed=trial_seeds(1, 3)[0][0])
    single.reset()
    for _ in range(4):
        single.step(3)
    single.reset()
    assert single.step(1)[1] == rewards[0]


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, "same-step", 3, None])
def test_autoreset_modes_other_than_next_step_and_disabled_are_refused(mode):
    with pytest.raises(ValueError, match=re.escape(f"autoreset_mode={mode!r} is not one of")):
        gymnasium.make_vec(IDS["kinematic"], num_envs=2, autoreset_mode=mode)


def test_the_simulator_entries_and_the_kinematic_vector_env_pickle(sim):
    """What holds a simulator's registry entry (the vector env) pickles: the entries hold
    module-level functions, no lambdas."""
    from rlsnac.sims.gym_vector_env import CrawlerVectorEnv
    from rlsnac.sims.registry import SIMULATORS

    entry = pickle.loads(pickle.dumps(SIMULATORS[sim]))
    assert entry.env_options() == SIMULATORS[sim].env_options()
    if sim == "kinematic":
        envs = CrawlerVectorEnv(2, sim, dm_seed=3)
        envs.reset()
        copy = pickle.loads(pickle.dumps(envs))
        a = [envs.step(np.array([1, 2]))[1] for _ in range(5)]
        b = [copy.step(np.array([1, 2]))[1] for _ in range(5)]
        np.testing.assert_array_equal(a, b)

"""docs/howto-rl-tools.md: every code block on the page runs, at small sizes (the replacements
below, each checked to occur on the page so that none stops applying unnoticed), each
block a new Python process or shell command as a reader would run it."""

import os
import re
import subprocess
import sys

import pytest
from _helpers import ROOT

from rlsnac.training.zoo import ZOO_DIR

PAGE = ROOT / "docs" / "howto-rl-tools.md"
#: page text -> the test's smaller version (a whole episode of frames takes minutes here).
SMALLER = {
    'render_mode="rgb_array")': (
        'render_mode="rgb_array", max_episode_steps=10, width=64, height=48)'
    ),
    "model.learn(20_000": "model.learn(1_100",
    "eval_freq=5_000": "eval_freq=600",
    "n_eval_episodes=5)": "n_eval_episodes=1)",
    "-n 20000 --eval-freq 4096 --eval-episodes 2": "-n 512 --eval-freq 512 --eval-episodes 1",
    "-n 2000 --no-render": "-n 1001 --no-render",
    "-o videos -n 200": "-o videos -n 4",
    "--conf-file rlsnac/data/zoo/": f"--conf-file {ZOO_DIR}/",
}
#: What each block prints, in page order (a regex each).
PYTHON_OUTPUT = [
    r"^\[\s*-?\d\.\d+\s+-?\d\.\d+\] -?\d\S* -?\d",  # make: the observation, reward, x_velocity
    r"^\S+ 10\n$",  # RecordEpisodeStatistics: the return and the (shortened) length
    r"vector_entry_point CrawlerVectorEnv .*\nsync SyncVectorEnv .*\nasync AsyncVectorEnv ",
    r"return -?\d+\.\d \+/- \d+\.\d cm a 1,000-step episode: -?\d\.\d{3} cm/step\n",
    r"",  # TorchRL: check_env_specs raises on a failure
    r"^\[\s*-?\d\.\d+\s+-?\d\.\d+\] -?\d",  # shimmy: the joint angles and the reward
]


def _blocks(kind: str) -> list[str]:
    text = PAGE.read_text()
    for old, new in SMALLER.items():
        assert old in text, f"{PAGE.name} no longer has {old!r}: update SMALLER"
        text = text.replace(old, new)
    return re.findall(rf"```{kind}\n(.*?)```", text, flags=re.S)


def _env() -> dict:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def test_the_page_has_its_blocks():
    assert len(_blocks("python")) == len(PYTHON_OUTPUT)
    assert len(_blocks("bash")) == 1


@pytest.mark.parametrize("k", range(len(PYTHON_OUTPUT)))
def test_the_pages_python_blocks_run(k, tmp_path, gl):
    code, expected = _blocks("python")[k], PYTHON_OUTPUT[k]
    path = tmp_path / f"block{k}.py"
    path.write_text(code)
    out = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 0, (code, out.stderr[-3000:])
    assert re.search(expected, out.stdout), out.stdout[-2000:]
    if "RecordVideo" in code:
        assert (tmp_path / "videos" / "rl-video-episode-0.mp4").is_file()


@pytest.mark.slow  # ~30 s: three RL Zoo processes; tests/test_zoo.py runs the same in-process
def test_the_pages_rl_zoo_commands_run(tmp_path, gl):
    (block,) = _blocks("bash")
    commands = [" ".join(c.split()) for c in block.replace("\\\n", " ").splitlines() if c.strip()]
    assert len(commands) == 3
    outputs = []
    for command in commands:
        command = command.replace("python ", f"{sys.executable} ", 1)
        out = subprocess.run(command, shell=True, cwd=tmp_path, env=_env(), capture_output=True,
                             text=True, timeout=600)  # fmt: skip
        assert out.returncode == 0, (command, out.stderr[-3000:])
        outputs.append(out.stdout)
    assert "Eval num_timesteps=512, episode_reward=" in outputs[0], outputs[0][-2000:]
    assert "Episode Reward:" in outputs[1] and "Episode Length 1000" in outputs[1]
    assert len(list((tmp_path / "videos").glob("*.mp4"))) == 1

"""The package installed from its wheel works on its own, as a new user gets it.

The wheel is built from a copy of the package's sources (no build isolation, no
network: the build backend is this venv's setuptools) and installed with its console
scripts into a new venv, without pip and without its dependencies: the new venv reaches
this venv's installed dependencies through a `.pth` line naming their site-packages
(a path added by a `.pth` line has its own `.pth` files left unread, so this checkout's
editable rlsnac is not on the new venv's path; checked). Everything then runs from a
folder outside the checkout, with no PYTHONPATH: `rlsnac-train` on both simulators,
`python -m rlsnac.cli.train`, `rlsnac-render` to a video, and `gymnasium.make`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _helpers import ROOT, mujoco_or_skip

#: The console scripts pyproject.toml declares: name -> the CLI module whose main they run.
SCRIPTS = {"rlsnac-train": "train", "rlsnac-fig1": "fig1", "rlsnac-compare": "compare",
           "rlsnac-render": "render", "rlsnac-sweep": "sweep", "rlsnac-ablation": "ablation",
           "rlsnac-limit": "limit"}  # fmt: skip


def _build_wheel(dest: Path) -> Path:
    """The wheel of a copy of the package's sources (the model's symlink copied as the file
    it points to, as a wheel holds it), built without isolation or network."""
    src = dest / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.meta.json")
    shutil.copytree(ROOT / "rlsnac", src / "rlsnac", ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    out = dest / "dist"
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--no-index", "-q", "-w", str(out), str(src)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    (wheel,) = out.glob("rlsnac-*.whl")
    return wheel


def _new_venv(where: Path, wheel: Path) -> SimpleNamespace:
    """A venv with the wheel installed (no pip of its own, no dependencies installed: they
    come from this venv's site-packages, by a .pth line)."""
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
         "--no-index", "-q", str(wheel)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )  # fmt: skip
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "_rlsnac_test_dependencies.pth").write_text("".join(f"{p}\n" for p in ours))
    return SimpleNamespace(python=python, bin=venv / "bin", site=site)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    wheel = _build_wheel(base)
    venv = _new_venv(base, wheel)
    work = base / "work"  # the user's folder: outside the checkout
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv.bin}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MUJOCO_GL", "egl")

    def run(*argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
        proc = subprocess.run(list(argv), cwd=work, env=env, capture_output=True, text=True,
                              timeout=timeout)  # fmt: skip
        assert proc.returncode == 0, f"{argv}: {proc.stdout[-2000:]}{proc.stderr[-3000:]}"
        return proc

    return SimpleNamespace(wheel=wheel, venv=venv, work=work, run=run)


def test_the_wheel_holds_the_package_and_its_data_only(installed):
    with zipfile.ZipFile(installed.wheel) as z:
        names = z.namelist()
        model = z.read("rlsnac/sims/models/crawler.xml").decode()
        entry_points = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"rlsnac", "rlsnac-0.1.0.dist-info"}, tops  # no tools/, tests/, scripts/
    # The model itself (a symlink in the checkout), not a link or a path.
    assert "<mujoco" in model and model == (ROOT / "models" / "crawler.xml").read_text()
    assert "rlsnac/data/limits.json" in names
    assert any(n.startswith("rlsnac/data/zoo/") and n.endswith(".yml") for n in names)
    assert any(n.startswith("rlsnac/data/policies/") for n in names)
    for script, module in SCRIPTS.items():
        assert f"{script} = rlsnac.cli.{module}:main" in entry_points


def test_installed_rlsnac_is_the_wheels_not_the_checkouts(installed):
    proc = installed.run(str(installed.venv.python), "-c", "import rlsnac; print(rlsnac.__file__)")
    path = Path(proc.stdout.strip())
    assert path.is_relative_to(installed.venv.site) and not path.is_relative_to(ROOT)
    for script in SCRIPTS:
        assert (installed.venv.bin / script).is_file(), script


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
def test_console_script_trains_on_each_simulator(installed, sim):
    if sim == "mujoco":
        mujoco_or_skip()
    out = installed.work / f"run-{sim}"
    steps = 300 if sim == "kinematic" else 100
    installed.run("rlsnac-train", "--sim", sim, "--algo", "nac", "--trials", "1",
                  "--steps", str(steps), "--seed", "2", "--quiet", "--out", str(out))  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sim"] == sim and summary["algo"] == "nac" and summary["trials_ok"] == 1
    rewards = np.load(out / "rewards.npy")
    assert rewards.shape == (1, steps) and np.isfinite(rewards).all() and rewards.any()
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["sim"] == sim and config["config"]["steps"] == steps


def test_python_m_runs_the_command(installed):
    """`python -m rlsnac.cli.train` prints its help (no runpy warning) and trains."""
    python = str(installed.venv.python)
    proc = installed.run(python, "-W", "error::RuntimeWarning", "-m", "rlsnac.cli.train",
                         "--help")  # fmt: skip
    assert proc.stdout.startswith("usage: train.py") and "--algo" in proc.stdout
    assert proc.stderr == ""
    out = installed.work / "run-m"
    installed.run(python, "-m", "rlsnac.cli.train", "--trials", "1", "--steps", "200",
                  "--quiet", "--out", str(out))  # fmt: skip
    assert np.load(out / "rewards.npy").shape == (1, 200)


def test_console_script_renders_a_video(installed):
    mujoco_or_skip()
    video = installed.work / "crawl.mp4"
    installed.run("rlsnac-render", "--gait", "crawl", "--steps", "3", "--frames-per-step", "2",
                  "--width", "160", "--height", "120", "--quiet", "--out", str(video))  # fmt: skip
    import imageio_ffmpeg  # decodes it as a player would

    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    width, height = meta["size"]
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader])
    assert (width, height) == (160, 120) and frames.shape[0] >= 6, (meta, frames.shape)
    assert frames.std() > 5  # a picture, not a blank frame


def test_gymnasium_make_from_the_installed_package(installed):
    mujoco_or_skip()
    code = (
        "import json, gymnasium, numpy as np, rlsnac\n"
        "env = gymnasium.make('rlsnac/CrawlerMujoco-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "rewards = [env.step(a)[1] for a in [3, 0, 3, 0, 3]]\n"
        "print(json.dumps({'file': rlsnac.__file__, 'obs': obs.tolist(), 'rewards': rewards,"
        " 'limit': env.spec.max_episode_steps, 'x': info['x_position']}))\n"
    )
    out = json.loads(installed.run(str(installed.venv.python), "-c", code).stdout)
    assert Path(out["file"]).is_relative_to(installed.venv.site)
    assert out["limit"] == 1000 and len(out["obs"]) == 2
    assert all(-1.0 <= o <= 1.0 for o in out["obs"]) and np.isfinite(out["rewards"]).all()
    assert any(r != 0.0 for r in out["rewards"])

"""Videos: the frame writer without OpenGL, and offscreen MuJoCo renders read back."""

import imageio.v3 as iio
import numpy as np
import pytest
from _helpers import ROOT

import rlsnac
from rlsnac.cli.render import render_main
from rlsnac.experiments import videos
from rlsnac.sims import mujoco_camera


def _synthetic(n, h=48, w=64):
    for k in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, (4 * k) % w] = 255  # a moving bar, so frames differ
        yield f


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_write_video_synthetic_frames_round_trip(tmp_path, ext):
    path = tmp_path / f"bars{ext}"
    assert videos.write_video(_synthetic(12), path, fps=10) == 12
    frames = iio.imread(path)
    assert frames.shape[0] == 12 and frames.shape[1:3] == (48, 64)
    assert not np.array_equal(frames[0], frames[1])
    assert not list(tmp_path.glob(".*partial*"))


def test_write_video_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match=r"\.avi"):
        videos.write_video(_synthetic(2), tmp_path / "x.avi", fps=10)
    with pytest.raises(ValueError, match="uint8"):
        videos.write_video([np.zeros((4, 4, 3), np.float32)], tmp_path / "x.gif", fps=10)
    with pytest.raises(ValueError, match="no frames"):
        videos.write_video([], tmp_path / "x.gif", fps=10)
    assert not list(tmp_path.iterdir())  # nothing half-written is left


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_kinematic_stick_figure(tmp_path, ext):
    out = tmp_path / f"k{ext}"
    assert render_main(
        ["--gait", "crawl", "--sim", "kinematic", "--steps", "3", "--out", str(out),
         "--width", "160", "--height", "120", "--frames-per-step", "4", "--quiet"]
    ) == 0  # fmt: skip
    frames = iio.imread(out)
    assert frames.shape == (1 + 3 * 4, 120, 160, 3)
    _assert_kinematic_scene(frames)


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_mujoco_offscreen_video(gl, tmp_path, ext):
    out = tmp_path / f"crawl{ext}"
    argv = ["--gait", "crawl", "--steps", "3", "--out", str(out), "--width", "160",
            "--height", "120", "--frames-per-step", "4", "--quiet"]  # fmt: skip
    assert render_main(argv) == 0
    frames = iio.imread(out)
    assert frames.shape == (1 + 3 * 4, 120, 160, 3)
    diffs = [np.abs(frames[i + 1].astype(int) - frames[i]).mean() for i in range(len(frames) - 1)]
    assert min(diffs) > 0.0  # every frame differs from the one before (the overlay alone does)
    _assert_mujoco_scene(frames)


def test_filmed_trajectory_is_the_trained_one(gl):
    actions = [np.array(a, float) for a in [(1, -1), (-1, -1), (-1, 1), (1, 1)] * 2]
    env = rlsnac.make_env("mujoco", seed=5)
    env.reset()
    expected = [env.step(a).reward for a in actions]
    filmed = []
    it = iter(actions)
    frames = mujoco_camera.mujoco_frames(
        rlsnac.make_env("mujoco", seed=5), lambda obs: next(it), len(actions),
        width=32, height=24, frames_per_step=2, on_step=lambda t, r: filmed.append(r),
    )  # fmt: skip
    assert sum(1 for _ in frames) == 1 + 2 * len(actions)
    np.testing.assert_array_equal(filmed, expected)


def test_render_cli_errors(tmp_path, capsys):
    assert render_main(["--gait", "crawl", "--out", str(tmp_path / "v.avi")]) == 2
    assert ".avi" in capsys.readouterr().err
    assert render_main(["--policy", str(tmp_path), "--out", str(tmp_path / "v.mp4")]) == 2
    assert "policy.npz" in capsys.readouterr().err
    assert not (tmp_path / "v.mp4").exists()


def test_train_video_renders_final_policy(gl, tmp_path):
    from rlsnac.cli.train import train_main

    out = tmp_path / "run"
    argv = ["--sim", "mujoco", "--trials", "1", "--steps", "20", "--out", str(out), "--video",
            "--video-steps", "1", "--quiet", "--workers", "1"]  # fmt: skip
    assert train_main(argv) == 0
    frames = iio.imread(out / "video.mp4")
    assert frames.shape == (1 + 1 * 8, 480, 640, 3)
    assert (out / "rewards.npy").exists()  # training results are there too


@pytest.mark.parametrize("script", ["render", "train"])
def test_no_gl_backend_is_a_clear_one_line_error(tmp_path, script):
    """osmesa is not installed on this kind of machine: the failure must be explained."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    probe = subprocess.run(
        [sys.executable, "-c", "from rlsnac.sims.mujoco_camera import check_gl; check_gl()"],
        capture_output=True, text=True, timeout=120, env=env, cwd=ROOT,
    )  # fmt: skip
    if probe.returncode == 0:
        pytest.skip("check_gl() succeeds with MUJOCO_GL=osmesa here: no failure to show")
    out = tmp_path / ("v.mp4" if script == "render" else "run")
    argv = {
        "render": ["--gait", "crawl", "--steps", "1", "--out", str(out)],
        # Training needs no GL; the video at the end does.
        "train": ["--sim", "mujoco", "--trials", "1", "--steps", "5", "--out", str(out),
                  "--video", "--video-steps", "1", "--quiet"],
    }[script]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / f"{script}.py"), *argv],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "MUJOCO_GL=osmesa" in lines[0] and "egl" in lines[0], lines
    assert not out.exists()  # nothing written: train.py checks GL before it trains


# --- what the frames show, overlay text masked -----------------------------------------
# The overlay (mujoco_camera.overlay: two lines of text, top left) and the kinematic figure's title
# change every frame, so "frames differ" says nothing about the scene: these look below them.


def _scene(frames: np.ndarray) -> np.ndarray:
    """The frames without their top 30 %: the overlay text / the figure's title."""
    return frames[:, int(0.3 * frames.shape[1]) :].astype(int)


def _near(frames: np.ndarray, rgb, tol: int = 30) -> np.ndarray:
    """Pixels within `tol` of colour `rgb` in every channel."""
    return np.abs(frames - np.array(rgb)).max(axis=-1) < tol


def _orange(frames: np.ndarray) -> np.ndarray:
    """The MuJoCo body's colour (rgba 0.8 0.6 0.3 in models/crawler.xml), lit or shaded."""
    r, g, b = frames[..., 0], frames[..., 1], frames[..., 2]
    return (r > 120) & (r - b > 70) & (g > 60) & (r > g)


def _assert_mujoco_scene(frames: np.ndarray, min_blob: int = 100) -> np.ndarray:
    """A lit scene with the orange body in it; returns the body's centroid x per frame."""
    scene = _scene(frames)
    for k, f in enumerate(scene):
        assert f.std() > 10, f"frame {k}: the scene is uniform (std {f.std():.1f})"
        body = _orange(f)
        assert body.sum() >= min_blob, f"frame {k}: no body-coloured blob ({body.sum()} px)"
        # the body stands out from what is around it (floor, sky)
        assert np.abs(f[body].mean(axis=0) - f[~body].mean(axis=0)).max() > 40, k
    # The scene itself changes (the arm moves, the floor passes under the tracking camera).
    assert np.abs(scene[-1] - scene[0]).mean() > 1.0
    return np.array([np.nonzero(_orange(f))[1].mean() for f in scene])


def _assert_kinematic_scene(frames: np.ndarray) -> None:
    """The stick figure: the blue body (#4a6fa5) and the orange arm (#d08c2f), arm moving."""
    scene = _scene(frames)
    arm_x = []
    for k, f in enumerate(scene):
        body, arm = _near(f, (74, 111, 165)), _near(f, (208, 140, 47))
        assert body.sum() >= 200, f"frame {k}: no body in the stick figure ({body.sum()} px)"
        assert arm.sum() >= 50, f"frame {k}: no arm in the stick figure ({arm.sum()} px)"
        arm_x.append(np.nonzero(arm)[1].mean())
    assert np.ptp(arm_x) > 1.0, arm_x  # the arm moves across the frames


def _render_trial_1(run, out, capsys) -> str:
    """render.py --policy RUN --trial 1, 3 steps at 160 x 120, 4 frames a step, into `out`:
    what it printed."""
    capsys.readouterr()
    argv = ["--policy", str(run), "--trial", "1", "--steps", "3", "--out", str(out),
            "--width", "160", "--height", "120", "--frames-per-step", "4", "--quiet"]  # fmt: skip
    assert render_main(argv) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("sim", ["kinematic", "mujoco"])
def test_render_policy_of_a_trained_run(sim, tmp_path, capsys, request):
    """render.py --policy RUN films a run's learned policy in the run's simulator."""
    from rlsnac.cli.train import train_main

    if sim == "mujoco":
        request.getfixturevalue("gl")
    run = tmp_path / "run"
    argv = ["--sim", sim, "--trials", "2", "--steps", "64", "--out", str(run), "--quiet",
            "--workers", "1"]  # fmt: skip
    assert train_main(argv) == 0
    out = tmp_path / "policy.mp4"
    printed = _render_trial_1(run, out, capsys)
    assert f"policy {run} trial 1 (trained on {sim}) on {sim}: 3 steps, 13 frames" in printed
    frames = iio.imread(out)
    assert frames.shape == (13, 120, 160, 3)
    if sim == "mujoco":
        _assert_mujoco_scene(frames)
    else:
        _assert_kinematic_scene(frames)


def test_fixed_camera_is_not_the_tracking_camera(gl, tmp_path):
    """--camera fixed films the start area from a fixed point: the body moves in the image,
    while the tracking camera follows it."""
    xs = {}
    frames = {}
    for camera in ("tracking", "fixed"):
        out = tmp_path / f"{camera}.mp4"
        argv = ["--gait", "crawl", "--steps", "8", "--out", str(out), "--width", "160",
                "--height", "120", "--frames-per-step", "2", "--camera", camera,
                "--quiet"]  # fmt: skip
        assert render_main(argv) == 0
        frames[camera] = iio.imread(out)
        xs[camera] = _assert_mujoco_scene(frames[camera], min_blob=50)
    scene = {c: _scene(f) for c, f in frames.items()}
    assert np.abs(scene["fixed"] - scene["tracking"]).mean(axis=(1, 2, 3)).min() > 5.0
    # The crawl gait moves the body forward (+x, to the right in both side views): ~14 px
    # in the fixed view over 8 steps, < 1 px in the tracking one.
    assert xs["fixed"][-1] - xs["fixed"][0] > 5.0, xs["fixed"]
    assert abs(xs["tracking"][-1] - xs["tracking"][0]) < 3.0, xs["tracking"]


def test_render_policy_of_a_nac_robust_run_with_rbf_policy(tmp_path, capsys):
    """render.py --policy films a nac-robust run whose policy is over RBF features
    (theta 2 x 7 in policy.npz, replayed through the registry's policy_actions)."""
    from rlsnac.cli.train import train_main

    run = tmp_path / "run"
    argv = ["--sim", "kinematic", "--algo", "nac-robust", "--policy-rbf", "2", "--trials", "2",
            "--steps", "300", "--out", str(run), "--quiet"]  # fmt: skip
    assert train_main(argv) == 0
    with np.load(run / "policy.npz") as f:
        assert f["theta"].shape == (2, 2, 7)
    out = tmp_path / "policy.gif"
    printed = _render_trial_1(run, out, capsys)
    assert f"policy {run} trial 1 (trained on kinematic) on kinematic: 3 steps" in printed
    _assert_kinematic_scene(iio.imread(out))

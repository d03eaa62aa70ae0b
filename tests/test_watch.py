"""The live view (`--watch`): results unchanged, the view follows the watched trial, it is
safe by default, and a real browser shows the crawler moving.

The browser tests drive Debian's headless Chromium (tests/_browser.py) and skip, saying
so, where there is none (.ci/run installs it).
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _browser import Browser, chromium_or_skip, pixels, robot_pixels
from _helpers import ScriptProcess, mujoco_or_skip, run_main, run_script, wait_until

from rlsnac.cli.render import render_main
from rlsnac.cli.train import train_main
from rlsnac.learners.registry import learner_config
from rlsnac.sims.live_view import LOOPBACK, LiveView, kinematic_qpos, pose_of
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import Job, _Unit, train
from rlsnac.training.watch import VELOCITY_WINDOW, WATCH_FPS, Watcher

#: One run per learner family and code path: the compiled kinematic loop (row learners),
#: the step-by-step MuJoCo loop in a worker pool, SB3 on a vector env and on one env.
FAMILIES = [
    ("nac", "kinematic", 2, 2000, ()),
    ("nac-robust", "kinematic", 2, 2000, ()),
    ("sga", "kinematic", 2, 2000, ()),
    ("qlearn", "kinematic", 2, 2000, ()),
    ("mbie", "kinematic", 2, 2000, ()),
    ("nac", "mujoco", 2, 40, ("--workers", "2")),
    ("ppo", "kinematic", 1, 1024, ()),
    ("a2c", "mujoco", 1, 64, ("--n-envs", "1")),
    ("dqn", "kinematic", 1, 1200, ()),
]


def _rewards(tmp: Path, name: str, algo, sim, trials, steps, extra, *watch) -> np.ndarray:
    out = tmp / name
    r = run_main(train_main, "--algo", algo, "--sim", sim, "--trials", str(trials), "--steps",
                 str(steps), "--out", str(out), "--quiet", *extra, *watch)  # fmt: skip
    assert r.returncode == 0, r.stderr
    if watch:
        assert r.stdout.startswith("watch: ") and "live at http://localhost:" in r.stdout
    return np.load(out / "rewards.npy")


@pytest.mark.parametrize("algo,sim,trials,steps,extra", FAMILIES)
def test_rewards_are_bit_identical_with_and_without_watch(tmp_path, algo, sim, trials, steps,
                                                          extra):  # fmt: skip
    if sim == "mujoco":
        mujoco_or_skip()
    plain = _rewards(tmp_path, "plain", algo, sim, trials, steps, extra)
    watched = _rewards(tmp_path, "watched", algo, sim, trials, steps, extra, "--watch",
                       "--watch-trial", str(trials - 1))  # fmt: skip
    assert np.isfinite(plain).all()
    np.testing.assert_array_equal(watched, plain)


def test_a_slowed_view_changes_no_reward(tmp_path):
    """--watch-delay runs the compiled loop one step a call and sleeps: same rewards."""
    args = ("nac", "kinematic", 3, 300, ())
    plain = _rewards(tmp_path, "plain", *args)
    t0 = time.monotonic()
    slowed = _rewards(tmp_path, "slowed", *args, "--watch", "--watch-delay", "0.01")
    assert time.monotonic() - t0 >= 300 * 0.01  # the delay was applied to each step
    np.testing.assert_array_equal(slowed, plain)


def _reference_unit(config: TrainConfig) -> _Unit:
    return _Unit(Job(config, list(range(config.trials)), None, 0, None))


@pytest.mark.parametrize("sim,steps", [("kinematic", 400), ("mujoco", 40)])
def test_the_view_follows_the_watched_trial(sim, steps):
    """Each pose drawn is the watched trial's at the step it names (stepped again here),
    not another trial's; the steps advance and the pose changes (not frozen); the text
    gives the step and the velocity over that trial's last 100 steps."""
    if sim == "mujoco":
        mujoco_or_skip()
    config = TrainConfig(sim=sim, algo="nac", trials=3, steps=steps,
                         learner=learner_config("nac"))  # fmt: skip
    watched = 1
    delay = 0.01 if sim == "kinematic" else 0.05
    with Watcher(sim, "nac", 3, steps, trial=watched, delay=delay, keep_shown=True) as w:
        w.start()
        result = train(config, workers=1, watch=w.spec)
    shown = list(w.shown)
    assert len(shown) >= 5, f"only {len(shown)} updates drawn"
    ts = [s.t for s in shown]
    assert ts == sorted(ts) and ts[-1] == steps, ts
    assert len({s.qpos.tobytes() for s in shown}) >= 4, "the view is frozen"
    ref = _reference_unit(config)
    t = 0
    for s in shown:
        ref.advance(t, s.t)  # where the steps are cut never changes a trial's numbers
        t = s.t
        poses = [pose_of(ref.sim, k) for k in range(3)]
        np.testing.assert_array_equal(s.qpos, poses[watched], err_msg=f"step {s.t}")
        assert all(not np.array_equal(s.qpos, poses[k]) for k in (0, 2)), f"step {s.t}"
        window = result.rewards[watched, max(0, s.t - VELOCITY_WINDOW) : s.t]
        assert s.velocity == pytest.approx(window.mean(), rel=1e-12, abs=1e-12)
        assert f"step {s.t:,} of {steps:,}" in s.text
        assert f"{window.mean():.3f} cm/step" in s.text


def test_at_full_speed_the_view_is_throttled_but_moves():
    """Without a delay the view gets at most `fps` updates a second, not one per step or
    per compiled chunk, yet it follows the run to its last step."""
    steps = 1_000_000
    config = TrainConfig(sim="kinematic", algo="sga", trials=2, steps=steps,
                         learner=learner_config("sga"))  # fmt: skip
    with Watcher("kinematic", "sga", 2, steps, trial=0, fps=20.0, keep_shown=True) as w:
        w.start()
        t0 = time.monotonic()
        train(config, workers=1, watch=w.spec)
        seconds = time.monotonic() - t0
    ts = [s.t for s in w.shown]
    assert len(ts) >= 3 and ts == sorted(set(ts)) and ts[-1] == steps, ts
    assert len(ts) <= 20.0 * seconds + 3, f"{len(ts)} updates in {seconds:.1f} s"


def test_kinematic_pose_is_set_on_the_mjcf():
    """The kinematic model drawn through the MJCF: body x in m, joint angles in rad, flat."""
    from rlsnac.sims.live_view import _Pose

    home, adr = _Pose.get()
    q = kinematic_qpos(home, adr, [10.0, -30.0], 12.5)
    assert q[adr["root_x"]] == 0.125 and q[adr["root_z"]] == 0 and q[adr["root_pitch"]] == 0
    np.testing.assert_allclose([q[adr["shoulder"]], q[adr["elbow"]]], np.deg2rad([10, -30]))


def _listening(port: int) -> list[str]:
    """The local addresses listening on `port` (from /proc/net/tcp and tcp6)."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                address, hexport = local.split(":")
                if state == "0A" and int(hexport, 16) == port:
                    found.append(address)
    return found


def test_the_view_listens_on_loopback_only_by_default():
    view = LiveView.start(port=0)
    try:
        assert view.host == LOOPBACK and view.url.startswith("http://localhost:")
        assert _listening(view.port) == ["0100007F"]  # 127.0.0.1, and nothing else
        with socket.create_connection((LOOPBACK, view.port), timeout=10):
            pass
    finally:
        view.close()


def test_another_address_needs_the_flag_and_warns(tmp_path):
    r = run_main(train_main, "--trials", "1", "--steps", "64", "--out", str(tmp_path / "r"),
                 "--quiet", "--watch", "--watch-host", "0.0.0.0")  # fmt: skip
    assert r.returncode == 0, r.stderr
    warning = [line for line in r.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and "every interface" in warning[0]
    assert "no authentication" in warning[0]
    assert "(every interface)" in r.stdout


@pytest.mark.parametrize(
    "flags,expected",
    [
        (("--watch", "70000"), "port 70000 is outside 1..65535"),
        (("--watch", "eighty"), "port 'eighty' is not an integer"),
        (("--watch-trial", "1"), "--watch-trial needs --watch"),
        (("--watch", "--watch-trial", "2"), "--watch-trial 2 is outside the run's trials 0..1"),
        (("--watch", "--watch-delay", "-1"), "'-1' is negative; expected a number >= 0"),
        (("--watch-host", "0.0.0.0"), "--watch-host needs --watch"),
        (("--watch", "--watch-host", "10.1.2.3"), "host '10.1.2.3' cannot be bound"),
        (("--watch", "--backend", "ray"), "--watch needs --backend local"),
    ],
)
def test_bad_watch_flags_are_one_line_errors(tmp_path, flags, expected):
    out = tmp_path / "r"
    r = run_main(train_main, "--trials", "2", "--steps", "64", "--out", str(out), *flags)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and expected in r.stderr, r.stderr
    assert not out.exists()


def test_a_port_in_use_is_a_one_line_error(tmp_path):
    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        s.listen()
        port = s.getsockname()[1]
        r = run_main(train_main, "--trials", "1", "--steps", "64", "--out",
                     str(tmp_path / "r"), "--watch", str(port))  # fmt: skip
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and f"port {port} is in use" in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()


def test_watch_refuses_in_one_line_without_the_viewer(tmp_path, monkeypatch):
    """As on a machine without mujoco.studio: the import fails."""
    monkeypatch.setitem(sys.modules, "mujoco.studio", None)
    r = run_main(train_main, "--trials", "1", "--steps", "64", "--out", str(tmp_path / "r"),
                 "--watch")  # fmt: skip
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "needs MuJoCo's web viewer" in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()


def test_render_replays_a_policy_live_then_exits(tmp_path):
    run = tmp_path / "run"
    assert run_main(train_main, "--trials", "1", "--steps", "200", "--out", str(run),
                    "--quiet").returncode == 0  # fmt: skip
    t0 = time.monotonic()
    r = run_main(render_main, "--policy", str(run), "--watch", "--steps", "10",
                 "--watch-delay", "0.05")  # fmt: skip
    assert r.returncode == 0, r.stderr
    first, summary = r.stdout.splitlines()
    assert first.startswith("watch: replay of ") and "live at http://localhost:" in first
    assert "10 steps live, travelled" in summary
    assert time.monotonic() - t0 >= 10 * 0.05
    bad = run_main(render_main, "--policy", str(run), "--watch", "--out", "x.mp4")
    assert bad.returncode == 2 and "--out does not apply" in bad.stderr


def _shot(b: Browser, what: str) -> np.ndarray:
    """A screenshot once the crawler is drawn (the page's WebAssembly takes a while)."""

    def drawn():
        img = pixels(b.screenshot())
        return [img] if robot_pixels(img).sum() > 500 else None

    return wait_until(drawn, what, timeout=180, interval=1.0)[0]


def test_a_browser_shows_the_crawler_moving_and_ctrl_c_leaves_a_resumable_run(tmp_path):
    """A watched run in its own process; headless Chromium takes two screenshots a few
    seconds apart: the crawler is in both and has moved. Closing the browser does not
    stop the run; Ctrl-C then stops it with a resumable run, whose --resume gives the
    rewards of an uninterrupted run without --watch."""
    chromium_or_skip()
    out = tmp_path / "watched"
    args = ("--trials", "2", "--steps", "4000", "--quiet")
    proc = ScriptProcess("train", *args, "--out", str(out), "--watch", "--watch-delay", "0.05",
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        line = proc.stdout.readline()
        assert line.startswith("watch: nac on kinematic, trial 0") and "127" not in line, line
        url = line.split(" live at ")[1].split()[0]
        with Browser() as b:
            b.open(url)
            first = _shot(b, "the crawler in the page")
            time.sleep(4.0)
            second = pixels(b.screenshot())
        a, c = robot_pixels(first), robot_pixels(second)
        assert a.sum() > 500 and c.sum() > 500
        rows, cols = np.nonzero(a | c)
        box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        moved = np.abs(first[box].astype(int) - second[box].astype(int)).sum(axis=-1) > 60
        assert moved.sum() > 100, f"the robot did not move ({moved.sum()} pixels changed)"
        _save_pair(first, second)
        time.sleep(1.0)
        assert proc.poll() is None, "closing the browser stopped the run"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Resume with: python scripts/train.py --resume" in err
    resumed = run_script("train", "--resume", str(out), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    reference = _rewards(tmp_path, "plain", "nac", "kinematic", 2, 4000, ())
    np.testing.assert_array_equal(np.load(out / "rewards.npy"), reference)


def test_the_reference_states_the_views_rate():
    page = (Path(__file__).resolve().parents[1] / "docs" / "reference.md").read_text()
    page = re.sub(r"<!-- /?n[^>]*-->", "", page)  # the number is a generated marker's
    assert f"at most {WATCH_FPS:g} times a second" in " ".join(page.split())  # across lines


def _save_pair(first: np.ndarray, second: np.ndarray) -> None:
    """Keeps the pair for a person to look at (RLSNAC_WATCH_SHOTS=DIR)."""
    folder = os.environ.get("RLSNAC_WATCH_SHOTS")
    if folder:
        from PIL import Image

        for name, img in (("watch-1.png", first), ("watch-2.png", second)):
            Image.fromarray(img).save(Path(folder) / name)

"""Watching one trial learn, live in a browser (`scripts/train.py --watch`).

Two halves, joined by a small shared file (a memory map, so it works whichever process
steps the watched trial: this one, a pool worker or an SB3 trial's process):

* `Feed`, in the process that steps the watched trial: after each step (or each chunk
  of the compiled kinematic loop) it keeps the trial's last 100 rewards and, at most
  `fps` times a second (every step with a delay), writes the step, that 100-step
  velocity and the pose (`rlsnac.sims.live_view.pose_of`) into the file. It only reads
  the simulator, never its random streams: the rewards are bit-identical with and
  without watching (tested per learner family). With `delay` it sleeps that long after
  each control step of its unit, and the compiled kinematic loop runs one step per call
  (where the steps are cut into calls never changes the rewards).
* `Watcher`, in the training process, starts `serve` in a process of its own: MuJoCo's
  web viewer (`rlsnac.sims.live_view`), which reads the file `fps` times a second and
  shows the pose with the trial, the step, the velocity over the last 100 steps and its
  share of the limit on file (`rlsnac.core.limits_file.known_limit`), as Berkeley CS188's
  crawler does. Its own process: the training process gets no thread (its worker pool
  still forks; the compiled loop shares no interpreter lock with the viewer).

A browser that connects, disconnects or never comes has no effect on the run: the viewer
streams the latest state and drops what nobody reads.

Layer: training.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rlsnac.core.limits_file import known_limit

#: Default: the most times a second the view is updated at full training speed.
WATCH_FPS = 20.0
#: The velocity window of the text beside the robot (CS188's "100-step avg velocity").
VELOCITY_WINDOW = 100
#: The longest qpos the shared file holds (the crawler's is 5).
_MAX_NQ = 16
# The file: [seq, steps done, velocity, rewards in the window, nq, qpos...]; seq is odd
# while the feed writes (a reader then tries again).
_HEADER = 5
_SIZE = _HEADER + _MAX_NQ


@dataclasses.dataclass(frozen=True)
class WatchSpec:
    """What a unit needs to feed the view (picklable: it goes to worker processes)."""

    trial: int
    """The watched trial."""
    path: str
    """The shared file (`Watcher` made it)."""
    delay: float = 0.0
    """Seconds to sleep after each control step of the watched trial (0: full speed)."""
    fps: float = WATCH_FPS
    steps: int = 0
    """The run's steps: the state at the last one is always shown."""


def _open(path: str, mode: str) -> np.memmap:
    return np.memmap(path, dtype=np.float64, mode=mode, shape=(_SIZE,))


class Feed:
    """The watched trial's side: `step` after each control step, `chunk` after several."""

    def __init__(self, spec: WatchSpec, index: int):
        self.index = index
        """The watched trial's row in its unit (or 0: its env in a whole-trial learner)."""
        self.delay = float(spec.delay)
        self._period = 1.0 / float(spec.fps)
        self._last = int(spec.steps)
        self._map = _open(spec.path, "r+")
        self._window = np.full(VELOCITY_WINDOW, np.nan)
        self._count = 0  # rewards seen (the window holds the last min(count, 100))
        self._next = 0.0

    def _push(self, rewards: np.ndarray) -> None:
        rewards = np.asarray(rewards, dtype=np.float64)[-VELOCITY_WINDOW:]
        n = rewards.shape[0]
        self._window = np.concatenate([self._window[n:], rewards])
        self._count += n

    def _write(self, t: int, qpos: np.ndarray) -> None:
        m = self._map
        held = min(self._count, VELOCITY_WINDOW)
        velocity = float(np.mean(self._window[-held:])) if held else np.nan
        nq = min(qpos.shape[0], _MAX_NQ)
        m[0] += 1  # odd: being written
        m[1:_HEADER] = (t, velocity, held, nq)
        m[_HEADER : _HEADER + nq] = qpos[:nq]
        m[0] += 1

    def chunk(self, t: int, rewards: np.ndarray, pose: Callable[[], np.ndarray]) -> None:
        """After steps up to `t` (exclusive) whose rewards were `rewards`; `pose()` gives
        the trial's MJCF qpos now (called only when the view is due)."""
        self._push(rewards)
        now = time.monotonic()
        if self.delay or now >= self._next or t == self._last:
            self._write(t, pose())
            self._next = now + self._period
        if self.delay:
            time.sleep(self.delay * len(rewards))

    def step(self, t: int, reward: float, pose: Callable[[], np.ndarray]) -> None:
        """After one control step: `t` steps done, its reward `reward`."""
        self.chunk(t, np.array([reward]), pose)

    def flush(self, t: int, pose: Callable[[], np.ndarray]) -> None:
        """The state at `t`, whatever the throttle (at the end of a call)."""
        self._write(t, pose())


def feed_for(spec: WatchSpec | None, trial_ids: list[int]) -> Feed | None:
    """The feed of a unit of `trial_ids`, if it holds the watched trial."""
    if spec is None or spec.trial not in trial_ids:
        return None
    return Feed(spec, trial_ids.index(spec.trial))


@dataclasses.dataclass
class Shown:
    """One view update: steps done, velocity over the last 100 steps, the qpos drawn."""

    t: int
    velocity: float
    qpos: np.ndarray
    text: str


class Watcher:
    """The view of trial `trial` of a run of `trials` x `steps` on `sim` (`start` first).

    The viewer runs in a process of its own (`serve`, started by `start`): the training
    process keeps no extra thread (so its worker pool still forks, and the compiled loop
    shares no interpreter lock with the viewer). That process ignores Ctrl-C and ends when
    this one closes it (or dies). With `keep_shown`, `shown` lists every update it drew (for
    tests: that list grows with the run)."""

    def __init__(self, sim: str, algo: str, trials: int, steps: int, trial: int = 0,
                 delay: float = 0.0, host: str = "127.0.0.1", port: int = 0,
                 fps: float = WATCH_FPS, noise: bool = True,
                 label: str | None = None, keep_shown: bool = False):  # fmt: skip
        self.sim, self.algo, self.trials, self.steps = sim, algo, trials, steps
        self.trial, self.delay, self.host, self.port, self.fps = trial, delay, host, port, fps
        self.limit = known_limit(sim, noise)
        self.label = label or f"{algo} on {sim}, trial {trial} of 0..{trials - 1}"
        self._dir = tempfile.mkdtemp(prefix="rlsnac-watch-", dir=_shm_dir())
        self.path = str(Path(self._dir) / "state.f64")
        _open(self.path, "w+").flush()
        self.spec = WatchSpec(trial, self.path, float(delay), float(fps), int(steps))
        self._proc = None
        self._keep_shown = keep_shown
        self._shown: list[Shown] | None = None
        self.url = ""

    def start(self) -> str:
        """Starts the viewer's process; returns the URL once it listens.

        Raises `rlsnac.sims.live_view.ViewUnavailable` (one line) if it cannot."""
        import json
        import subprocess
        import sys

        from rlsnac.sims.live_view import ViewUnavailable, check_available, check_host

        check_available()  # here, so that its one line needs no second process
        check_host(self.host)
        setup = {"path": self.path, "host": self.host, "port": int(self.port), "fps": self.fps,
                 "label": self.label, "steps": self.steps, "limit": self.limit,
                 "delay": self.delay, "title": f"rlsnac {self.algo}/{self.sim}",
                 "log": str(Path(self._dir) / "shown.jsonl") if self._keep_shown else None,
                 "parent": os.getpid()}  # fmt: skip
        with open(Path(self._dir) / "viewer.log", "w") as err:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "rlsnac.training.watch", json.dumps(setup)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True,
            )  # fmt: skip
        while True:  # its first "ready" or "error" line (skipping any stray line it prints)
            raw = self._proc.stdout.readline()
            line = raw.split(maxsplit=1)
            if not raw or line[:1] in (["ready"], ["error"]):
                break
        if line[:1] != ["ready"]:
            self._proc.wait()
            self._proc = None
            problem = line[1].strip() if len(line) > 1 else self._log_tail()
            raise ViewUnavailable(problem or "MuJoCo's web viewer did not start")
        self.url = line[1].strip()
        self.port = int(self.url.rstrip("/").rsplit(":", 1)[1])
        return self.url

    def _log_tail(self) -> str:
        lines = (Path(self._dir) / "viewer.log").read_text(errors="replace").splitlines()
        return lines[-1] if lines else ""

    @property
    def shown(self) -> list[Shown]:
        """The updates the viewer drew so far (all of them once closed)."""
        return self._shown if self._shown is not None else _read_shown(self._dir)

    def close(self) -> None:
        """Stops the viewer's process (after it has shown the last state fed) and removes
        the shared files (idempotent)."""
        if self._proc is not None:
            self._proc.stdin.close()  # the viewer shows the last state, then exits
            try:
                self._proc.wait(15.0)
            except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired: it must not linger
                self._proc.kill()
                self._proc.wait()
            self._proc = None
        if self._shown is None:
            self._shown = _read_shown(self._dir)
        for f in Path(self._dir).glob("*"):
            f.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            os.rmdir(self._dir)

    def __enter__(self) -> Watcher:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _shm_dir() -> str | None:
    """Memory, not disk, for the shared file where there is /dev/shm."""
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None


def _read_shown(folder: str) -> list[Shown]:
    import json

    path = Path(folder) / "shown.jsonl"
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        d = json.loads(line)
        out.append(Shown(d["t"], d["velocity"], np.array(d["qpos"]), d["text"]))
    return out


def text(setup: dict, t: int, velocity: float, held: int) -> str:
    """What CS188's crawler shows beside the robot: the trial, the step, the velocity over
    the last 100 steps and its share of the limit on file."""
    lines = [setup["label"], f"step {t:,} of {setup['steps']:,}"]
    limit = setup["limit"]
    if held == 0:
        lines.append("velocity: no step yet")
    elif not np.isfinite(velocity):
        lines.append("velocity: the trial stopped (see summary.json)")
    else:
        lines.append(f"velocity, last {held} steps: {velocity:.3f} cm/step")
        if limit:
            lines.append(f"share of the limit ({limit:.3f}): {100 * velocity / limit:.0f} %")
    if setup["delay"]:
        lines.append(f"slowed: {setup['delay']:g} s a step")
    return "\n".join(lines)


def _read(m: np.ndarray) -> tuple | None:
    """(seq, t, velocity, held, qpos) of the feed's newest state, or None (mid-write)."""
    for _ in range(100):
        seq = m[0]
        if seq % 2:
            continue
        t, velocity, held, nq = m[1:_HEADER]
        qpos = np.array(m[_HEADER : _HEADER + int(nq)])
        if m[0] == seq:
            return seq, int(t), float(velocity), int(held), qpos
    return None


def serve(setup: dict) -> int:
    """The viewer's process: starts the view, prints "ready URL" (or "error WHY"), then
    shows the feed's newest state `fps` times a second until its stdin closes."""
    import json
    import logging
    import signal
    import sys

    from rlsnac.sims.live_view import LiveView, ViewUnavailable

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run stops on Ctrl-C, then closes us
    logging.getLogger("WebServer").setLevel(logging.WARNING)
    try:
        view = LiveView.start(setup["host"], setup["port"], title=setup["title"])
    except ViewUnavailable as err:
        print(f"error {err}", flush=True)
        return 1
    print(f"ready {view.url}", flush=True)
    sys.stdout = sys.stderr  # anything the viewer prints later goes to its log
    closed = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), closed.set()), daemon=True).start()
    m = _open(setup["path"], "r")
    seen = 0.0
    view.show(None, text(setup, 0, np.nan, 0))
    with open(setup["log"] or os.devnull, "a") as log:
        while True:
            done = closed.wait(1.0 / setup["fps"])
            got = _read(m)
            if got is not None and got[0] != seen and got[4].size:
                seen, t, velocity, held, qpos = got
                line = text(setup, t, velocity, held)
                view.show(qpos, line)
                log.write(json.dumps({"t": t, "velocity": velocity, "qpos": qpos.tolist(),
                                      "text": line}) + "\n")  # fmt: skip
                log.flush()
            if done:
                break
    view.close()
    if os.getppid() != setup["parent"]:  # the run died (SIGKILL): nobody else cleans up
        import shutil

        shutil.rmtree(Path(setup["path"]).parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    import json
    import sys

    sys.exit(serve(json.loads(sys.argv[1])))

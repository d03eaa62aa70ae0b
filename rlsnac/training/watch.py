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
* `Watcher`, in the training process: MuJoCo's web viewer (`rlsnac.sims.live_view`) and a
  daemon thread that reads the file `fps` times a second and shows the pose, with the
  trial, the step, the velocity over the last 100 steps and its share of the limit on
  file (`rlsnac.core.limits_file.known_limit`), as Berkeley CS188's crawler does.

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

    `shown` keeps the last updates drawn (for tests and the curious)."""

    def __init__(self, sim: str, algo: str, trials: int, steps: int, trial: int = 0,
                 delay: float = 0.0, host: str = "127.0.0.1", port: int = 0,
                 fps: float = WATCH_FPS, noise: bool = True,
                 label: str | None = None):  # fmt: skip
        self.sim, self.algo, self.trials, self.steps = sim, algo, trials, steps
        self.trial, self.delay, self.host, self.port, self.fps = trial, delay, host, port, fps
        self.limit = known_limit(sim, noise)
        self.label = label or f"{algo} on {sim}, trial {trial} of 0..{trials - 1}"
        self.shown: list[Shown] = []
        self.view = None
        self._dir = tempfile.mkdtemp(prefix="rlsnac-watch-", dir=_shm_dir())
        self.path = str(Path(self._dir) / "state.f64")
        _open(self.path, "w+").flush()
        self.spec = WatchSpec(trial, self.path, float(delay), float(fps), int(steps))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seen = 0.0

    def start(self) -> str:
        """Starts the viewer and the thread that updates it; returns the URL."""
        from rlsnac.sims.live_view import LiveView

        self.view = LiveView.start(self.host, self.port, title=f"rlsnac {self.algo}/{self.sim}")
        self.view.show(None, self.text(0, np.nan, 0))
        self._thread = threading.Thread(target=self._run, name="rlsnac-watch", daemon=True)
        self._thread.start()
        return self.view.url

    def text(self, t: int, velocity: float, held: int) -> str:
        """What CS188's crawler shows beside the robot."""
        lines = [self.label, f"step {t:,} of {self.steps:,}"]
        if held == 0:
            lines.append("velocity: no step yet")
        elif not np.isfinite(velocity):
            lines.append("velocity: the trial stopped (see summary.json)")
        else:
            lines.append(f"velocity, last {held} steps: {velocity:.3f} cm/step")
            if self.limit:
                lines.append(
                    f"share of the limit ({self.limit:.3f}): {100 * velocity / self.limit:.0f} %"
                )
        if self.delay:
            lines.append(f"slowed: {self.delay:g} s a step")
        return "\n".join(lines)

    def _read(self, m: np.ndarray) -> tuple | None:
        for _ in range(100):
            seq = m[0]
            if seq % 2:
                continue
            t, velocity, held, nq = m[1:_HEADER]
            qpos = np.array(m[_HEADER : _HEADER + int(nq)])
            if m[0] == seq:
                return seq, int(t), float(velocity), int(held), qpos
        return None

    def _update(self, m: np.ndarray) -> None:
        """Shows the feed's newest state, if it is new."""
        got = self._read(m)
        if got is None or got[0] == self._seen or got[4].size == 0:
            return
        self._seen, t, velocity, held, qpos = got
        text = self.text(t, velocity, held)
        self.view.show(qpos, text)
        self.shown.append(Shown(t, velocity, qpos, text))
        del self.shown[:-1000]

    def _run(self) -> None:
        m = _open(self.path, "r")
        while not self._stop.wait(1.0 / self.fps):
            self._update(m)
        self._update(m)  # the last state fed (the end of the run)

    def close(self) -> None:
        """Stops the thread and the server; removes the shared file (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self.view is not None:
            self.view.close()
        for f in Path(self._dir).glob("*"):
            f.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            os.rmdir(self._dir)

    def __enter__(self) -> Watcher:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _shm_dir() -> str | None:
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None

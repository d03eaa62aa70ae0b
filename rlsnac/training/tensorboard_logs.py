"""TensorBoard logs of a run (`scripts/train.py --tensorboard DIR`), the same for every learner.

Per trial k, the folder `DIR/trial-<k>/` gets the crawler's own scalars, written from the
run's rewards when the run ends (into `events.out.tfevents.crawler`, replaced whole, so
a resumed run rewrites it instead of doubling its points):

* ``crawler/velocity``: the mean reward of the trailing `window` steps (cm per control
  step, the velocity every table of the project reports), every `every` steps;
* ``crawler/reward``: the mean reward of the last `every` steps (cm per control step).

The x axis is the trial's env steps. A trial stopped by a guard ends at its last finite
step. The Stable-Baselines3 learners also write SB3's own scalars (``train/loss``, ...)
live, into the same folder (`rlsnac.learners.sb3`). Needs the ``tensorboard`` package
(``pip install -e '.[tensorboard]'``); ``tensorboard --logdir DIR`` shows them.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from rlsnac.core.errors import UsageError

__all__ = ["CRAWLER_EVENTS", "check_log_dir", "trial_log_dir", "write_scalars"]

#: The file of a trial's crawler scalars inside its folder ("tfevents": TensorBoard reads it).
CRAWLER_EVENTS = "events.out.tfevents.crawler"


def check_log_dir(log_dir: str | os.PathLike) -> Path:
    """`log_dir` if it can hold the logs and `tensorboard` imports: else a UsageError (a
    file) or an ImportError (no package), each one line."""
    path = Path(log_dir)
    if path.exists() and not path.is_dir():
        raise UsageError(f"--tensorboard {log_dir} is a file; expected a folder for the logs")
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        raise ImportError(
            "--tensorboard needs the tensorboard package: pip install -e '.[tensorboard]'"
        ) from None
    return path


def trial_log_dir(log_dir: str | os.PathLike, trial: int) -> Path:
    """Trial `trial`'s folder of `log_dir`: one run per trial in TensorBoard's list."""
    return Path(log_dir) / f"trial-{trial}"


def write_scalars(
    rewards: np.ndarray, log_dir: str | os.PathLike, window: int = 1000, every: int = 100
) -> list[Path]:
    """Writes each trial's crawler scalars (module docstring) from `rewards` (trials, steps);
    returns the files written."""
    from tensorboard.compat.proto import event_pb2, summary_pb2
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    if window < 1 or every < 1:
        raise ValueError(f"window={window}, every={every}: both must be >= 1")
    rewards = np.asarray(rewards, dtype=np.float64)
    written = []
    wall = time.time()
    for k in range(rewards.shape[0]):
        r = rewards[k]
        bad = np.flatnonzero(~np.isfinite(r))
        n = int(bad[0]) if bad.size else r.size  # a stopped trial: its finite steps
        cum = np.concatenate([[0.0], np.cumsum(r[:n])])
        folder = trial_log_dir(log_dir, k)
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder, prefix=".crawler-") as tmp:
            writer = EventFileWriter(tmp)
            for t in range(every, n + 1, every):
                w = min(window, t)
                values = {"crawler/velocity": (cum[t] - cum[t - w]) / w,
                          "crawler/reward": (cum[t] - cum[t - every]) / every}  # fmt: skip
                summary = summary_pb2.Summary(
                    value=[
                        summary_pb2.Summary.Value(tag=tag, simple_value=float(v))
                        for tag, v in values.items()
                    ]  # fmt: skip
                )
                writer.add_event(event_pb2.Event(wall_time=wall, step=t, summary=summary))
            writer.close()
            (made,) = [p for p in Path(tmp).iterdir() if "tfevents" in p.name]
            os.replace(made, folder / CRAWLER_EVENTS)  # whole, or the old file stays
        written.append(folder / CRAWLER_EVENTS)
    return written

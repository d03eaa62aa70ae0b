"""How a run is executed (`RunOptions`): processes, backend, checkpoints, logs, live view.

`rlsnac.training.run_config.TrainConfig` says what is computed; these options say how,
and none of them changes the rewards (tested). One frozen dataclass, built once (by the
CLI, or by `train(config, **fields)`) and passed down whole: the trainer, the executors
and the run directory read its fields by name. A run directory's config.json records
the options its run was started with (`rlsnac.training.run_dir.start_run`).

Layer: training.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from rlsnac.training.watch import WatchSpec

#: Pool (or Ray) restarts after a worker died, when `max_restarts` is None (a whole-trial
#: learner is never restarted: 0).
MAX_RESTARTS = 3
#: The backends: this process or a process pool ("local"), or Ray tasks ("ray").
BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class RunOptions:
    """How `rlsnac.training.trainer.train` runs a `TrainConfig`; the rewards never depend
    on these."""

    progress: bool = False
    """Show a tqdm bar on stderr."""
    workers: int | None = None
    """Processes for MuJoCo units (None: all cores, or the Ray cluster's CPUs; 1 = in this
    process)."""
    run_dir: str | Path | None = None
    """Where checkpoints go (`<run_dir>/checkpoints/`); None = no checkpoints."""
    checkpoint_every: int = 0
    """Steps between checkpoints (0 = by `checkpoint_seconds`)."""
    checkpoint_seconds: float = 0.0
    """With checkpoint_every = 0, wall time between checkpoints (0 = only at the end or on
    a stop)."""
    resume: bool = False
    """Continue each unit from its checkpoint in `run_dir`, if there is one."""
    compiled: bool = True
    """Run kinematic units through the compiled loop of `rlsnac.training.kinematic_loop`
    (False: the step-by-step loop MuJoCo units use; same rewards bit for bit)."""
    max_restarts: int | None = None
    """How often the pool (or Ray) may restart a unit after a worker died (None:
    `MAX_RESTARTS`; a whole-trial learner (SB3) is not restarted: None means 0 and more is
    refused)."""
    backend: str = "local"
    """"local" (this process or a process pool) or "ray" (each unit a Ray task; joins
    `address` / $RAY_ADDRESS, else starts a local Ray for the run)."""
    address: str | None = None
    """The Ray cluster to join (backend "ray")."""
    tensorboard: str | Path | None = None
    """TensorBoard logs in this folder, one run per trial (None: none)."""
    watch: WatchSpec | None = None
    """Feed trial `watch.trial`'s state to a live view (`rlsnac.training.watch`; backend
    "local")."""

    def __post_init__(self):
        w, every, seconds, restarts = (
            self.workers, self.checkpoint_every, self.checkpoint_seconds, self.max_restarts
        )  # fmt: skip
        if w is not None and (isinstance(w, bool) or int(w) < 1):
            raise ValueError(f"workers={w!r} is not a positive integer")
        if isinstance(every, bool) or int(every) < 0:
            raise ValueError(f"checkpoint_every={every!r} is not an integer >= 0")
        if not float(seconds) >= 0:
            raise ValueError(f"checkpoint_seconds={seconds!r} is not a number >= 0")
        if restarts is not None and (isinstance(restarts, bool) or int(restarts) < 0):
            raise ValueError(f"max_restarts={restarts!r} is not an integer >= 0")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend={self.backend!r}; expected 'local' or 'ray'")

    def resolved(self, restartable: bool) -> RunOptions:
        """These options with `max_restarts` filled in: `MAX_RESTARTS` for a learner whose
        units can be restarted, else 0."""
        if self.max_restarts is not None:
            return self
        return dataclasses.replace(self, max_restarts=MAX_RESTARTS if restartable else 0)

    def to_dict(self) -> dict:
        """The options as JSON values (paths as strings, the live view's spec as a dict)."""
        out = dataclasses.asdict(self)
        for key in ("run_dir", "tensorboard"):
            if out[key] is not None:
                out[key] = str(out[key])
        return out

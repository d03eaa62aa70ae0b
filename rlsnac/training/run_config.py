"""The run config (`TrainConfig`): what a run computes.

Every field is validated at construction; a bad value raises
`rlsnac.core.errors.UsageError` (a ValueError) with a one-line message naming the
field, the value and what is allowed. The learners and their frozen config dataclasses
are the entries of `rlsnac.learners.registry.LEARNERS` (each config lives in its
learner's module, and is imported from there). How a run is executed is
`rlsnac.training.run_options.RunOptions`.

Layer: with the registry, above the simulators and learners.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from rlsnac.core import validation
from rlsnac.core.errors import UsageError
from rlsnac.learners.nac import NACConfig
from rlsnac.learners.registry import learner_entry
from rlsnac.sims.registry import simulator_entry


@dataclass(frozen=True)
class TrainConfig:
    """One training run: `trials` independent learners on `sim`, `steps` steps each."""

    sim: str = "kinematic"
    """Simulator, a name in `rlsnac.sims.registry.SIMULATORS` ("kinematic", "mujoco")."""
    algo: str = "nac"
    """Learner, a name in `rlsnac.learners.registry.LEARNERS`; "nac" is the paper's RLS-NAC."""
    trials: int = 10
    """Independent trials (the paper averages 10)."""
    steps: int = 20_000
    """Control steps per trial (the paper runs 20,000)."""
    seed: int = 0
    """Root seed; trial k uses SeedSequence(seed).spawn(trials)[k]."""
    noise: bool = True
    """Motor noise eps ~ U[-4, 4] deg; False sets eps = 0."""
    window: int = 1000
    """Trailing window (steps) for final_velocity (mean reward over the last `window` steps)."""
    max_abs_state: float = 1e100
    """Numerical guard: a trial whose learner state (theta, critic, P or trace) has an
    entry larger than this in magnitude, or a non-finite one, stops at that step and
    the event is recorded. With the paper's parameters |P| stays below ~1e6."""
    learner: object = field(default_factory=NACConfig)
    """The learner's hyperparameters: an instance of LEARNERS[algo].config."""

    def __post_init__(self):
        simulator_entry(self.sim)
        expected = learner_entry(self.algo).config
        validation.positive_int("trials", self.trials)
        validation.positive_int("steps", self.steps)
        validation.nonneg_int("seed", self.seed)
        validation.positive_int("window", self.window)
        validation.positive("max_abs_state", self.max_abs_state)
        if not isinstance(self.learner, expected):
            raise UsageError(
                f"learner config {type(self.learner).__name__} does not match "
                f"algo={self.algo!r}; expected {expected.__name__}"
            )
        n_envs = getattr(self.learner, "n_envs", 1)  # SB3: steps counts all envs' steps
        if self.steps % n_envs:
            lower = self.steps - self.steps % n_envs
            near = f"--steps {lower} or {lower + n_envs}" if lower else f"--steps {n_envs}"
            raise UsageError(
                f"--steps {self.steps} is not a multiple of --n-envs {n_envs} (steps counts a "
                f"trial's env steps over all its envs): use {near}, or another --n-envs"
            )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        d = dict(d)
        d["learner"] = learner_entry(d.get("algo", "nac")).config(**d.get("learner", {}))
        return cls(**d)

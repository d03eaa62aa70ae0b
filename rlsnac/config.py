"""Configuration: one frozen dataclass per learner, and one for a training run.

Every field is validated at construction; a bad value raises `ValueError`
with a one-line message naming the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

SIMS = ("kinematic", "mujoco")
ALGOS = ("nac", "sga")


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}={value!r} is not a number")
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r} is not finite; expected a finite number")
    return float(value)


def _check_range(name: str, value: float, lo: float, hi: float, lo_open: bool, hi_open: bool):
    value = _finite(name, value)
    ok_lo = value > lo if lo_open else value >= lo
    ok_hi = value < hi if hi_open else value <= hi
    if not (ok_lo and ok_hi):
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ValueError(f"{name}={value!r} is outside {interval}")


def _positive(name: str, value: float) -> None:
    _check_range(name, value, 0.0, math.inf, True, True)


def _positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name}={value!r} is not a positive integer")


@dataclass(frozen=True)
class NACConfig:
    """RLS-based natural actor-critic; defaults are the paper's (Section 3)."""

    alpha: float = 3e-4
    """Actor learning rate: theta <- theta + alpha w  (eq. 3). Must be > 0."""
    beta: float = 0.99
    """RLS forgetting factor, in (0, 1]; 1 = no forgetting."""
    gamma: float = 0.99
    """Discount rate, in (0, 1)."""
    lam: float = 0.5
    """Eligibility trace decay lambda, in [0, 1]."""
    delta: float = 10.0
    """M_0 = delta I + z_0 d_0^T initialisation constant, > 0."""
    bound: float = 100.0
    """Bound M on the magnitude of each actor parameter, > 0."""

    def __post_init__(self):
        _positive("alpha", self.alpha)
        _check_range("beta", self.beta, 0.0, 1.0, True, False)
        _check_range("gamma", self.gamma, 0.0, 1.0, True, True)
        _check_range("lam", self.lam, 0.0, 1.0, False, False)
        _positive("delta", self.delta)
        _positive("bound", self.bound)


@dataclass(frozen=True)
class SGAConfig:
    """Kimura's stochastic gradient ascent with an eligibility trace and a
    reinforcement baseline. Defaults chosen by the sweep in README.md
    ("Choosing SGA's defaults")."""

    alpha: float = 0.02
    """Learning rate alpha_s: theta <- theta + alpha_s (r_t - b_t) D_t. Must be > 0."""
    trace: float = 0.95
    """Eligibility-trace discount gamma_e in D_t = e_t + gamma_e D_{t-1}, in [0, 1)."""
    baseline_rate: float = 0.003
    """Step size rho of the baseline b_t <- b_{t-1} + rho (r_t - b_{t-1}), in (0, 1]."""
    bound: float = 100.0
    """Bound M on the magnitude of each actor parameter, > 0 (as for RLS-NAC)."""

    def __post_init__(self):
        _positive("alpha", self.alpha)
        _check_range("trace", self.trace, 0.0, 1.0, False, True)
        _check_range("baseline_rate", self.baseline_rate, 0.0, 1.0, True, False)
        _positive("bound", self.bound)


LearnerConfig = NACConfig | SGAConfig


@dataclass(frozen=True)
class TrainConfig:
    """One training run: `trials` independent learners on `sim`, `steps` steps each."""

    sim: str = "kinematic"
    """Simulator: "kinematic" (compiled geometric model) or "mujoco" (models/crawler.xml)."""
    algo: str = "nac"
    """Learner: "nac" (RLS-NAC) or "sga" (stochastic gradient ascent)."""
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
    learner: LearnerConfig = field(default_factory=NACConfig)
    """The learner's hyperparameters; its type must match `algo`."""

    def __post_init__(self):
        if self.sim not in SIMS:
            raise ValueError(f"sim={self.sim!r} is not one of {', '.join(SIMS)}")
        if self.algo not in ALGOS:
            raise ValueError(f"algo={self.algo!r} is not one of {', '.join(ALGOS)}")
        _positive_int("trials", self.trials)
        _positive_int("steps", self.steps)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} is not a non-negative integer")
        _positive_int("window", self.window)
        _positive("max_abs_state", self.max_abs_state)
        expected = NACConfig if self.algo == "nac" else SGAConfig
        if not isinstance(self.learner, expected):
            raise ValueError(
                f"learner config {type(self.learner).__name__} does not match "
                f"algo={self.algo!r}; expected {expected.__name__}"
            )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        d = dict(d)
        algo = d.get("algo", "nac")
        learner_cls = NACConfig if algo == "nac" else SGAConfig
        d["learner"] = learner_cls(**d.get("learner", {}))
        return cls(**d)


def learner_config(algo: str, **overrides) -> LearnerConfig:
    """The learner config for `algo` with the given fields changed (None = default)."""
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not one of {', '.join(ALGOS)}")
    cls = NACConfig if algo == "nac" else SGAConfig
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(k for k, v in overrides.items() if v is not None and k not in names)
    if unknown:
        raise ValueError(
            f"{', '.join(unknown)} not a parameter of {algo}; allowed: {', '.join(sorted(names))}"
        )
    return cls(**{k: v for k, v in overrides.items() if v is not None})

"""The learners and simulators by name: a new one is one module plus one line here.

    LEARNERS["nac"].config      -> NACConfig (a frozen dataclass, one docstring per field)
    LEARNERS["nac"].learner     -> RLSNAC(config, num_trials), a `rlsnac.learner.Learner`
    LEARNERS["ppo"].trial_trainer -> one whole SB3 trial (`rlsnac.baselines`, `rlsnac.wholetrial`)
    SIMULATORS["mujoco"].make_env(seed, **options) -> a dm_env.Environment
    SIMULATORS["kinematic"].make_batch(seeds, noise) -> a `rlsnac.envs.BatchSimulator`

Everything that offers a choice of learner or simulator reads it from here: the
CLI's `--algo` / `--sim` choices and its learner flags (built from the config
dataclass's fields), the run config's validation, the plots' labels and the
tests' parameters. A learner whose class is a `rlsnac.learner.RowLearner`
(row kernels of the fixed signature) runs through the compiled kinematic loop
(`rlsnac.fused`); any other `Learner` runs step by step.

Layer: above the simulators and the learners, below training.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from dataclasses import dataclass

import dm_env
import numpy as np

from rlsnac import baselines, nac, nac_robust, qlearn, sga
from rlsnac.envs import BatchSimulator, KinematicBatch, MujocoBatch
from rlsnac.errors import UsageError
from rlsnac.kinematic import KinematicEnv
from rlsnac.learner import Learner
from rlsnac.spec import as_seed_sequence


@dataclass(frozen=True)
class LearnerEntry:
    """What the rest of the package needs to know about a learner."""

    config: type
    """Its frozen config dataclass; every field has a default and a docstring."""
    learner: Callable[..., Learner]
    """learner(config, num_trials) -> N independent learners."""
    label: str
    """Its name in plots and tables."""
    description: str
    """One line for --help."""
    trial_trainer: Callable[..., dict] | None = None
    """For a learner that owns its env loop (Stable-Baselines3): trial_trainer(train_config,
    env_seed, learner_seed, stop, report) runs one whole trial (see `rlsnac.wholetrial`);
    `learner` is then unused. None: a lock-step `Learner` built by `learner`."""
    policy_actions: Callable[..., Callable] | None = None
    """policy_actions(run_dir, trial, seed, greedy=False) -> act(obs) -> directions, for the
    videos and the replays (greedy: the most likely action instead of a sample); None: the
    logistic policy theta of policy.npz (`rlsnac.rundir.load_policy`)."""

    @property
    def resumable(self) -> bool:
        """Whether `--resume` can continue it (whole-trial learners keep no checkpoints)."""
        return self.trial_trainer is None

    def fields(self) -> list[dataclasses.Field]:
        return list(dataclasses.fields(self.config))


def _mujoco_env(seed: np.random.SeedSequence, **options) -> dm_env.Environment:
    from rlsnac import crawler  # MuJoCo is imported only when asked for.

    return crawler.load(seed, **options)


def _mujoco_env_options() -> list[str]:
    from rlsnac import crawler

    return _keyword_only(crawler.load)


def _keyword_only(factory: Callable) -> list[str]:
    return [
        name
        for name, p in inspect.signature(factory).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]


@dataclass(frozen=True)
class SimulatorEntry:
    """What the rest of the package needs to know about a simulator."""

    make_env: Callable[..., dm_env.Environment]
    """make_env(seed_sequence, **options) -> one trial's dm_env environment."""
    env_options: Callable[[], list[str]]
    """The keyword options make_env accepts (for a clear error on a wrong one)."""
    make_batch: Callable[..., BatchSimulator]
    """make_batch(seeds, noise=...) -> N trials stepped together by the trainer."""
    fused: bool
    """Runs through the compiled kinematic loop `rlsnac.fused` (else step by step)."""
    description: str


LEARNERS: dict[str, LearnerEntry] = {
    "nac": LearnerEntry(nac.NACConfig, nac.RLSNAC, "RLS-NAC", "RLS-based natural actor-critic"),
    "nac-robust": LearnerEntry(
        nac_robust.RobustNACConfig,
        nac_robust.RobustNAC,
        "RLS-NAC robust",
        "RLS-NAC without wind-up, with RBF value (and policy) features and a bounded step",
        policy_actions=nac_robust.policy_actions,
    ),
    "sga": LearnerEntry(sga.SGAConfig, sga.SGA, "SGA", "Kimura's stochastic gradient ascent"),
    "qlearn": LearnerEntry(
        qlearn.QLearnConfig,
        qlearn.QLearner,
        "Q-learning",
        "tabular Q-learning over discretized joint angles",
        policy_actions=qlearn.policy_actions,
    ),
    **{
        algo: LearnerEntry(
            baselines.CONFIGS[algo],
            baselines.unavailable,
            algo.upper(),
            f"Stable-Baselines3 {algo.upper()} (needs the [baselines] extra)",
            trial_trainer=baselines.train_trial,
            policy_actions=baselines.policy_actions,
        )
        for algo in baselines.ALGOS
    },
}

SIMULATORS: dict[str, SimulatorEntry] = {
    "kinematic": SimulatorEntry(
        KinematicEnv, lambda: _keyword_only(KinematicEnv), KinematicBatch, True,
        "the paper's rule, compiled (the body slides, never lifts)",
    ),
    "mujoco": SimulatorEntry(
        _mujoco_env, _mujoco_env_options, MujocoBatch, False, "models/crawler.xml in dm_control"
    ),
}  # fmt: skip


def _lookup(table: dict, kind: str, name: str):
    if name not in table:
        raise UsageError(f"{kind}={name!r} is not one of {', '.join(table)}")
    return table[name]


def learner_entry(algo: str) -> LearnerEntry:
    """LEARNERS[algo], or a one-line UsageError naming the allowed names."""
    return _lookup(LEARNERS, "algo", algo)


def simulator_entry(sim: str) -> SimulatorEntry:
    """SIMULATORS[sim], or a one-line UsageError naming the allowed names."""
    return _lookup(SIMULATORS, "sim", sim)


def make_env(sim: str, seed: int | np.random.SeedSequence = 0, **options) -> dm_env.Environment:
    """A single-trial environment: `sim` is a name in SIMULATORS ("kinematic", "mujoco").

    Options go to the simulator's factory (`rlsnac.kinematic.KinematicEnv` or
    `rlsnac.crawler.load`), for example `noise=False`.
    """
    entry = simulator_entry(sim)
    allowed = entry.env_options()
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise UsageError(
            f"option(s) {', '.join(unknown)} not known for sim={sim!r}; "
            f"allowed: {', '.join(allowed)}"
        )
    return entry.make_env(as_seed_sequence(seed), **options)


def make_batch(sim: str, seeds: list[np.random.SeedSequence], noise: bool = True):
    """The batch simulator for `sim` with one env seed per trial."""
    return simulator_entry(sim).make_batch(seeds, noise=noise)


def learner_config(algo: str, **overrides):
    """The config of `algo` with the given fields changed (None = keep the default)."""
    entry = learner_entry(algo)
    names = {f.name for f in entry.fields()}
    unknown = sorted(k for k, v in overrides.items() if v is not None and k not in names)
    if unknown:
        raise UsageError(
            f"{', '.join(unknown)} not a parameter of {algo}; allowed: {', '.join(sorted(names))}"
        )
    return entry.config(**{k: v for k, v in overrides.items() if v is not None})

"""The learners by name: a new learner is one module plus one entry in `LEARNERS`
(docs/howto-runs.md, "Adding a learner", has a complete example; tests/test_recipes.py adds
it to a copy of the repository exactly as written there and trains it).

    LEARNERS["nac"].config        -> NACConfig (a frozen dataclass, one docstring per field)
    LEARNERS["nac"].learner       -> RLSNAC(config, num_trials), a `rlsnac.learners.base.Learner`
    LEARNERS["ppo"].trial_trainer -> one whole SB3 trial (`rlsnac.learners.sb3`)

Everything that offers a choice of learner reads it from here: the CLI's `--algo` and
its learner flags (built from the config dataclass's fields), the run config, the
compiled kernels' warm-up, the comparison, the plots' labels and the tests. A learner
whose class is a `rlsnac.learners.base.RowLearner` (row kernels of the fixed signature)
runs through the compiled kinematic loop; any other `Learner` runs step by step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from rlsnac.core.errors import UsageError
from rlsnac.learners import mbie, nac, nac_robust, qlearn, sb3, sga
from rlsnac.learners.base import Learner
from rlsnac.sims.registry import lookup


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
    env_seed, learner_seed, stop, report, checkpoint, checkpoint_every, checkpoint_seconds,
    resume) runs one whole trial, checkpointing it in its own folder (see
    `rlsnac.training.whole_trials`); `learner` is then unused. None: a lock-step `Learner`."""
    policy_actions: Callable[..., Callable] | None = None
    """policy_actions(run_dir, trial, seed, greedy=False) -> act(obs) -> directions, for the
    videos and the replays (greedy: the most likely action instead of a sample); None: the
    logistic policy theta of policy.npz (`rlsnac.training.run_dir.load_policy`)."""

    check_installed: Callable[[], None] | None = None
    """Raises ImportError, naming the extra to install, when its dependencies are missing;
    None: it needs nothing beyond the package's own dependencies."""

    @property
    def streams_rewards(self) -> bool:
        """Whether its rewards stream to the run directory as they come (a lock-step
        learner: the trainer writes them in chunks); a whole-trial learner (SB3) holds its
        trials' rewards in memory, which the up-front memory check counts."""
        return self.trial_trainer is None

    @property
    def restartable(self) -> bool:
        """Whether a unit is restarted after a worker died (`--max-restarts`): not a
        whole-trial learner's (resume the run from its checkpoints instead)."""
        return self.trial_trainer is None

    def fields(self) -> list[dataclasses.Field]:
        return list(dataclasses.fields(self.config))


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
    "mbie": LearnerEntry(
        mbie.MBIEConfig,
        mbie.MBIELearner,
        "MBIE-EB (model-based)",
        "model-based: counts on a grid of the joint angles, value iteration, MBIE-EB optimism",
        policy_actions=mbie.policy_actions,
    ),
    **{
        algo: LearnerEntry(
            sb3.CONFIGS[algo],
            sb3.unavailable,
            f"{algo.upper()} (SB3)",
            f"Stable-Baselines3 {algo.upper()} (needs the [baselines] extra)",
            trial_trainer=sb3.train_trial,
            policy_actions=sb3.policy_actions,
            check_installed=sb3.check_installed,
        )
        for algo in sb3.ALGOS
    },
    # A new learner's entry goes here, its module's import above (docs/howto-runs.md, "Adding a
    # learner"; tests/test_recipes.py adds the example there).
}


def learner_entry(algo: str) -> LearnerEntry:
    """LEARNERS[algo], or a one-line UsageError naming the allowed names."""
    return lookup(LEARNERS, "algo", algo)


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

"""PPO's timing pair: the batched defaults against one env (rows of the table in
`tools.benchmark.table`)."""

from __future__ import annotations

import importlib.util
import time

from rlsnac.training.run_config import TrainConfig

#: SB3 PPO before batching (one env; n_steps 512, minibatches of 64, learning rate 1e-3):
#: the reference of the batched defaults' timing pair.
PPO_ONE_ENV = {"n_envs": 1, "n_steps": 512, "batch_size": 64, "learning_rate": 1e-3}
#: The batched defaults' time against PPO_ONE_ENV's, at equal samples: at most this share.
PPO_BATCH_TARGET = {"kinematic": 0.35, "mujoco": 0.5}


def sb3_rows(t, quick: bool, full: bool) -> None:
    """PPO's timing pair: one trial at the package defaults (a batch of n_envs crawlers)
    against one at PPO_ONE_ENV, the same samples, one process, one after the other."""
    from rlsnac.learners.registry import learner_config
    from rlsnac.training.trainer import train

    if not sb3_installed():
        t.say("benchmark: sb3 rows skipped: stable-baselines3 is not installed "
              "(pip install -e '.[baselines]')")  # fmt: skip
        return
    from rlsnac.learners.sb3 import import_torch

    import_torch()  # once, before the clocks: neither side of a pair pays torch's import
    steps = 512 if quick else (100_000 if full else 20_000)
    sims = list(PPO_BATCH_TARGET)  # the simulators the pair has a target for
    for sim in sims[:1] if quick else sims:
        seconds = {}
        for name, kw in (("one env", PPO_ONE_ENV), ("defaults", {})):
            cfg = TrainConfig(sim=sim, algo="ppo", trials=1, steps=steps,
                              learner=learner_config("ppo", **kw))  # fmt: skip
            t.say(f"benchmark: PPO {sim}, 1 x {steps}, {name} ({t.eta()})")
            t0 = time.perf_counter()
            train(cfg, workers=1)
            seconds[name] = time.perf_counter() - t0
            c = cfg.learner
            label = f"n_envs {c.n_envs}, n_steps {c.n_steps}, batch {c.batch_size}"
            t.row(f"PPO {sim} 1x{steps}, {'defaults: ' if not kw else ''}{label}",
                  {"median": seconds[name], "min": None, "max": None, "n": 1}, "s")  # fmt: skip
        ratio, target = seconds["defaults"] / seconds["one env"], PPO_BATCH_TARGET[sim]
        t.derived(f"PPO {sim}: defaults / one env", ratio, "x", f"<= {target}", ratio <= target,
                  "same samples, one process")  # fmt: skip


def sb3_installed() -> bool:
    return importlib.util.find_spec("stable_baselines3") is not None

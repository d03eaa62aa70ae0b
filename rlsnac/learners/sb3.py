"""Stable-Baselines3's PPO, A2C and DQN as learners of the package (`--algo ppo|a2c|dqn`).

They own their env loop, so they do not step in lock-step with the trainer like a
`rlsnac.learners.base.Learner`: each trial is one whole SB3 run (`train_trial`), run by
`rlsnac.training.whole_trials` in the trainer's processes. What they share with the other
learners: the env (the Gymnasium adapter `rlsnac.sims.gym_env` over the same dm_env
simulators, Discrete(4) actions = the four direction pairs), the seeding (trial k's
env seed is `trial_seeds(seed, trials)[k][0]`, meant as the same motor-noise stream as the
other learners' trial k, but see "Note on seeds" below; SB3's own seed comes from `[k][1]`),
the reward record
(`rewards.npy` holds the online training reward of every step, as for the others),
the run directory and the summary. Each trial is one continuing episode that is
never reset (`rlsnac.sims.gym_env`), exactly `steps` env steps long (over all its envs).

Batched trials (`n_envs` > 1, `--n-envs N`). One trial is still one SB3 model, now learning
from N crawlers stepped as one batch: an SB3 `VecEnv` (`rlsnac.learners.sb3_vec`) over the
Gymnasium vector env (`rlsnac.sims.gym_vector_env`, the trainer's batch simulators), not N
processes. Seeds: trial k's env seed seeds the batch, so env j of trial k is env j of
`CrawlerVectorEnv(N, dm_seed=trial_seeds(seed, trials)[k][0])`, i.e. its noise stream is
`trial_seeds(that env seed, N)[j][0]`; SB3's seed is `[k][1]`'s as before (it does not
re-seed the batch). `steps` stays the trial's total env steps (a multiple of N: `steps / N`
vector steps), so budgets compare at equal samples, and `rewards.npy` keeps its shape
(trials, steps): entry u*N + j is env j's reward at vector step u (the concatenation, in
env-step order). So the summary's velocity (mean over the last 1,000 entries) is the mean
over the last 1,000 samples, the last 1000/N vector steps of all N envs, for any N;
a mean over the N envs per vector step would have shortened the record N-fold and made
curves of different N incomparable at equal samples. PPO/A2C's `n_steps` is per env (a
rollout is n_steps * N samples); DQN's `train_freq` counts vector steps and its target
update SB3 divides by N. A MuJoCo physics failure in any env ends the trial there (NaN
from that entry on), as with one env. n_envs 1 is the single-env trial below, unchanged
bit for bit (tested against a plain SB3 run).

Note on seeds (unchanged from before, for n_envs 1): SB3's `set_random_seed` calls
`env.seed(seed)`, so the single env's first reset re-seeds its motor noise with SB3's seed;
trial k's noise stream is therefore `make_env(sim, seed=<SB3's seed of trial k>)`, not
`[k][0]`'s stream (the other learners' trial k).

Checkpoints and resume. With a run directory, each trial checkpoints itself into
`<run>/checkpoints/unit-<k>/` (`rlsnac.learners.sb3_checkpoints`): SB3's own `save` (the
model zip: weights, optimizer state, `num_timesteps`, `_last_obs`, DQN's `_n_calls` and
epsilon), DQN's
`save_replay_buffer`, and a state file (`rlsnac.core.state_files`) with the rewards so far,
the events, the global RNG states SB3 draws from (torch: action sampling; numpy: DQN's
epsilon and the replay/minibatch sampling; Python's), the action space's generator (DQN's
random actions) and the simulator's state (the noise streams and poses). A checkpoint is
taken only at a rollout start (`BaseCallback._on_rollout_start`: after the previous update,
before the next rollout; PPO/A2C every n_steps * n_envs samples, DQN every train_freq
vector steps), the one point of SB3's loop where nothing else is in flight (PPO's rollout
buffer is empty), at the first one after every `checkpoint_every` steps (or
`checkpoint_seconds`), on a stop request (the trial runs on to the next rollout start,
<= n_steps * n_envs samples) and at the end. Resume loads the newest whole generation
(`load(..., force_reset=False)`, `load_replay_buffer`), restores the RNGs and the
simulator, and calls `learn(steps + 1 - num_timesteps, reset_num_timesteps=False)`, the
same total as the uninterrupted run (so DQN's epsilon schedule is the same): the rewards
are bit-identical to an uninterrupted run (tested for PPO, A2C, DQN, n_envs 1 and > 1,
both simulators). Not covered: a checkpoint mid-rollout (SB3 does not save PPO's rollout
buffer), a different torch build or machine on resume (torch's float kernels), and a
restart after a worker died (`--max-restarts` is refused: resume the run). DQN's
replay-buffer pickle holds the whole allocated buffer (~50 MB at buffer_size 1e6), twice
per trial (the newest two generations are kept; a finished trial's holds none).

The saved policy is SB3's own zip, one per trial, `policy-<k>.zip` in the run directory
(`PPO.load`-able) and the same bytes in policy.npz (`sb3_zip_<k>`); `policy_actions`
loads it for `scripts/render.py` (sampling the stochastic policy for PPO/A2C, greedy for
DQN, as SB3's `predict`).

Install: `pip install -e ".[baselines]"` (torch 2.13.0 CPU, stable-baselines3 2.9.2).
torch is imported only by `train_trial` and `policy_actions` (`import_torch`), and
before the trial's env exists: importing torch's compiler stack (triton, with its own
LLVM) after Mesa's llvmpipe (EGL, its own LLVM) is loaded can crash with SIGSEGV;
`import_torch` also makes triton unimportable in the process, so the order does not
matter either (docs/design.md, "torch and GL").

Layer: learners (imports the simulators' Gymnasium env and the base).
"""

from __future__ import annotations

import io
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from rlsnac.core import validation
from rlsnac.sims.registry import simulator_entry

#: What SB3 calls each algorithm here.
ALGOS = ("ppo", "a2c", "dqn")


@dataclass(frozen=True)
class SB3Config:
    """The fields every SB3 learner's config has; each algorithm's config adds its own."""

    learning_rate: float = 1e-3
    """Adam learning rate of the SB3 learners (PPO, A2C, DQN). Must be > 0."""
    gamma: float = 0.99
    """Discount factor, in [0, 1]."""
    hidden: int = 64
    """Units in each of the two hidden layers of the SB3 networks."""
    n_envs: int = 1
    """Crawlers one SB3 model learns from at once, stepped as one batch (an SB3 VecEnv over
    `rlsnac.sims.gym_vector_env`); `steps` stays the trial's total env steps, so it must be a
    multiple of n_envs. 1: one env (PPO and A2C default to 16, DQN to 4). PPO/A2C's
    n_steps is per env."""

    def __post_init__(self):
        validation.positive("learning_rate", self.learning_rate)
        validation.in_range("gamma", self.gamma, 0.0, 1.0, False, False)
        validation.positive_int("hidden", self.hidden)
        validation.positive_int("n_envs", self.n_envs)


@dataclass(frozen=True)
class PPOConfig(SB3Config):
    """SB3 PPO with an MLP policy over the Gymnasium env; n_envs, n_steps, batch_size,
    learning_rate and gae_lambda from the sweeps in docs/comparison.md (16 crawlers of one
    batch, rollouts of 32 x 16 = 512 samples, minibatches of 256), the rest SB3's defaults
    (SB3's own: learning_rate 3e-4, n_steps 2048, batch_size 64, n_epochs 10, gae_lambda
    0.95, clip_range 0.2)."""

    learning_rate: float = 2e-3  # the base's docstring
    n_envs: int = 16  # the base's docstring
    n_steps: int = 32
    """Env steps per rollout (PPO, A2C) before each update, per env."""
    batch_size: int = 256
    """Minibatch size of each gradient step (PPO, DQN)."""
    n_epochs: int = 10
    """PPO: passes over each rollout."""
    gae_lambda: float = 0.9
    """GAE lambda of the advantage estimate (PPO, A2C), in [0, 1]."""
    clip_range: float = 0.2
    """PPO: clip range of the probability ratio, > 0."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient (PPO, A2C), >= 0."""

    def __post_init__(self):
        super().__post_init__()
        validation.positive_int("n_steps", self.n_steps)
        validation.positive_int("batch_size", self.batch_size)
        validation.positive_int("n_epochs", self.n_epochs)
        validation.in_range("gae_lambda", self.gae_lambda, 0.0, 1.0, False, False)
        validation.positive("clip_range", self.clip_range)
        validation.in_range("ent_coef", self.ent_coef, 0.0, float("inf"), False, True)
        if self.n_steps < 2:
            raise validation.UsageError(f"n_steps={self.n_steps} is less than 2 (PPO normalizes)")


@dataclass(frozen=True)
class A2CConfig(SB3Config):
    """SB3 A2C with an MLP policy; n_envs, n_steps and learning_rate from the sweeps in
    docs/comparison.md (16 crawlers of one batch, rollouts of 32 x 16 samples; SB3's
    defaults: learning_rate 7e-4, n_steps 5, gae_lambda 1)."""

    learning_rate: float = 3e-3  # the base's docstring
    n_envs: int = 16  # the base's docstring
    n_steps: int = 32
    """Env steps per rollout (PPO, A2C) before each update, per env."""
    gae_lambda: float = 1.0
    """GAE lambda of the advantage estimate (PPO, A2C), in [0, 1]."""
    ent_coef: float = 0.0
    """Entropy bonus coefficient (PPO, A2C), >= 0."""

    def __post_init__(self):
        super().__post_init__()
        validation.positive_int("n_steps", self.n_steps)
        validation.in_range("gae_lambda", self.gae_lambda, 0.0, 1.0, False, False)
        validation.in_range("ent_coef", self.ent_coef, 0.0, float("inf"), False, True)


@dataclass(frozen=True)
class DQNConfig(SB3Config):
    """SB3 DQN with an MLP Q-network; learning_rate, learning_starts,
    target_update_interval, n_envs and train_freq from the sweeps in docs/comparison.md (4
    crawlers of one batch, a gradient step after every vector step; SB3's defaults:
    learning_rate 1e-4, learning_starts 100, batch_size 32, train_freq 4,
    target_update_interval 10000, exploration_fraction 0.1, exploration_final_eps 0.05,
    buffer 1e6)."""

    learning_rate: float = 5e-4  # the base's docstring; DQN's own default
    n_envs: int = 4  # the base's docstring
    batch_size: int = 32
    """Minibatch size of each gradient step (PPO, DQN)."""
    learning_starts: int = 1000
    """DQN: env steps before the first gradient step."""
    train_freq: int = 1
    """DQN: vector steps (of all n_envs envs at once) between gradient steps."""
    target_update_interval: int = 1000
    """DQN: env steps between target-network updates (SB3 counts them over all envs)."""
    exploration_fraction: float = 0.1
    """DQN: share of the run over which epsilon decays from 1 to its final value, (0, 1]."""
    exploration_final_eps: float = 0.05
    """DQN: final epsilon of the epsilon-greedy exploration, in [0, 1]."""
    buffer_size: int = 1_000_000
    """DQN: replay buffer size (transitions)."""

    def __post_init__(self):
        super().__post_init__()
        validation.positive_int("batch_size", self.batch_size)
        validation.nonneg_int("learning_starts", self.learning_starts)
        validation.positive_int("train_freq", self.train_freq)
        validation.positive_int("target_update_interval", self.target_update_interval)
        validation.in_range(
            "exploration_fraction", self.exploration_fraction, 0.0, 1.0, True, False
        )
        validation.in_range("exploration_final_eps", self.exploration_final_eps, 0, 1, False, False)
        validation.positive_int("buffer_size", self.buffer_size)


CONFIGS = {"ppo": PPOConfig, "a2c": A2CConfig, "dqn": DQNConfig}


def unavailable(config, num_trials):
    """The registry's `learner` slot: SB3 learners are not lock-step learners."""
    raise TypeError(
        f"{type(config).__name__} is a whole-trial learner: train it through "
        "rlsnac.training.trainer.train (rlsnac.training.whole_trials), not step by step"
    )


def check_installed() -> None:
    """ImportError (saying how to install them) unless torch and SB3 are installed;
    imports neither."""
    import importlib.util

    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(
            f"--algo ppo/a2c/dqn need {' and '.join(missing)}; "
            'install them with: pip install -e ".[baselines]"'
        )


def import_torch():
    """torch and stable_baselines3, imported first (see the module docstring), or an
    ImportError saying how to install them.

    Immunity to the GL/LLVM crash, whatever torch build is installed: torch's compiler
    stack (dynamo, inductor, and through them triton with its own LLVM) is loaded lazily,
    by the first optimizer step. Here triton is made unimportable for this process
    (`sys.modules["triton"] = None`: torch then sees no triton; SB3 trains on the CPU and
    never compiles), dynamo is disabled, and one tiny Adam step loads the rest of the
    stack now, before this process builds any GL/MuJoCo state.
    """
    os.environ.setdefault("TORCHDYNAMO_DISABLE", "1")
    sys.modules.setdefault("triton", None)  # type: ignore[arg-type]
    try:
        import stable_baselines3
        import torch
    except ImportError as err:
        raise ImportError(
            f"--algo ppo/a2c/dqn need Stable-Baselines3 ({err}); "
            'install them with: pip install -e ".[baselines]"'
        ) from None
    torch.set_num_threads(1)  # trials are the parallelism; one thread is also deterministic
    layer = torch.nn.Linear(1, 1)
    opt = torch.optim.Adam(layer.parameters())
    layer(torch.ones(1)).sum().backward()
    opt.step()  # loads the optimizer's lazily imported compiler stack (see above)
    return torch, stable_baselines3


def _algo_name(config) -> str:
    for name, cls in CONFIGS.items():
        if isinstance(config, cls):
            return name
    raise ValueError(f"{type(config).__name__} is not an SB3 learner config")


def sb3_kwargs(config) -> dict:
    """The SB3 constructor arguments of a config (everything but `hidden` and `n_envs`;
    PPO's batch_size at most its rollout, n_steps * n_envs: the same batches)."""
    kw = asdict(config)
    hidden = kw.pop("hidden")
    n_envs = kw.pop("n_envs")
    kw["policy_kwargs"] = {"net_arch": [hidden, hidden]}
    if isinstance(config, PPOConfig):
        # A minibatch larger than the rollout (n_steps * n_envs, e.g. 32 x 4 = 128 < 256) is
        # the whole rollout: SB3 takes one permutation of it and yields one batch either way,
        # so clamping changes no number, and keeps SB3's truncated-minibatch UserWarning
        # (meant for a batch that does not divide the rollout) from firing on every trial.
        kw["batch_size"] = min(kw["batch_size"], kw["n_steps"] * n_envs)
    return kw


ZOO_ENV_ID = "rlsnac/Crawler-v0"  # rlsnac.sims.gym_env.ENV_ID (a test checks they agree)


def zoo_hyperparams(
    config, sim: str, steps: int, noise: bool = True, sim_kwarg: bool = True
) -> dict:
    """RL Zoo 3's hyperparameters of one run of `config` (the translation of our fields to
    Zoo's names, in one place): SB3's constructor arguments (`sb3_kwargs`), `policy`,
    `policy_kwargs` as the string Zoo evaluates, `n_envs`, `n_timesteps` (= steps, env
    steps over all envs, as ours) and `env_kwargs` (the motor noise, and the simulator
    unless `sim_kwarg` is False: the per-simulator ids name it themselves)."""
    kw = sb3_kwargs(config)
    net = kw.pop("policy_kwargs")["net_arch"]
    env_kwargs = {"sim": sim, "noise": bool(noise)} if sim_kwarg else {"noise": bool(noise)}
    return {
        "policy": "MlpPolicy",
        "n_timesteps": int(steps),
        "n_envs": int(config.n_envs),
        "env_kwargs": env_kwargs,
        "policy_kwargs": f"dict(net_arch={list(net)!r})",
        **kw,
    }


class _Stop(Exception):
    """Raised inside SB3's loop to end a trial (physics failure)."""


def _int_seed(seed: np.random.SeedSequence) -> int:
    return int(seed.generate_state(1, np.uint32)[0])


def train_trial(
    train_config,
    env_seed: np.random.SeedSequence,
    learner_seed: np.random.SeedSequence,
    stop=None,
    report: Callable[[int], None] | None = None,
    checkpoint: str | None = None,
    checkpoint_every: int = 0,
    checkpoint_seconds: float = 0.0,
    resume: bool = False,
    tensorboard: str | None = None,
    on_step: Callable[[int, float, object], None] | None = None,
) -> dict:
    """One trial: SB3 learns on one continuing episode of exactly `steps` env steps, from
    one env (n_envs 1) or from n_envs envs stepped as one batch (`steps` / n_envs steps of
    each; module docstring, "Batched trials").

    `checkpoint`: the trial's checkpoint folder (None: none), written at the first rollout
    start after every `checkpoint_every` env steps (or, when that is 0, `checkpoint_seconds`
    of wall time), on a stop request, and at the end; `resume` continues from the newest
    one there, bit for bit (module docstring, "Checkpoints and resume").
    `tensorboard`: a folder for SB3's own TensorBoard log of the trial (its logger's
    scalars, live; the rewards are the same with or without it).
    `on_step(t, reward, sim)`: called after each env step (each vector step) with the env
    steps done, the reward of env 0 and its simulator (a dm_env or a batch simulator), for
    a live view; it must only read them.

    Returns {"rewards" (steps,) with NaN after a failure, "policy" {name: uint8 array},
    "events", "t" (env steps done), "interrupted", "resumed_from" (env step)}.
    """
    torch, sb3 = import_torch()  # before the env: no GL/MuJoCo state exists yet
    from stable_baselines3.common.callbacks import BaseCallback

    name = _algo_name(train_config.learner)
    steps = int(train_config.steps)
    n_envs = int(train_config.learner.n_envs)  # TrainConfig checked that it divides steps
    rewards = np.full(steps, np.nan)
    events: list[dict] = []
    state = {"t": 0, "interrupted": False}

    if n_envs == 1:
        from rlsnac.sims.gym_env import CrawlerGymEnv

        env = CrawlerGymEnv(train_config.sim, noise=train_config.noise, dm_seed=env_seed)
        failure = simulator_entry(train_config.sim).failures()
        step_env = env.step

        def recording_step(action):
            t = state["t"]
            try:
                out = step_env(action)
            except failure as err:
                events.append({"trial": None, "step": t, "what": "physics", "message": str(err)})
                raise _Stop from err
            if t < steps:
                rewards[t] = out[1]
            state["t"] = t + 1
            if on_step is not None:
                on_step(t + 1, float(out[1]), env.dm_env)
            return out

        env.step = recording_step
    else:
        from rlsnac.learners.sb3_vec import BatchFailure, CrawlerSB3VecEnv
        from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

        env = CrawlerSB3VecEnv(
            # One thread: the trainer's worker processes already fill the cores.
            CrawlerVectorEnv(
                n_envs, train_config.sim, noise=train_config.noise, num_threads=1, dm_seed=env_seed
            )  # fmt: skip
        )
        step_wait = env.step_wait

        def recording_step_wait():
            t = state["t"]
            try:
                out = step_wait()
            except BatchFailure as err:
                events.append({"trial": None, "step": t + err.index, "what": "physics",
                               "message": f"env {err.index} of {n_envs}: {err}"})  # fmt: skip
                raise _Stop from err
            # Env-step order: vector step u's N rewards are entries u*N .. u*N + N-1.
            rewards[t : t + n_envs] = env.last_rewards[: max(0, min(n_envs, steps - t))]
            state["t"] = t + n_envs
            if on_step is not None:
                on_step(t + n_envs, float(env.last_rewards[0]), env.venv.batch)
            return out

        env.step_wait = recording_step_wait

    from rlsnac.learners.sb3_checkpoints import Checkpoints, env_state, load, rng_state

    ck = Checkpoints(checkpoint, name) if checkpoint else None
    saved = ck.newest() if (ck is not None and resume) else None
    if saved is not None and saved["state"]["done"]:  # the trial had finished: its result
        st = saved["state"]
        env.close()
        return {"rewards": np.asarray(st["rewards"], dtype=np.float64),
                "policy": np.frombuffer(saved["zip"], dtype=np.uint8).copy(),
                "events": list(st["events"]), "t": int(st["t"]), "interrupted": False,
                "resumed_from": int(st["t"])}  # fmt: skip
    poll = {"next": 64}
    timing = {"last_t": 0, "last_time": time.monotonic()}

    def save_checkpoint(model, done: bool) -> None:
        t = state["t"]
        ck.save(t, model, {
            "version": 1, "t": t, "done": done, "rewards": rewards[: min(t, steps)].copy(),
            "events": events, **({} if done else rng_state(torch, model)),
            "env": {} if done else env_state(env, train_config.sim, n_envs),
        })  # fmt: skip
        timing["last_t"], timing["last_time"] = t, time.monotonic()

    class Progress(BaseCallback):
        def _on_rollout_start(self) -> None:
            # After the previous update, before the next rollout: the one point of SB3's
            # loop from which a saved model, RNGs and env continue bit for bit.
            if ck is None or state["t"] == 0:
                return
            if state["interrupted"]:
                save_checkpoint(self.model, done=False)
                raise _Stop
            due = (checkpoint_every and state["t"] - timing["last_t"] >= checkpoint_every) or (
                not checkpoint_every
                and checkpoint_seconds
                and time.monotonic() - timing["last_time"] >= checkpoint_seconds
            )
            if due:
                save_checkpoint(self.model, done=False)

        def _on_step(self) -> bool:
            t = state["t"]
            if t >= poll["next"]:
                poll["next"] = (t // 64 + 1) * 64
                if report is not None:
                    report(t)
                if stop is not None and stop.is_set() and not state["interrupted"]:
                    state["interrupted"] = True
                    if ck is None:
                        return False  # no checkpoints: stop now
            return t < steps  # with checkpoints, a stop waits for the rollout's end

    cls = {"ppo": sb3.PPO, "a2c": sb3.A2C, "dqn": sb3.DQN}[name]
    if saved is None:
        seed = _int_seed(learner_seed)
        model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                    **sb3_kwargs(train_config.learner))  # fmt: skip
        total, fresh = steps + 1, True
    else:
        model, venv = load(cls, saved, env, n_envs, train_config.sim, torch)
        st = saved["state"]
        state["t"] = int(st["t"])
        rewards[: state["t"]] = st["rewards"]
        events.extend(st["events"])
        poll["next"] = (state["t"] // 64 + 1) * 64
        timing["last_t"] = state["t"]
        # learn() adds num_timesteps to total_timesteps: the same total, so the same
        # schedules (DQN's epsilon) as the uninterrupted run.
        total, fresh = steps + 1 - model.num_timesteps, False
    from stable_baselines3.common.logger import Logger, configure

    # Without a logger of its own, SB3's learn() makes an empty /tmp/SB3-<time> folder.
    model.set_logger(configure(tensorboard, ["tensorboard"]) if tensorboard is not None
                     else Logger(folder=None, output_formats=[]))  # fmt: skip
    resumed_from = state["t"]
    # SB3 resets the env once at the start of learn(); the trial's single episode starts here.
    try:
        model.learn(total_timesteps=total, callback=Progress(), progress_bar=False,
                    reset_num_timesteps=fresh)  # fmt: skip
    except _Stop:
        pass
    if report is not None:
        report(state["t"])
    if state["t"] >= steps:
        state["interrupted"] = False  # the stop came after the last rollout had started
    if ck is not None and not state["interrupted"]:
        save_checkpoint(model, done=True)
    buf = io.BytesIO()
    model.save(buf)
    env.close()
    return {
        "rewards": rewards,
        "policy": np.frombuffer(buf.getvalue(), dtype=np.uint8).copy(),
        "events": events,
        "t": min(state["t"], steps),
        "interrupted": state["interrupted"],
        "resumed_from": resumed_from,
    }


def policy_actions(
    run_dir, trial: int, seed: int = 0, greedy: bool = False
) -> Callable[[np.ndarray], np.ndarray]:
    """act(obs (2,)) -> turn directions (2,), from trial `trial`'s saved SB3 model: sampled
    as trained (PPO, A2C), or its most likely action for `greedy` (and always for DQN,
    whose policy is the greedy one; its epsilon is training's)."""
    torch, sb3 = import_torch()
    from pathlib import Path

    from rlsnac.sims.gym_env import directions_of

    path = Path(run_dir) / "policy.npz"
    with np.load(path) as f:
        algo, key = str(f["algo"]), f"sb3_zip_{trial}"
        if key not in f:
            n = sum(k.startswith("sb3_zip_") for k in f.files)
            raise ValueError(f"trial={trial} is outside 0..{n - 1} for {path}")
        data = f[key].tobytes()
    cls = {"ppo": sb3.PPO, "a2c": sb3.A2C, "dqn": sb3.DQN}[algo]
    model = cls.load(io.BytesIO(data), device="cpu")
    torch.manual_seed(seed)
    deterministic = greedy or algo == "dqn"

    def act(obs: np.ndarray) -> np.ndarray:
        a, _ = model.predict(np.asarray(obs, dtype=np.float64), deterministic=deterministic)
        return directions_of(int(a))

    return act

"""The checkpoints of one SB3 trial (`rlsnac.learners.sb3`, "Checkpoints and resume").

A generation t in the trial's folder: `sb3-<t>.zip` (SB3's `model.save`),
`sb3-<t>-replay.pkl` (DQN's `save_replay_buffer`; not in a finished trial's) and
`sb3-<t>.npz` (the rest, `rlsnac.core.state_files`: rewards so far, events, RNG states,
the simulator's state), written in that order, each atomically: the .npz marks a whole
generation. The newest two are kept; `Checkpoints.newest` skips one that does not read.

Layer: learners (SB3 and torch are imported by the caller first).
"""

from __future__ import annotations

import io
import os
import random

import numpy as np

from rlsnac.sims.registry import simulator_entry


def rng_state(torch, model) -> dict:
    """The global RNGs SB3 draws from (torch: action sampling; numpy: DQN's epsilon and the
    replay/minibatch sampling; Python's) and the action space's (DQN's random actions)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002 (SB3's own)
    return {
        "torch_rng": torch.get_rng_state().numpy().copy(),
        "np_random": [str(name), np.asarray(keys).copy(), int(pos), int(has_gauss), float(cached)],
        "py_random": random.getstate(),
        "space_rng": model.action_space.np_random.bit_generator.state,
    }


def env_state(env, sim: str, n_envs: int) -> dict:
    """Every bit of the trial's simulator state: the batch's, or the one env's (its
    `SimulatorEntry.env_state_holder`)."""
    if n_envs > 1:
        return env.get_state()  # the batch simulator's
    return _state_holder(env, sim).get_state()


def _state_holder(env, sim: str):
    """The object with get_state()/set_state() of the single Gymnasium env `env` of `sim`;
    a one-line TypeError if it has none (a recipe simulator's env must offer them)."""
    holder = simulator_entry(sim).env_state_holder(env.dm_env)
    if not (hasattr(holder, "get_state") and hasattr(holder, "set_state")):
        raise TypeError(
            f"sim={sim!r}: its env has no get_state()/set_state(), which the SB3 learners' "
            'checkpoints need (docs/howto-runs.md, "Adding a simulator")'
        )
    return holder


def load(cls, saved: dict, env, n_envs: int, sim: str, torch):
    """The model of a checkpoint on a fresh `env`, with the RNGs and the env as they were."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = env if n_envs > 1 else DummyVecEnv([lambda: Monitor(env)])  # as SB3 wraps it
    model = cls.load(io.BytesIO(saved["zip"]), env=venv, device="cpu", force_reset=False)
    if saved["replay"] is not None:
        model.load_replay_buffer(io.BytesIO(saved["replay"]))
    venv.reset()  # the wrappers' bookkeeping; the simulator's state is set next
    st = saved["state"]
    if n_envs > 1:
        env.set_state(st["env"])
    else:
        _state_holder(env, sim).set_state(st["env"])
    torch.set_rng_state(torch.from_numpy(np.asarray(st["torch_rng"], dtype=np.uint8)))
    name, keys, pos, has_gauss, cached = st["np_random"]
    keys = np.asarray(keys, dtype=np.uint32)
    np.random.set_state((name, keys, pos, has_gauss, cached))  # noqa: NPY002 (SB3's own)
    random.setstate(_tuples(st["py_random"]))
    model.action_space.np_random.bit_generator.state = st["space_rng"]
    return model, venv


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


class Checkpoints:
    """A trial's SB3 checkpoints in one folder: generation t is `sb3-<t>.zip` (SB3's
    `save`), `sb3-<t>-replay.pkl` (DQN: SB3's `save_replay_buffer`, a pickle) and
    `sb3-<t>.npz` (the rest, `rlsnac.core.state_files`: no pickle), written in that order,
    each atomically, so the .npz marks a whole generation; the newest two are kept."""

    KEEP = 2

    def __init__(self, folder: str, algo: str):
        self.folder, self.replay = folder, algo == "dqn"

    def _path(self, t: int, suffix: str) -> str:
        return os.path.join(self.folder, f"sb3-{t:012d}{suffix}")

    def save(self, t: int, model, tree: dict) -> None:
        """Generation t; a finished trial's (tree["done"]) holds no replay buffer."""
        from rlsnac.core.atomic_files import write_bytes_atomic
        from rlsnac.core.state_files import write_state

        os.makedirs(self.folder, exist_ok=True)
        buf = io.BytesIO()
        model.save(buf)
        write_bytes_atomic(self._path(t, ".zip"), buf.getvalue())
        if self.replay and not tree["done"]:
            rb = io.BytesIO()
            model.save_replay_buffer(rb)
            write_bytes_atomic(self._path(t, "-replay.pkl"), rb.getvalue())
        write_state(self._path(t, ".npz"), tree, fsync=True)
        for old in self._steps()[: -self.KEEP]:
            for suffix in (".npz", ".zip", "-replay.pkl"):
                try:
                    os.unlink(self._path(old, suffix))
                except FileNotFoundError:
                    pass

    def _steps(self) -> list[int]:
        if not os.path.isdir(self.folder):
            return []
        names = [f for f in os.listdir(self.folder) if f.startswith("sb3-") and f.endswith(".npz")]
        return sorted(int(f[4:-4]) for f in names if f[4:-4].isdigit())

    def newest(self) -> dict | None:
        """The newest generation that reads whole: {"state", "zip", "replay"}; None: none."""
        from rlsnac.core.state_files import StateFileError, read_state

        for t in reversed(self._steps()):
            try:
                tree = read_state(self._path(t, ".npz"))
                with open(self._path(t, ".zip"), "rb") as f:
                    data = f.read()
                replay = None
                if self.replay and not tree["done"]:
                    with open(self._path(t, "-replay.pkl"), "rb") as f:
                        replay = f.read()
            except (StateFileError, OSError, KeyError):
                continue
            return {"state": tree, "zip": data, "replay": replay}
        return None

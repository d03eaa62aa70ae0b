"""Explicit randomness: one seed in, `np.random.SeedSequence` children out.

There is no global RNG anywhere in the package. A run's seed is split as

    root = SeedSequence(seed)
    trial_k = root.spawn(n_trials)[k]
    env_k, policy_k = trial_k.spawn(2)

so trial k sees the same numbers whatever the number of trials or workers.
"""

from __future__ import annotations

import numpy as np

from rlsnac.core.robot import as_seed_sequence

#: Steps drawn per refill of a `BlockUniform`. Drawing blocks instead of one
#: value a step is a speed measure only: PCG64 uses one 64-bit word per double,
#: so a block is exactly the concatenation of single draws (tested).
BLOCK = 1024


def trial_seeds(
    seed: int | np.random.SeedSequence, n_trials: int
) -> list[tuple[np.random.SeedSequence, np.random.SeedSequence]]:
    """(env, policy) seed sequences for each of `n_trials` trials."""
    root = as_seed_sequence(seed)
    # A fresh SeedSequence with the same entropy and spawn key, so that calling
    # this twice gives the same children (spawn() on `root` itself is stateful).
    root = np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key)
    out = []
    for trial in root.spawn(n_trials):
        env_ss, policy_ss = trial.spawn(2)
        out.append((env_ss, policy_ss))
    return out


class BlockUniform:
    """U[0, 1) draws of shape `shape` per step for N independent generators.

    `next()` returns an (N, *shape) array whose row k comes from generator k
    only, so a batch of N rows equals N single-row streams bit for bit.
    """

    def __init__(self, seeds: list[np.random.SeedSequence], shape: tuple[int, ...]):
        self._gens = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
        self._shape = tuple(shape)
        self._buf = np.empty((len(seeds), 0) + self._shape)
        self._i = 0

    def _refill(self) -> None:
        self._buf = np.stack([g.random((BLOCK,) + self._shape) for g in self._gens])
        self._i = 0

    def next(self) -> np.ndarray:
        if self._i >= self._buf.shape[1]:
            self._refill()
        out = self._buf[:, self._i]
        self._i += 1
        return out

    def take(self, m: int) -> np.ndarray:
        """The next m draws at once, (N, m, *shape): equal to stacking m `next()` calls."""
        out = np.empty((len(self._gens), m) + self._shape)
        filled = 0
        while filled < m:
            if self._i >= self._buf.shape[1]:
                self._refill()
            c = min(m - filled, self._buf.shape[1] - self._i)
            out[:, filled : filled + c] = self._buf[:, self._i : self._i + c]
            self._i += c
            filled += c
        return out

    def get_state(self) -> dict:
        """Everything needed to continue the stream exactly."""
        return {
            "gens": [g.bit_generator.state for g in self._gens],
            "buf": self._buf.copy(),
            "i": self._i,
        }

    def set_state(self, state: dict) -> None:
        if len(state["gens"]) != len(self._gens):
            raise ValueError(
                f"state holds {len(state['gens'])} generators; this stream has {len(self._gens)}"
            )
        for g, s in zip(self._gens, state["gens"], strict=True):
            g.bit_generator.state = s
        self._buf = np.array(state["buf"], dtype=np.float64)
        self._i = int(state["i"])

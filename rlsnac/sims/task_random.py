"""dm_control's randomness convention for a task that draws ahead in blocks.

A dm_control `Task` keeps its randomness in ``task.random`` (the attribute ``task._random``,
a `numpy.random.RandomState`), and converters (shimmy-style Gymnasium wrappers) re-seed a
task on ``reset(seed=s)`` by assigning ``task._random = np.random.RandomState(s)`` or by
calling ``task.random.seed(s)``. A task that draws its numbers in blocks ahead of use would
then go on with numbers of the old stream. `BlockDrawnRandom` makes both deterministic:

* assigning ``task._random`` or ``task.random`` (both go through properties here) drops the
  queued draws at once, so the next draw comes from the new generator;
* an in-place re-seed cannot be seen when it happens; `flush_if_reseeded` (call it where an
  episode starts, before anything is drawn) compares the generator with its state right
  after the last block was drawn, and drops the queued draws if anything changed it.

Layer: simulators (imports numpy only).
"""

from __future__ import annotations

import numpy as np


class BlockDrawnRandom:
    """Mixin for a dm_control Task (list it before `base.Task`): the `random` convention.

    The task implements `_drop_queued()` (forget the draws made ahead) and calls
    `_mark_drawn()` right after drawing a block from ``self._random``.
    """

    _rng: np.random.RandomState
    _drawn_from: tuple | None = None

    @property
    def _random(self) -> np.random.RandomState:
        return self._rng

    @_random.setter
    def _random(self, random: np.random.RandomState) -> None:
        if not isinstance(random, np.random.RandomState):
            raise ValueError(f"random must be a numpy RandomState, got {type(random).__name__}")
        self._rng = random
        self._flush_turns()

    @property
    def random(self) -> np.random.RandomState:
        """The task's `numpy.random.RandomState` (dm_control's convention).

        Assigning a new one makes the next draw come from it (the queued draws are dropped).
        """
        return self._rng

    @random.setter
    def random(self, random: np.random.RandomState) -> None:
        self._random = random

    def _drop_queued(self) -> None:
        raise NotImplementedError

    def _flush_turns(self) -> None:
        """Drops the draws made ahead (the next use draws a new block)."""
        self._drop_queued()
        self._drawn_from = None

    def _mark_drawn(self, queued: bool = True) -> None:
        """Records the generator and its exact state after a block was drawn (`queued`
        False: nothing is queued, e.g. after restoring a state without draws ahead)."""
        self._drawn_from = (self._rng, self._rng.get_state(legacy=False)) if queued else None

    def _stream_untouched(self) -> bool:
        """Whether the generator is the one the queued draws came from, in the state their
        draw left it in (nothing re-seeded, replaced or drew from it since)."""
        mark = self._drawn_from
        if mark is None:
            return True  # nothing queued
        return mark[0] is self._rng and same_state(mark[1], self._rng.get_state(legacy=False))

    def flush_if_reseeded(self) -> None:
        """Drops the queued draws if the generator was re-seeded in place (or drawn from)."""
        if not self._stream_untouched():
            self._flush_turns()


def same_state(a: object, b: object) -> bool:
    """Equality of two bit-generator states (nested dicts of ints, strings and arrays)."""
    if isinstance(a, dict):
        return (
            isinstance(b, dict) and a.keys() == b.keys() and all(same_state(a[k], b[k]) for k in a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    return type(a) is type(b) and a == b

"""Open-loop action cycles (gaits): enumeration, names, edits, transients, settling.

Combinatorics for the MuJoCo cycle search (`rlsnac.experiments.limit.mujoco`): every primitive
binary action cycle up to a length L is a Lyndon word over the four actions (each
cycle once up to rotation, none a repetition of a shorter one); the noise-free joint
targets of a cycle settle after a transient computed exactly from the clipped motor;
the local search edits one step of a cycle; a deterministic policy's actions settle
into a gait.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rlsnac.core import robot
from rlsnac.experiments.limit.common import ACTIONS
from rlsnac.sims.kinematic import next_angles

__all__ = [
    "Gait",
    "canonical_cycle",
    "cycle_row",
    "lyndon_words",
    "neighbours",
    "settled_gait",
    "target_transient",
]

#: An open-loop gait: (prefix, cycle), as action indices; the prefix is run once from the
#: home pose, then the cycle repeats. Without a prefix the cycle is canonical (its
#: smallest rotation); with one, its rotation matters and is kept.
Gait = tuple[tuple[int, ...], tuple[int, ...]]


def lyndon_words(alphabet: int, max_len: int, min_len: int = 1) -> list[tuple[int, ...]]:
    """All Lyndon words (primitive necklaces, smallest rotation) over range(alphabet) with
    min_len <= length <= max_len, by Duval's algorithm. Each primitive cycle appears once."""
    out = []
    w = [-1]
    while w:
        w[-1] += 1
        if len(w) >= min_len:
            out.append(tuple(w))
        m = len(w)
        while len(w) < max_len:
            w.append(w[len(w) - m])
        while w and w[-1] == alphabet - 1:
            w.pop()
    return out


def canonical_cycle(word: Sequence[int]) -> tuple[int, ...]:
    """The smallest rotation of the primitive root of `word` (its name as a cycle)."""
    word = tuple(int(a) for a in word)
    n = len(word)
    for p in range(1, n + 1):
        if n % p == 0 and word == word[:p] * (n // p):
            word = word[:p]
            break
    return min(word[k:] + word[:k] for k in range(len(word)))


def _after_prefixes(n: int, prefixes: Sequence[Sequence[int]] | None) -> np.ndarray:
    """(n, 2) noise-free joint targets after each prefix, from mid-range."""
    start = np.tile(robot.JOINT_HOME_DEG, (n, 1))
    if prefixes is not None:
        for k, pre in enumerate(prefixes):
            for a in pre:
                start[k] = next_angles(start[k], ACTIONS[a], np.zeros(2))
    return start


def target_transient(
    words: Sequence[Sequence[int]],
    prefixes: Sequence[Sequence[int]] | None = None,
    max_periods: int = 64,
) -> np.ndarray:
    """Whole periods after which the noise-free joint targets of each open-loop cycle
    (started at mid-range, after its prefix if given) repeat period to period; ints.

    The period map of one joint is monotone (shifts and clips), so its orbit reaches a
    fixed point; MuJoCo's servo targets follow exactly this clipped motor.
    """
    out = np.zeros(len(words), dtype=np.int64)
    start = _after_prefixes(len(words), prefixes)
    by_len: dict[int, list[int]] = {}
    for k, w in enumerate(words):
        by_len.setdefault(len(w), []).append(k)
    for length, idx in by_len.items():
        idx_arr = np.array(idx)
        acts = ACTIONS[np.array([words[k] for k in idx])]  # (n, L, 2)
        x = start[idx_arr]
        done = np.zeros(len(idx), dtype=bool)
        zeros = np.zeros_like(x)
        for p in range(1, max_periods + 1):
            prev = x
            for t in range(length):
                x = next_angles(x, acts[:, t], zeros)
            same = np.all(x == prev, axis=1)
            out[idx_arr[same & ~done]] = p - 1
            done |= same
            if done.all():
                break
        out[idx_arr[~done]] = max_periods
    return out


def neighbours(gait: Gait, max_len: int) -> set[Gait]:
    """Gaits one edit of the cycle away (substitute, insert or delete one step)."""
    pre, word = gait
    n = len(word)
    edits = set()
    for i in range(n):
        for a in range(len(ACTIONS)):
            if a != word[i]:
                edits.add(word[:i] + (a,) + word[i + 1 :])
        if n > 1:
            edits.add(word[:i] + word[i + 1 :])
    if n < max_len:
        for i in range(n + 1):
            for a in range(len(ACTIONS)):
                edits.add(word[:i] + (a,) + word[i:])
    if not pre:
        return {((), canonical_cycle(w)) for w in edits}
    return {(pre, w) for w in edits}


def settled_gait(actions: Sequence[int], max_period: int = 40) -> Gait | None:
    """The gait an action sequence settled into: its shortest period p <= max_period with
    which the last max(3 p, 24) actions repeat, the periodic part pushed back as far as
    it goes; returns (the actions before it, one period), or None."""
    acts = [int(a) for a in actions]
    for p in range(1, max_period + 1):
        n = max(3 * p, 24)
        if n > len(acts):
            return None
        tail = acts[-n:]
        if all(tail[i] == tail[i - p] for i in range(p, n)):
            start = len(acts) - n
            while start > 0 and acts[start - 1] == acts[start - 1 + p]:
                start -= 1
            return tuple(acts[:start]), tuple(acts[start : start + p])
    return None


def cycle_row(gait: Gait, value: float, **extra) -> dict:
    """A gait and its value as a JSON row (actions as (a1, a2) pairs and as indices)."""
    pre, word = gait
    return {
        "value": value,
        "length": len(word),
        "actions": [[int(a) for a in ACTIONS[k]] for k in word],
        "prefix": [[int(a) for a in ACTIONS[k]] for k in pre],
        "action_indices": [int(k) for k in word],
        "prefix_indices": [int(k) for k in pre],
    } | extra

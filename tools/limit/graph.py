"""Pure algorithms on deterministic graphs and MDPs (numpy only, nothing of the robot).

* `max_mean_cycle`: Karp's algorithm for the maximum mean-reward cycle (max over v of
  min over k of (D_n(v) - D_k(v)) / (n - k), D_k(v) the best k-edge walk ending at v);
  the cycle itself is read off the optimal n-edge walk.
* `relative_value_iteration`: average-reward value iteration with the aperiodicity
  transform V <- tau T V + (1 - tau) V; min and max of (T V - V) bound the gain.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "MeanCycle",
    "VIResult",
    "cycle_mean",
    "max_mean_cycle",
    "relative_value_iteration",
]


# --------------------------------------------------------------------------------------------
# Maximum mean cycle.


@dataclasses.dataclass
class MeanCycle:
    """A cycle of a deterministic graph: nodes[k] --actions[k]--> nodes[k + 1 mod len]."""

    value: float
    """Mean reward per edge."""
    nodes: list[int]
    actions: list[int]


def _check_graph(succ: np.ndarray, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    succ = np.asarray(succ)
    reward = np.asarray(reward, dtype=np.float64)
    if succ.ndim != 2 or reward.shape != succ.shape:
        raise ValueError(
            f"succ {succ.shape} and reward {reward.shape} must both be (nodes, actions)"
        )
    n = succ.shape[0]
    if n == 0 or ((succ < 0) | (succ >= n)).any():
        raise ValueError("succ must hold node indices 0..n-1 for a non-empty graph")
    return succ.astype(np.int64), reward


def cycle_mean(
    succ: np.ndarray, reward: np.ndarray, nodes: Sequence[int], actions: Sequence[int]
) -> float:
    """Mean reward of a cycle, after checking that it is one."""
    if len(nodes) == 0 or len(nodes) != len(actions):
        raise ValueError("a cycle needs as many actions as nodes, at least one")
    for k, (u, a) in enumerate(zip(nodes, actions, strict=True)):
        if succ[u, a] != nodes[(k + 1) % len(nodes)]:
            raise ValueError(f"edge {k} ({u} --{a}--> {succ[u, a]}) does not follow the cycle")
    return float(np.mean([reward[u, a] for u, a in zip(nodes, actions, strict=True)]))


def max_mean_cycle(succ: np.ndarray, reward: np.ndarray) -> MeanCycle:
    """Karp's algorithm: the maximum mean-reward cycle of a deterministic graph.

    Args:
      succ: (n, m) successor of node u under action a (every node has m edges,
        so every node lies on or leads to a cycle).
      reward: (n, m) reward of that edge.

    Runs in O(n^2 m) time and O(n^2) memory. Walks start anywhere (a virtual
    source with zero-reward edges to every node), so the cycle is the best of
    the whole graph: pass the part reachable from the start.
    """
    succ, reward = _check_graph(succ, reward)
    n, m = succ.shape
    src = np.repeat(np.arange(n), m)
    act = np.tile(np.arange(m), n)
    w = reward.ravel()
    d, pred = _best_walks(src, succ.ravel(), w, n)
    value, v = _karp_value(d, n)
    best_cycle = _best_cycle_on_walk(pred, src, act, w, v)
    tol = 1e-9 * max(1.0, float(np.abs(w).max()))
    if best_cycle.value < value - tol:  # pragma: no cover - would contradict Karp's theorem
        best_cycle = _tight_cycle(succ, reward, value)
    return MeanCycle(value, *_rotate(best_cycle.nodes, best_cycle.actions))


def _best_walks(
    src: np.ndarray, dst: np.ndarray, w: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Karp's table d[k, v] (best k-edge walk ending at v) and each walk's last edge."""
    # Incoming edges of each node, padded to the largest in-degree.
    order = np.argsort(dst, kind="stable")
    counts = np.bincount(dst, minlength=n)
    width = int(counts.max())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(dst.size) - np.repeat(starts, counts)
    in_edge = np.full((n, width), -1, dtype=np.int64)
    in_edge[dst[order], slot] = order
    valid = in_edge >= 0
    safe = np.where(valid, in_edge, 0)
    in_src, in_w = src[safe], w[safe]

    d = np.full((n + 1, n), -np.inf)
    d[0] = 0.0
    pred = np.zeros((n + 1, n), dtype=np.int64)  # edge index into (src, act)
    for k in range(1, n + 1):
        cand = np.where(valid, d[k - 1][in_src] + in_w, -np.inf)
        best = np.argmax(cand, axis=1)
        d[k] = cand[np.arange(n), best]
        pred[k] = safe[np.arange(n), best]
    return d, pred


def _karp_value(d: np.ndarray, n: int) -> tuple[float, int]:
    """Karp's formula: the maximum cycle mean, and a node v attaining it."""
    with np.errstate(invalid="ignore"):
        ratios = (d[n][None, :] - d[:n]) / (n - np.arange(n))[:, None]
    ratios = np.where(np.isfinite(d[:n]), ratios, np.inf)
    per_node = ratios.min(axis=0)
    per_node = np.where(np.isfinite(d[n]), per_node, -np.inf)
    v = int(np.argmax(per_node))
    return float(per_node[v]), v


def _best_cycle_on_walk(
    pred: np.ndarray, src: np.ndarray, act: np.ndarray, w: np.ndarray, v: int
) -> MeanCycle:
    """The best cycle on the optimal n-edge walk ending at v (some cycle on it has the
    maximum mean)."""
    n = pred.shape[0] - 1
    walk_nodes = [v]
    walk_edges = []
    for k in range(n, 0, -1):
        e = int(pred[k, walk_nodes[-1]])
        walk_edges.append(e)
        walk_nodes.append(int(src[e]))
    walk_nodes.reverse()
    walk_edges.reverse()
    best_cycle: MeanCycle | None = None
    last_seen: dict[int, int] = {}
    for i, u in enumerate(walk_nodes):
        if u in last_seen:
            edges = walk_edges[last_seen[u] : i]
            nodes = [int(src[e]) for e in edges]
            acts = [int(act[e]) for e in edges]
            mean = float(np.mean(w[edges]))
            if best_cycle is None or mean > best_cycle.value:
                best_cycle = MeanCycle(mean, nodes, acts)
        last_seen[u] = i
    assert best_cycle is not None  # n + 1 nodes of an n-node graph repeat one
    return best_cycle


def _tight_cycle(succ: np.ndarray, reward: np.ndarray, value: float) -> MeanCycle:
    """A cycle of mean `value` (the maximum cycle mean): with potentials h satisfying
    h(v) >= h(u) + reward - value on every edge, a cycle of tight edges (equality) has
    exactly that mean. Used only as a fallback to reading the cycle off Karp's walk."""
    n, _ = succ.shape
    shifted = reward - value
    h = np.zeros(n)
    for _ in range(n + 1):  # Bellman-Ford for longest paths (no positive cycle exists)
        cand = np.full(n, -np.inf)
        np.maximum.at(cand, succ.ravel(), (h[:, None] + shifted).ravel())
        new = np.maximum(h, cand)
        if np.array_equal(new, h):
            break
        h = new
    scale = max(1.0, float(np.abs(shifted).max()), float(np.abs(h).max()))
    tight = np.abs(h[:, None] + shifted - h[succ]) <= 1e-9 * scale
    alive = np.ones(n, dtype=bool)
    while True:  # drop nodes with no tight edge into the remaining nodes
        keep = (tight & alive[succ]).any(axis=1) & alive
        if np.array_equal(keep, alive):
            break
        alive = keep
    if not alive.any():  # pragma: no cover - impossible for the true maximum mean
        raise ArithmeticError(f"no cycle of mean {value!r} found")
    choice = np.argmax(tight & alive[succ], axis=1)
    u, seen = int(np.argmax(alive)), {}
    while u not in seen:
        seen[u] = len(seen)
        u = int(succ[u, choice[u]])
    nodes = list(seen)[seen[u] :]
    acts = [int(choice[x]) for x in nodes]
    return MeanCycle(cycle_mean(succ, reward, nodes, acts), nodes, acts)


def _rotate(nodes: list[int], actions: list[int]) -> tuple[list[int], list[int]]:
    """Canonical rotation: the cycle starts at its smallest node index."""
    k = int(np.argmin(nodes))
    return nodes[k:] + nodes[:k], actions[k:] + actions[:k]


# --------------------------------------------------------------------------------------------
# Average-reward relative value iteration (shared by graphs and grids).


@dataclasses.dataclass
class VIResult:
    gain: np.ndarray
    """(states,) estimated gain per state, (T V - V) / tau at the last iteration."""
    lower: float
    """min over states of the gain estimate (a lower bound on the optimal gain when all
    states share it, e.g. a communicating MDP)."""
    upper: float
    """max over states (the matching upper bound)."""
    values: np.ndarray
    """(states,) relative values."""
    q: np.ndarray
    """(states, actions) Q-values r + E[V(next)] of the last iteration."""
    iterations: int
    converged: bool


def relative_value_iteration(
    reward: np.ndarray,
    expect: Callable[[np.ndarray], np.ndarray],
    *,
    tau: float = 0.5,
    tol: float = 1e-9,
    max_iter: int = 100_000,
    v0: np.ndarray | None = None,
    ref: int = 0,
    stop: str = "span",
) -> VIResult:
    """Average-reward value iteration with the aperiodicity transform.

    Iterates V <- tau (max_a [r(s, a) + E[V(s') | s, a]]) + (1 - tau) V, minus its
    value at `ref`. With d = (new - old) / tau, min d <= g* <= max d (for MDPs whose
    states all share the optimal gain); `stop="span"` stops when max d - min d <
    tol. In a multichain MDP d converges to each state's own gain instead (the
    transform makes every policy aperiodic); `stop="pointwise"` stops when d
    changes by less than tol between iterations.

    Args:
      reward: (states, actions) expected one-step reward.
      expect: V (states,) -> (states, actions) expected next value.
    """
    if stop not in ("span", "pointwise"):
        raise ValueError(f"stop={stop!r} is not 'span' or 'pointwise'")
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau={tau!r} is outside (0, 1]")
    reward = np.asarray(reward, dtype=np.float64)
    v = np.zeros(reward.shape[0]) if v0 is None else np.array(v0, dtype=np.float64)
    d_prev = None
    converged = False
    it = 0
    q = reward
    d = np.zeros_like(v)
    for it in range(1, max_iter + 1):  # noqa: B007 - `it` is reported
        q = reward + expect(v)
        new = tau * q.max(axis=1) + (1.0 - tau) * v
        d = (new - v) / tau
        v = new - new[ref]
        if stop == "span":
            if d.max() - d.min() < tol:
                converged = True
                break
        else:
            if d_prev is not None and np.abs(d - d_prev).max() < tol:
                converged = True
                break
            d_prev = d
    return VIResult(d, float(d.min()), float(d.max()), v, q, it, converged)

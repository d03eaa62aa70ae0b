"""The physical limit: the best achievable average forward velocity (cm per control step).

Kinematic simulator (`rlsnac.kinematic`), three numbers:

* ``limit_noise_free`` (eps = 0). From the mid-range start (15.5, -55) deg the
  12 deg motor with clipping reaches a finite set of joint angles; it is built
  by breadth-first search with the exact `next_angles` (clipped values lie off
  the 12 deg lattice, so no lattice is assumed). The four actions make a
  deterministic graph whose edge rewards are `body_displacement`. Its maximum
  mean-reward cycle is found exactly by Karp's algorithm (max over v of min over
  k of (D_n(v) - D_k(v)) / (n - k), D_k(v) the best k-edge walk ending at v);
  the cycle itself is read off the optimal n-edge walk. Every policy on this
  graph is a memoryless policy on the joint angles, so this is also the best
  memoryless (and, the system being deterministic, the best of any) policy.
* ``limit_noisy`` (eps_i ~ U[-4, 4] deg, independent per joint and step).
  Average-reward relative value iteration on a regular grid of joint angles:
  the expected next value is E_eps[V(clip(j + a (12 + eps)))] with V linear
  between grid points per joint (bilinear in 2-D); since the motor acts on
  each joint separately this expectation is P1[a1] V P2[a2]^T, and each row of
  P_i is the exact integral of the interpolating hat functions against the
  uniform noise (plus the atoms at the clipped limits). The expected reward
  E_eps[body_displacement] is a Gauss-Legendre product rule over (eps1, eps2)
  (it is exactly zero, and skipped, where the whole swept joint box keeps the
  tip above ground). The iteration uses the aperiodicity transform
  V <- tau T V + (1 - tau) V; min and max of (T V - V) bound the gain. The
  grid is refined (e.g. 1, 0.5, 0.25 deg; each start interpolated from the
  coarser solution) to show convergence, and the greedy policy (Q-values
  interpolated bilinearly at the continuous angles) is run in the continuous
  `KinematicCrawler` for many trials and steps (mean +- standard error).
* ``limit_logistic``: the best velocity of the paper's policy class,
  pi(a_i = +1 | s) = sigmoid(theta_i^T [x1, x2, 1]), theta in [-100, 100]^6, by
  the cross-entropy method: each candidate is run as the stochastic policy in
  the vectorized `KinematicCrawler` (common random numbers: all candidates of a
  generation share the env and policy seeds), and the best theta is re-run
  with fresh seeds (mean +- s.e. over trials).

MuJoCo simulator (`rlsnac.crawler`): every primitive binary action cycle up to
a length L (a cycle of joint-action pairs, counted once up to rotation and not
a repetition of a shorter cycle) is stepped open loop in the env, in a
process pool, and measured after a warm-up of a few periods; the best cycles
are re-measured with motor noise, and the kinematic-optimal cycle, the noisy
kinematic VI policy and the best logistic theta are replayed in MuJoCo.

`known_limit(sim)` reads the committed values in `rlsnac/data/limits.json`
(written by `scripts/limit.py`), so plots can show fractions of the limit.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from rlsnac import policy, spec
from rlsnac.kinematic import DEFAULT_SUBSTEPS, KinematicCrawler, body_displacement, next_angles
from rlsnac.rng import BlockUniform, trial_seeds

#: The four joint actions (a1, a2), in the order used by every table here.
ACTIONS = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
#: The committed limits, keyed by simulator.
LIMITS_FILE = Path(__file__).resolve().parent / "data" / "limits.json"
SIMS = ("kinematic", "mujoco")


# --------------------------------------------------------------------------------------------
# Deterministic graphs: maximum mean cycle.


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


def cycle_mean(succ: np.ndarray, reward: np.ndarray, nodes: Sequence[int], actions: Sequence[int]):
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
    dst = succ.ravel()
    w = reward.ravel()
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
    with np.errstate(invalid="ignore"):
        ratios = (d[n][None, :] - d[:n]) / (n - np.arange(n))[:, None]
    ratios = np.where(np.isfinite(d[:n]), ratios, np.inf)
    per_node = ratios.min(axis=0)
    per_node = np.where(np.isfinite(d[n]), per_node, -np.inf)
    v = int(np.argmax(per_node))
    value = float(per_node[v])

    # The optimal n-edge walk ending at v: some cycle on it has mean `value`.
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
            j = last_seen[u]
            edges = walk_edges[j:i]
            nodes = [int(src[e]) for e in edges]
            acts = [int(act[e]) for e in edges]
            mean = float(np.mean(w[edges]))
            if best_cycle is None or mean > best_cycle.value:
                best_cycle = MeanCycle(mean, nodes, acts)
        last_seen[u] = i
    assert best_cycle is not None  # n + 1 nodes of an n-node graph repeat one
    tol = 1e-9 * max(1.0, float(np.abs(w).max()))
    if best_cycle.value < value - tol:  # pragma: no cover - would contradict Karp's theorem
        best_cycle = _tight_cycle(succ, reward, value)
    return MeanCycle(value, *_rotate(best_cycle.nodes, best_cycle.actions))


def _tight_cycle(succ: np.ndarray, reward: np.ndarray, value: float) -> MeanCycle:
    """Fallback: a cycle of edges that are tight for the potentials of reward - value."""
    n, _ = succ.shape
    h = np.zeros(n)
    shifted = reward - value
    for _ in range(n):
        cand = np.full(n, -np.inf)
        np.maximum.at(cand, succ.ravel(), (h[:, None] + shifted).ravel())
        h = np.maximum(h, cand)
    tight = np.isclose(h[:, None] + shifted, h[succ], atol=1e-9, rtol=0)
    choice = np.argmax(tight, axis=1)
    u, seen = 0, {}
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
    for it in range(1, max_iter + 1):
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


def graph_value_iteration(succ: np.ndarray, reward: np.ndarray, **kwargs) -> VIResult:
    """`relative_value_iteration` on a deterministic graph (succ, reward as in
    `max_mean_cycle`); defaults to the multichain-safe pointwise stop."""
    succ, reward = _check_graph(succ, reward)
    kwargs.setdefault("stop", "pointwise")
    return relative_value_iteration(reward, lambda v: v[succ], **kwargs)


# --------------------------------------------------------------------------------------------
# Kinematic, noise-free: the reachable graph.


@dataclasses.dataclass
class ReachableGraph:
    angles_deg: np.ndarray
    """(n, 2) reachable joint angles; node 0 is the start."""
    succ: np.ndarray
    """(n, 4) successor under `ACTIONS[a]`."""
    reward: np.ndarray
    """(n, 4) body displacement of that move, cm."""


def reachable_graph(
    start_deg: Sequence[float] = tuple(spec.JOINT_HOME_DEG),
    substeps: int = DEFAULT_SUBSTEPS,
) -> ReachableGraph:
    """Breadth-first search of the noise-free motor from `start_deg` with `next_angles`."""
    start = np.asarray(start_deg, dtype=np.float64)
    index = {tuple(start): 0}
    nodes = [start]
    succ_rows = []
    frontier = 0
    zeros = np.zeros((len(ACTIONS), spec.NUM_JOINTS))
    while frontier < len(nodes):
        here = nodes[frontier]
        nxt = next_angles(np.tile(here, (len(ACTIONS), 1)), ACTIONS, zeros)
        row = []
        for p in nxt:
            key = tuple(p)
            if key not in index:
                index[key] = len(nodes)
                nodes.append(p)
            row.append(index[key])
        succ_rows.append(row)
        frontier += 1
    angles = np.array(nodes)
    succ = np.array(succ_rows, dtype=np.int64)
    starts = np.repeat(angles, len(ACTIONS), axis=0)
    reward = body_displacement(starts, angles[succ.ravel()], substeps).reshape(succ.shape)
    return ReachableGraph(angles, succ, reward)


def _path_to(succ: np.ndarray, source: int, target: int) -> tuple[list[int], list[int]]:
    """Shortest action path source -> target (BFS); returns (nodes, actions), target excluded."""
    parent: dict[int, tuple[int, int]] = {source: (-1, -1)}
    queue = [source]
    for u in queue:
        if u == target:
            break
        for a, v in enumerate(succ[u]):
            v = int(v)
            if v not in parent:
                parent[v] = (u, a)
                queue.append(v)
    if target not in parent:
        raise ValueError(f"node {target} is not reachable from {source}")
    nodes, acts = [], []
    u = target
    while u != source:
        p, a = parent[u]
        nodes.append(p)
        acts.append(a)
        u = p
    return nodes[::-1], acts[::-1]


def describe_cycle(angles_deg: np.ndarray, actions: Sequence[int] | np.ndarray) -> list[dict]:
    """Cycle as JSON rows: the angles at the start of each step and the action taken."""
    acts = np.asarray(actions)
    act_pairs = ACTIONS[acts] if acts.ndim == 1 else acts
    return [
        {"angles_deg": [float(x) for x in ang], "action": [int(a) for a in act]}
        for ang, act in zip(angles_deg, act_pairs, strict=True)
    ]


def noise_free_limit(substeps: int = DEFAULT_SUBSTEPS) -> dict:
    """The exact kinematic limit without motor noise, and its cycle."""
    g = reachable_graph(substeps=substeps)
    cyc = max_mean_cycle(g.succ, g.reward)
    check = cycle_mean(g.succ, g.reward, cyc.nodes, cyc.actions)
    prefix_nodes, prefix_acts = _path_to(g.succ, 0, cyc.nodes[0])
    rewards = [float(g.reward[u, a]) for u, a in zip(cyc.nodes, cyc.actions, strict=True)]
    return {
        "value": cyc.value,
        "cycle_mean_check": check,
        "n_states": int(len(g.angles_deg)),
        "cycle": describe_cycle(g.angles_deg[cyc.nodes], cyc.actions),
        "cycle_rewards": rewards,
        "prefix": describe_cycle(g.angles_deg[prefix_nodes], prefix_acts),
        "method": "Karp maximum mean cycle on the BFS-reachable graph from the mid-range start",
    }


def replay_cycle(
    cycle: list[dict], periods: int = 10, noise: bool = False, seed: int = 0, trials: int = 1
) -> np.ndarray:
    """Runs a cycle open loop in `KinematicCrawler` from its first state; rewards (trials, steps)."""
    start = np.array(cycle[0]["angles_deg"], dtype=np.float64)
    acts = np.array([row["action"] for row in cycle], dtype=np.float64)
    sim = KinematicCrawler([s for s, _ in trial_seeds(seed, trials)], noise=noise)
    sim.angles_deg = np.tile(start, (trials, 1))
    out = []
    for _ in range(periods):
        for a in acts:
            out.append(sim.step(np.tile(a, (trials, 1))))
    return np.stack(out, axis=1)


# --------------------------------------------------------------------------------------------
# Kinematic, noisy: value iteration on a grid of joint angles.


def joint_grid(resolution_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid points of each joint: its range cut into equal cells of at most `resolution_deg`."""
    if not (math.isfinite(resolution_deg) and resolution_deg > 0):
        raise ValueError(f"resolution_deg={resolution_deg!r} is not a positive number")
    out = []
    for lo, hi in zip(spec.JOINT_LOWER_DEG, spec.JOINT_UPPER_DEG, strict=True):
        cells = max(1, math.ceil((hi - lo) / resolution_deg - 1e-9))
        out.append(np.linspace(lo, hi, cells + 1))
    return out[0], out[1]


def _hat_cdf(t: np.ndarray) -> np.ndarray:
    """Integral of the unit hat max(0, 1 - |t|) from -inf to t."""
    t = np.clip(t, -1.0, 1.0)
    return np.where(t <= 0.0, 0.5 * (t + 1.0) ** 2, 1.0 - 0.5 * (1.0 - t) ** 2)


def interp_weights(points: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation on sorted `points`: (left index, weight of the right neighbour)."""
    y = np.clip(np.asarray(y, dtype=np.float64), points[0], points[-1])
    i = np.clip(np.searchsorted(points, y, side="right") - 1, 0, len(points) - 2)
    frac = (y - points[i]) / (points[i + 1] - points[i])
    return i, np.clip(frac, 0.0, 1.0)


def joint_transition(points: np.ndarray, direction: float, noise_deg: float) -> np.ndarray:
    """(n, n) matrix P[i, k] = E_eps[phi_k(clip(points[i] + direction (12 + eps)))],
    eps ~ U[-noise_deg, noise_deg], phi_k the linear-interpolation hat of grid point k.

    Exact: the in-range part integrates each hat against the uniform density, the
    mass beyond a limit is an atom on the end point.
    """
    lo, hi = points[0], points[-1]
    n = len(points)
    centre = points + direction * spec.STEP_DEG
    if noise_deg == 0.0:
        i, frac = interp_weights(points, centre)
        p = np.zeros((n, n))
        p[np.arange(n), i] += 1.0 - frac
        p[np.arange(n), i + 1] += frac
        return p
    a, b = centre - noise_deg, centre + noise_deg  # (n,)
    width = b - a
    p = np.zeros((n, n))
    p[:, 0] += np.clip((lo - a) / width, 0.0, 1.0)
    p[:, -1] += np.clip((b - hi) / width, 0.0, 1.0)
    left, right = np.clip(a, lo, hi), np.clip(b, lo, hi)
    # Cell widths on each side of each point (the end points' hats are halves; the
    # integration interval lies inside [lo, hi], so the missing half never counts).
    h_left = np.diff(points, prepend=points[0] - (points[1] - points[0]))
    h_right = np.diff(points, append=points[-1] + (points[-1] - points[-2]))

    def cdf(y: np.ndarray) -> np.ndarray:  # (n, 1) -> (n, n): integral of phi_k up to y
        t_left = (y - points) / h_left
        t_right = (y - points) / h_right
        below = h_left * 0.5 * (np.clip(t_left, -1.0, 0.0) + 1.0) ** 2
        above = h_right * (0.5 - 0.5 * (1.0 - np.clip(t_right, 0.0, 1.0)) ** 2)
        return below + above

    p += (cdf(right[:, None]) - cdf(left[:, None])) / width[:, None]
    return p


def _min_sin_deg(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min of sin over [lo, hi] degrees, for intervals inside (-270, 90)."""
    ends = np.minimum(np.sin(np.deg2rad(lo)), np.sin(np.deg2rad(hi)))
    return np.where((lo <= -90.0) & (hi >= -90.0), -1.0, ends)


def expected_reward(
    g1: np.ndarray,
    g2: np.ndarray,
    noise_deg: float,
    quad_nodes: int,
    substeps: int = DEFAULT_SUBSTEPS,
    chunk: int = 200_000,
) -> np.ndarray:
    """(n1, n2, 4): E_eps[body_displacement(j, clip(j + a (12 + eps)))] at each grid state,
    by a `quad_nodes`^2 Gauss-Legendre product rule (one node, eps = 0, without noise)."""
    if noise_deg == 0.0:
        xi, wq = np.zeros(1), np.ones(1)
    else:
        xi, wq = np.polynomial.legendre.leggauss(quad_nodes)
        xi, wq = noise_deg * xi, wq / 2.0
    eps = np.stack(np.meshgrid(xi, xi, indexing="ij"), axis=-1).reshape(-1, 2)  # (Q, 2)
    weights = np.outer(wq, wq).ravel()  # (Q,)
    j1, j2 = np.meshgrid(g1, g2, indexing="ij")
    angles = np.stack([j1, j2], axis=-1).reshape(-1, 2)  # (S, 2)
    out = np.zeros((angles.shape[0], len(ACTIONS)))
    for a_idx, act in enumerate(ACTIONS):
        # Swept box of every possible move from each state: skip where the tip stays up.
        far = next_angles(angles, act, np.full(2, noise_deg))
        near = next_angles(angles, act, np.full(2, -noise_deg))
        box_lo = np.minimum(angles, np.minimum(near, far))
        box_hi = np.maximum(angles, np.maximum(near, far))
        z_lb = (
            spec.SHOULDER_CM[1]
            + spec.UPPER_ARM_CM * np.sin(np.deg2rad(box_lo[:, 0]))
            + spec.FOREARM_CM * _min_sin_deg(box_lo.sum(axis=1), box_hi.sum(axis=1))
        )
        cand = np.nonzero(z_lb <= 1e-9)[0]
        per_chunk = max(1, chunk // len(eps))
        for c0 in range(0, len(cand), per_chunk):
            idx = cand[c0 : c0 + per_chunk]
            start = np.repeat(angles[idx], len(eps), axis=0)
            e = np.tile(eps, (len(idx), 1))
            end = next_angles(start, act, e)
            r = body_displacement(start, end, substeps).reshape(len(idx), len(eps))
            out[idx, a_idx] = r @ weights
    return out.reshape(len(g1), len(g2), len(ACTIONS))


@dataclasses.dataclass
class GridSolution:
    resolution_deg: float
    quad_nodes: int
    noise_deg: float
    g1: np.ndarray
    g2: np.ndarray
    q: np.ndarray
    """(n1, n2, 4) Q-values r + E[V(next)] (relative), for the greedy policy."""
    values: np.ndarray
    """(n1, n2) relative values."""
    gain_start: float
    """Gain estimate at the mid-range start (interpolated)."""
    lower: float
    upper: float
    iterations: int
    converged: bool
    time_s: float

    def greedy_actions(self, angles_deg: np.ndarray, mode: str = "interp") -> np.ndarray:
        """Greedy joint actions (N, 2) at continuous angles (N, 2): the argmax of the
        Q-values interpolated bilinearly ("interp") or at the nearest grid point."""
        q = interp_grid(self.g1, self.g2, self.q, angles_deg, mode=mode)
        return ACTIONS[np.argmax(q, axis=-1)]


def interp_grid(
    g1: np.ndarray, g2: np.ndarray, table: np.ndarray, angles_deg: np.ndarray, mode: str = "interp"
) -> np.ndarray:
    """Bilinear (or nearest-point) lookup of table (n1, n2, ...) at angles (N, 2)."""
    angles_deg = np.atleast_2d(np.asarray(angles_deg, dtype=np.float64))
    i, fi = interp_weights(g1, angles_deg[:, 0])
    k, fk = interp_weights(g2, angles_deg[:, 1])
    if mode == "nearest":
        return table[i + (fi >= 0.5), k + (fk >= 0.5)]
    if mode != "interp":
        raise ValueError(f"mode={mode!r} is not 'interp' or 'nearest'")
    extra = (slice(None),) + (None,) * (table.ndim - 2)
    fi, fk = fi[extra], fk[extra]
    return (
        (1 - fi) * (1 - fk) * table[i, k]
        + (1 - fi) * fk * table[i, k + 1]
        + fi * (1 - fk) * table[i + 1, k]
        + fi * fk * table[i + 1, k + 1]
    )


def solve_grid(
    resolution_deg: float,
    *,
    noise_deg: float = spec.NOISE_DEG,
    quad_nodes: int = 8,
    tol: float = 1e-7,
    max_iter: int = 50_000,
    init: GridSolution | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    stop: str = "span",
) -> GridSolution:
    """Average-reward value iteration of the kinematic crawler on a joint-angle grid.

    `noise_deg=0` gives the noise-free motor (then the grid MDP is multichain:
    pass `stop="pointwise"` and read `gain_start`)."""
    t0 = time.perf_counter()
    g1, g2 = joint_grid(resolution_deg)
    n1, n2 = len(g1), len(g2)
    p1 = {d: joint_transition(g1, d, noise_deg) for d in (-1.0, 1.0)}
    p2t = {d: np.ascontiguousarray(joint_transition(g2, d, noise_deg).T) for d in (-1.0, 1.0)}
    reward = expected_reward(g1, g2, noise_deg, quad_nodes, substeps).reshape(n1 * n2, -1)

    def expect(v: np.ndarray) -> np.ndarray:
        vm = v.reshape(n1, n2)
        out = np.empty((n1, n2, len(ACTIONS)))
        for d1 in (-1.0, 1.0):
            left = p1[d1] @ vm
            for d2 in (-1.0, 1.0):
                a_idx = int(np.nonzero((ACTIONS[:, 0] == d1) & (ACTIONS[:, 1] == d2))[0][0])
                out[:, :, a_idx] = left @ p2t[d2]
        return out.reshape(n1 * n2, -1)

    v0 = None
    if init is not None:
        pts = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
        v0 = interp_grid(init.g1, init.g2, init.values, pts)
    home_1 = int(np.argmin(np.abs(g1 - spec.JOINT_HOME_DEG[0])))
    home_2 = int(np.argmin(np.abs(g2 - spec.JOINT_HOME_DEG[1])))
    res = relative_value_iteration(
        reward, expect, tol=tol, max_iter=max_iter, v0=v0, ref=home_1 * n2 + home_2, stop=stop
    )
    gain = res.gain.reshape(n1, n2)
    gain_start = float(interp_grid(g1, g2, gain, spec.JOINT_HOME_DEG[None, :])[0])
    return GridSolution(
        resolution_deg=float(resolution_deg),
        quad_nodes=int(quad_nodes),
        noise_deg=float(noise_deg),
        g1=g1,
        g2=g2,
        q=res.q.reshape(n1, n2, -1),
        values=res.values.reshape(n1, n2),
        gain_start=gain_start,
        lower=res.lower,
        upper=res.upper,
        iterations=res.iterations,
        converged=res.converged,
        time_s=time.perf_counter() - t0,
    )


def simulate_grid_policy(
    sol: GridSolution,
    *,
    seed: int | np.random.SeedSequence,
    trials: int,
    steps: int,
    warmup: int = 100,
    noise: bool = True,
    mode: str = "interp",
) -> dict:
    """Runs the greedy policy of `sol` in `KinematicCrawler` from the mid-range start;
    per-trial mean reward after `warmup` steps, and its mean +- standard error."""
    sim = KinematicCrawler([s for s, _ in trial_seeds(seed, trials)], noise=noise)
    total = np.zeros(trials)
    for t in range(warmup + steps):
        r = sim.step(sol.greedy_actions(sim.angles_deg, mode=mode))
        if t >= warmup:
            total += r
    return _mean_se(total / steps) | {"trials": trials, "steps": steps, "warmup": warmup}


def _mean_se(per_trial: np.ndarray) -> dict:
    per_trial = np.asarray(per_trial, dtype=np.float64)
    n = per_trial.size
    se = float(per_trial.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return {"mean": float(per_trial.mean()), "se": se}


# --------------------------------------------------------------------------------------------
# Kinematic: the best logistic policy (cross-entropy method).

#: The paper's bound on each policy parameter.
THETA_BOUND = 100.0


def evaluate_thetas(
    thetas: np.ndarray,
    *,
    seed: int | np.random.SeedSequence,
    trials: int,
    steps: int,
    noise: bool = True,
    warmup: int = 0,
) -> np.ndarray:
    """Mean reward per step of each logistic policy in each trial, (P, trials).

    Candidate c, trial k uses the env and policy streams of trial k of `seed`
    (common random numbers across candidates). The first `warmup` steps are not
    counted. All P * trials crawlers are stepped as one vectorized batch.
    """
    thetas = np.asarray(thetas, dtype=np.float64).reshape(-1, spec.NUM_JOINTS, spec.STATE_DIM)
    n_cand = thetas.shape[0]
    seeds = trial_seeds(seed, trials)
    env_seeds = [env for _ in range(n_cand) for env, _ in seeds]
    pol_seeds = [pol for _ in range(n_cand) for _, pol in seeds]
    sim = KinematicCrawler(env_seeds, noise=noise)
    uniforms = BlockUniform(pol_seeds, (spec.NUM_JOINTS,))
    theta_rep = np.repeat(thetas, trials, axis=0)
    total = np.zeros(n_cand * trials)
    for t in range(warmup + steps):
        s = spec.features(sim.observe())
        a = policy.sample(theta_rep, s, uniforms.next())
        r = sim.step(a)
        if t >= warmup:
            total += r
    return (total / steps).reshape(n_cand, trials)


def _evaluate_parallel(thetas: np.ndarray, workers: int, **kwargs) -> np.ndarray:
    """`evaluate_thetas` with the candidates split over `workers` processes."""
    if workers <= 1 or len(thetas) < 2:
        return evaluate_thetas(thetas, **kwargs)
    import concurrent.futures
    import functools
    import multiprocessing

    chunks = np.array_split(np.asarray(thetas), min(workers, len(thetas)))
    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with concurrent.futures.ProcessPoolExecutor(len(chunks), mp_context=ctx) as pool:
        parts = list(pool.map(functools.partial(evaluate_thetas, **kwargs), chunks))
    return np.concatenate(parts, axis=0)


def _cem(
    means: np.ndarray,
    stds: np.ndarray,
    score: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    *,
    iterations: int,
    population: int,
    elite: int,
    min_std: float,
    stage: str,
    history: list[dict],
    log: Callable[[str], None] | None,
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """`len(means)` independent CEM runs over the box [-THETA_BOUND, THETA_BOUND]^6, scored
    together; returns the best candidate seen, its score, and the final means and stds."""
    runs, dim = means.shape
    best_theta, best_score = means[0].copy(), -np.inf
    for it in range(iterations):
        noise = rng.standard_normal((runs, population, dim))
        cand = np.clip(means[:, None, :] + stds[:, None, :] * noise, -THETA_BOUND, THETA_BOUND)
        cand = np.concatenate([cand, means[:, None, :]], axis=1)  # each run's mean too
        scores = score(cand.reshape(-1, dim)).reshape(runs, population + 1)
        order = np.argsort(scores, axis=1)[:, ::-1][:, :elite]
        elites = np.take_along_axis(cand, order[:, :, None], axis=1)
        top = np.take_along_axis(scores, order, axis=1)
        r, c = np.unravel_index(np.argmax(scores), scores.shape)
        if scores[r, c] > best_score:
            best_score, best_theta = float(scores[r, c]), cand[r, c].copy()
        means = elites.mean(axis=1)
        stds = np.maximum(elites.std(axis=1), min_std)
        history.append(
            {
                "stage": stage,
                "iteration": it,
                "best_per_run": top[:, 0].tolist(),
                "elite_mean_per_run": top.mean(axis=1).tolist(),
                "best_so_far": best_score,
            }
        )
        if log is not None:
            log(
                f"  CEM {stage} {it + 1:2d}/{iterations}: best {top[:, 0].max():.4f} "
                f"(median over {runs} runs {np.median(top[:, 0]):.4f}), "
                f"best so far {best_score:.4f} cm/step"
            )
    return best_theta, best_score, means, stds


def logistic_cem(
    *,
    seed: int | np.random.SeedSequence,
    restarts: int = 16,
    iterations: int = 10,
    population: int = 24,
    elite: int = 5,
    trials: int = 8,
    steps: int = 500,
    polish_iterations: int = 10,
    polish_population: int = 32,
    polish_elite: int = 6,
    polish_trials: int = 32,
    polish_steps: int = 2000,
    polish_std: float = 10.0,
    init_std: float = 50.0,
    min_std: float = 1.0,
    final_trials: int = 128,
    final_steps: int = 5000,
    warmup: int = 100,
    workers: int = 2,
    noise: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Cross-entropy search over theta in [-100, 100]^6 for the best logistic policy.

    The objective is very multimodal, so the search has two stages. Exploration:
    `restarts` independent CEM runs from N(0, init_std^2 I), each generation sampling
    `population` candidates per run (clipped to the box) plus the run's mean, all
    scored in one vectorized batch by the mean reward of `trials` x `steps`
    stochastic-policy steps (after `warmup` uncounted steps from the mid-range start;
    common random numbers: every candidate sees the same env and policy streams),
    each run refitting its Gaussian to its `elite` best. Polish: one CEM run from the
    best exploration candidate (std `polish_std`) with the longer `polish_trials` x
    `polish_steps` evaluation. The best polished candidate is then re-run with fresh
    seeds (`final_trials` x `final_steps`, mean +- s.e. over trials), with and
    without motor noise.
    """
    t0 = time.perf_counter()
    ss = _child_seeds_of(seed, 5)
    sample_ss, crn_ss, polish_ss, fresh_ss, fresh_nf_ss = ss
    rng = np.random.Generator(np.random.PCG64(sample_ss))
    dim = policy.THETA_DIM
    history: list[dict] = []

    def explore_score(cand: np.ndarray) -> np.ndarray:
        return _evaluate_parallel(
            cand, workers, seed=crn_ss, trials=trials, steps=steps, noise=noise, warmup=warmup
        ).mean(axis=1)

    def polish_score(cand: np.ndarray) -> np.ndarray:
        return _evaluate_parallel(
            cand, workers, seed=polish_ss, trials=polish_trials, steps=polish_steps,
            noise=noise, warmup=warmup,
        ).mean(axis=1)

    explore_theta, explore_score_best, _, _ = _cem(
        np.zeros((restarts, dim)),
        np.full((restarts, dim), init_std),
        explore_score,
        rng,
        iterations=iterations,
        population=population,
        elite=elite,
        min_std=min_std,
        stage="explore",
        history=history,
        log=log,
    )
    best_theta, best_score = explore_theta, -np.inf
    if polish_iterations > 0:
        best_theta, best_score, _, _ = _cem(
            explore_theta[None, :],
            np.full((1, dim), polish_std),
            polish_score,
            rng,
            iterations=polish_iterations,
            population=polish_population,
            elite=polish_elite,
            min_std=min_std,
            stage="polish",
            history=history,
            log=log,
        )
    fresh = _evaluate_parallel(
        np.stack([best_theta] * 2), workers, seed=fresh_ss, trials=final_trials // 2,
        steps=final_steps, noise=noise, warmup=warmup,
    ).ravel()
    fresh_nf = evaluate_thetas(
        best_theta[None, :], seed=fresh_nf_ss, trials=8, steps=final_steps, noise=False,
        warmup=warmup,
    ).ravel()
    final = _mean_se(fresh)
    return {
        "value": final["mean"],
        "se": final["se"],
        "theta": best_theta.reshape(spec.NUM_JOINTS, spec.STATE_DIM).tolist(),
        "explore_score": explore_score_best,
        "polish_score": best_score,
        "noise_free": _mean_se(fresh_nf),
        "settings": {
            "restarts": restarts,
            "iterations": iterations,
            "population": population,
            "elite": elite,
            "trials": trials,
            "steps": steps,
            "polish_iterations": polish_iterations,
            "polish_population": polish_population,
            "polish_elite": polish_elite,
            "polish_trials": polish_trials,
            "polish_steps": polish_steps,
            "polish_std": polish_std,
            "init_std": init_std,
            "min_std": min_std,
            "final_trials": final_trials,
            "final_steps": final_steps,
            "warmup": warmup,
            "noise": noise,
        },
        "history": history,
        "time_s": time.perf_counter() - t0,
    }


def _child_seeds_of(seed: int | np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """n children of `seed`, the same on every call (spawn() on a SeedSequence is stateful)."""
    root = spec.as_seed_sequence(seed)
    return np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key).spawn(n)


# --------------------------------------------------------------------------------------------
# Kinematic: the whole computation.


@dataclasses.dataclass(frozen=True)
class KinematicSettings:
    resolutions_deg: tuple[float, ...] = (1.0, 0.5, 0.25)
    quad_nodes: int = 8
    quad_check_nodes: int = 16
    """A second quadrature order, run at the coarsest grid, to show the rule has converged."""
    vi_tol: float = 1e-7
    check_trials: int = 128
    check_steps: int = 20_000
    check_warmup: int = 100
    cem_iterations: int = 25
    cem_population: int = 48
    cem_elite: int = 8
    cem_trials: int = 32
    cem_steps: int = 2000
    cem_final_trials: int = 128
    cem_final_steps: int = 5000
    cem_warmup: int = 100
    workers: int = 2


#: `--quick`: coarser grids and a short search, for tests (< 20 s).
QUICK_KINEMATIC = KinematicSettings(
    resolutions_deg=(2.0, 1.0),
    quad_nodes=6,
    quad_check_nodes=8,
    vi_tol=1e-6,
    check_trials=32,
    check_steps=2000,
    cem_iterations=5,
    cem_population=16,
    cem_elite=4,
    cem_trials=8,
    cem_steps=400,
    cem_final_trials=16,
    cem_final_steps=1000,
    cem_warmup=20,
)


def _child_seeds(seed: int, names: Sequence[str]) -> dict[str, np.random.SeedSequence]:
    root = spec.as_seed_sequence(seed)
    root = np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key)
    return dict(zip(names, root.spawn(len(names)), strict=True))


def _grid_row(sol: GridSolution) -> dict:
    return {
        "resolution_deg": sol.resolution_deg,
        "quad_nodes": sol.quad_nodes,
        "grid_shape": [len(sol.g1), len(sol.g2)],
        "gain_start": sol.gain_start,
        "gain_lower": sol.lower,
        "gain_upper": sol.upper,
        "iterations": sol.iterations,
        "converged": sol.converged,
        "time_s": sol.time_s,
    }


def noisy_limit(
    settings: KinematicSettings,
    seed: int | np.random.SeedSequence,
    log: Callable[[str], None] | None = None,
) -> tuple[dict, GridSolution]:
    """Grid refinement of the noisy value iteration and the simulated check of its policy."""
    t0 = time.perf_counter()
    rows = []
    sol: GridSolution | None = None
    for res in settings.resolutions_deg:
        sol = solve_grid(res, quad_nodes=settings.quad_nodes, tol=settings.vi_tol, init=sol)
        rows.append(_grid_row(sol))
        if log is not None:
            log(
                f"  grid {res:g} deg {len(sol.g1)}x{len(sol.g2)}: gain {sol.gain_start:.5f} "
                f"[{sol.lower:.5f}, {sol.upper:.5f}] cm/step, {sol.iterations} iterations, "
                f"{sol.time_s:.1f} s"
            )
    assert sol is not None
    quad = solve_grid(
        settings.resolutions_deg[0], quad_nodes=settings.quad_check_nodes, tol=settings.vi_tol
    )
    check = simulate_grid_policy(
        sol,
        seed=seed,
        trials=settings.check_trials,
        steps=settings.check_steps,
        warmup=settings.check_warmup,
    )
    if log is not None:
        log(
            f"  quadrature check at {quad.resolution_deg:g} deg with {quad.quad_nodes}^2 nodes: "
            f"{quad.gain_start:.5f} cm/step"
        )
        log(
            f"  greedy policy of the {sol.resolution_deg:g} deg grid in KinematicCrawler: "
            f"{check['mean']:.5f} +- {check['se']:.5f} cm/step "
            f"({check['trials']} trials x {check['steps']} steps)"
        )
    out = {
        "value": sol.gain_start,
        "grid_convergence": rows,
        "quadrature_check": _grid_row(quad),
        "simulated": check | {"policy": "argmax of bilinearly interpolated Q, finest grid"},
        "noise_deg": spec.NOISE_DEG,
        "method": "relative value iteration (aperiodicity transform tau = 0.5) on a joint-angle "
        "grid, exact hat-function integration of the uniform noise per joint, "
        "Gauss-Legendre product rule for the expected reward",
        "time_s": time.perf_counter() - t0,
    }
    return out, sol


def kinematic_limits(
    settings: KinematicSettings = KinematicSettings(),
    seed: int = 0,
    log: Callable[[str], None] | None = None,
) -> dict:
    """All three kinematic limits (see the module docstring), as a JSON-ready dict."""
    t0 = time.perf_counter()
    seeds = _child_seeds(seed, ["vi_check", "cem"])
    nf = noise_free_limit()
    if log is not None:
        log(f"  noise-free: {nf['n_states']} reachable states, best cycle {nf['value']:.6f}")
    noisy, _ = noisy_limit(settings, seeds["vi_check"], log)
    cem = logistic_cem(
        seed=seeds["cem"],
        iterations=settings.cem_iterations,
        population=settings.cem_population,
        elite=settings.cem_elite,
        trials=settings.cem_trials,
        steps=settings.cem_steps,
        final_trials=settings.cem_final_trials,
        final_steps=settings.cem_final_steps,
        warmup=settings.cem_warmup,
        workers=settings.workers,
        log=log,
    )
    return {
        "sim": "kinematic",
        "units": "cm per control step",
        "limit_noise_free": nf["value"],
        "limit_noisy": noisy["value"],
        "limit_noisy_simulated": noisy["simulated"]["mean"],
        "limit_logistic": cem["value"],
        "noise_free": nf,
        "noisy": noisy,
        "logistic": cem,
        "seed": seed,
        "seeds": {name: list(ss.spawn_key) for name, ss in seeds.items()},
        "settings": dataclasses.asdict(settings),
        "wall_time_s": time.perf_counter() - t0,
    }


# --------------------------------------------------------------------------------------------
# MuJoCo: periodic action cycles and replayed policies.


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


def target_transient(words: Sequence[Sequence[int]], max_periods: int = 64) -> np.ndarray:
    """Whole periods after which the noise-free joint targets of each open-loop cycle
    (started at mid-range) repeat period to period; (len(words),) ints.

    The period map of one joint is monotone (shifts and clips), so its orbit reaches a
    fixed point; MuJoCo's servo targets follow exactly this clipped motor.
    """
    out = np.zeros(len(words), dtype=np.int64)
    by_len: dict[int, list[int]] = {}
    for k, w in enumerate(words):
        by_len.setdefault(len(w), []).append(k)
    for length, idx in by_len.items():
        acts = ACTIONS[np.array([words[k] for k in idx])]  # (n, L, 2)
        x = np.tile(spec.JOINT_HOME_DEG, (len(idx), 1))
        done = np.zeros(len(idx), dtype=bool)
        zeros = np.zeros_like(x)
        for p in range(1, max_periods + 1):
            prev = x
            for t in range(length):
                x = next_angles(x, acts[:, t], zeros)
            same = np.all(x == prev, axis=1)
            newly = same & ~done
            out[np.array(idx)[newly]] = p - 1
            done |= same
            if done.all():
                break
        out[np.array(idx)[~done]] = max_periods
    return out


def kinematic_cycle_values(words: Sequence[Sequence[int]], periods: int = 2) -> np.ndarray:
    """Noise-free kinematic mean reward of each open-loop cycle after its target transient."""
    warm = target_transient(words)
    out = np.zeros(len(words))
    by_len: dict[int, list[int]] = {}
    for k, w in enumerate(words):
        by_len.setdefault(len(w), []).append(k)
    for length, idx in by_len.items():
        idx_arr = np.array(idx)
        acts = ACTIONS[np.array([words[k] for k in idx])]
        x = np.tile(spec.JOINT_HOME_DEG, (len(idx), 1))
        zeros = np.zeros_like(x)
        total = np.zeros(len(idx))
        w_idx = warm[idx_arr]
        for p in range(int(w_idx.max()) + periods):
            counted = (p >= w_idx) & (p < w_idx + periods)
            for t in range(length):
                new = next_angles(x, acts[:, t], zeros)
                r = body_displacement(x, new)
                total += np.where(counted, r, 0.0)
                x = new
        out[idx_arr] = total / (periods * length)
    return out


@dataclasses.dataclass(frozen=True)
class MujocoJob:
    """One evaluation in MuJoCo, run by a pool worker.

    kind: "cycle" (open loop: `prefix` once, then `actions` repeated), "grid" (the
    greedy policy of a `GridSolution`, given as g1, g2, q) or "logistic" (theta,
    stochastic, policy uniforms from the job's seed). Returns the mean reward of
    steps warmup .. warmup + steps - 1.
    """

    kind: str
    seed: int
    noise: bool
    warmup: int
    steps: int
    actions: tuple[int, ...] = ()
    prefix: tuple[int, ...] = ()
    theta: tuple[float, ...] = ()
    grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


_WORKER_ENVS: dict = {}


def _worker_env(noise: bool):
    if noise not in _WORKER_ENVS:
        import warnings

        warnings.filterwarnings("ignore", message=".*DISPLAY.*")
        from rlsnac import crawler

        _WORKER_ENVS[noise] = crawler.load(0, noise=noise)
    return _WORKER_ENVS[noise]


def _angles_from_obs(x: np.ndarray) -> np.ndarray:
    return spec.JOINT_LOWER_DEG + 0.5 * (np.asarray(x) + 1.0) * (
        spec.JOINT_UPPER_DEG - spec.JOINT_LOWER_DEG
    )


def run_mujoco_job(job: MujocoJob) -> dict:
    """Runs one `MujocoJob`; {"mean": ..., "error": None or the failure message}."""
    env = _worker_env(job.noise)
    env_ss, pol_ss = trial_seeds(job.seed, 1)[0]
    obs = env.reset(seed=env_ss).observation["joint_angles"]
    total = 0.0
    n_total = job.warmup + job.steps
    uniforms = None
    theta = None
    if job.kind == "logistic":
        uniforms = BlockUniform([pol_ss], (spec.NUM_JOINTS,))
        theta = np.asarray(job.theta, dtype=np.float64).reshape(1, spec.NUM_JOINTS, -1)
    elif job.kind not in ("cycle", "grid"):
        raise ValueError(f"job kind {job.kind!r} is not cycle, grid or logistic")
    try:
        for t in range(n_total):
            if job.kind == "cycle":
                if t < len(job.prefix):
                    a = ACTIONS[job.prefix[t]]
                else:
                    a = ACTIONS[job.actions[(t - len(job.prefix)) % len(job.actions)]]
            elif job.kind == "grid":
                assert job.grid is not None
                g1, g2, q = job.grid
                qa = interp_grid(g1, g2, q, _angles_from_obs(obs)[None, :])
                a = ACTIONS[int(np.argmax(qa[0]))]
            else:
                assert theta is not None and uniforms is not None
                s = spec.features(obs[None, :])
                a = policy.sample(theta, s, uniforms.next())[0]
            ts = env.step(a)
            obs = ts.observation["joint_angles"]
            if t >= job.warmup:
                total += float(ts.reward)
    except RuntimeError as err:  # crawler.PhysicsFailure is a RuntimeError
        return {"mean": float("nan"), "error": str(err).splitlines()[0]}
    return {"mean": total / job.steps, "error": None}


def run_mujoco_jobs(jobs: Sequence[MujocoJob], workers: int = 2, chunksize: int = 8) -> list[dict]:
    """`run_mujoco_job` over a process pool (in order)."""
    if workers <= 1 or len(jobs) <= 1:
        return [run_mujoco_job(j) for j in jobs]
    import multiprocessing

    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with ctx.Pool(workers) as pool:
        return list(pool.imap(run_mujoco_job, jobs, chunksize=chunksize))

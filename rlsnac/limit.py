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
) -> GridSolution:
    """Average-reward value iteration of the kinematic crawler on a joint-angle grid."""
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
    ref = int(np.ravel_multi_index(interp_weights(g1, [spec.JOINT_HOME_DEG[0]])[0].tolist()
                                   + interp_weights(g2, [spec.JOINT_HOME_DEG[1]])[0].tolist(),
                                   (n1, n2)))
    res = relative_value_iteration(
        reward, expect, tol=tol, max_iter=max_iter, v0=v0, ref=ref, stop="span"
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

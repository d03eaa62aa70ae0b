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
  the cross-entropy method: each candidate is run as the stochastic policy (with
  motor noise) in the vectorized `KinematicCrawler`, with common random numbers
  (every candidate sees the same env and policy streams). The objective is very
  multimodal, so many independent CEM runs with a cheap evaluation come first,
  then one run polishes the best with a longer evaluation; each generation also
  tries its mean scaled out to the box (the near-deterministic policies, which
  do best, lie on its boundary). The best theta is re-run with fresh seeds
  (mean +- s.e. over trials).

MuJoCo simulator (`rlsnac.crawler`; its env advances the joint targets inside
`env.step`, so everything here steps envs, one per worker of a process pool):

* ``best_cycle``: every primitive binary action cycle up to a length L (a
  Lyndon word over the four actions: each cycle once up to rotation, none a
  repetition of a shorter one) is run open loop from the home pose, noise-free,
  and measured over whole periods after a warm-up of the targets' transient
  (computed exactly from the clipped motor) plus a few periods; seeded with the
  kinematic-optimal cycle, `crawler.CRAWL_GAIT` and the cycles that the
  deterministic replayed policies settle into, then improved by a best-first
  local search over one-step edits (substitute, insert or delete one step).
* ``best_cycle_noisy``: the best noise-free cycles re-run with motor noise over
  several seeds; the winner is re-measured with fresh seeds (mean +- s.e.).
* Replays (noise-free and noisy): the kinematic-optimal cycle open loop, the
  greedy policy of the noisy kinematic value iteration (on the measured joint
  angles), the kinematic best theta and its deterministic threshold limit.
* ``best_logistic``: the kinematic best theta refined by a short CEM in MuJoCo
  (with noise), re-measured with fresh seeds.

Deterministic replays are measured over whole periods of the cycle they settle
into: a gait's reward changes sign within a period, so a partial period biases
a mean by up to a few hundredths of a cm/step.

`known_limit(sim)` reads the committed values in `rlsnac/data/limits.json`
(written by `scripts/limit.py`), so plots can show fractions of the limit.
"""

from __future__ import annotations

import dataclasses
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
    """Runs a cycle open loop in `KinematicCrawler` from its first state.

    Returns the rewards, (trials, periods * len(cycle)).
    """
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
        # Each run's mean, and the mean with each joint's unit scaled out to the box (the
        # deterministic limit, where the best policies of this class tend to lie).
        cand = np.concatenate([cand, means[:, None, :], _scale_to_box(means)[:, None, :]], axis=1)
        scores = score(cand.reshape(-1, dim)).reshape(runs, population + 2)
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


def _scale_to_box(theta: np.ndarray) -> np.ndarray:
    """theta (..., 6) with each joint's three parameters scaled so the largest is +-100."""
    t = np.asarray(theta, dtype=np.float64).reshape(*np.shape(theta)[:-1], spec.NUM_JOINTS, -1)
    peak = np.abs(t).max(axis=-1, keepdims=True)
    scaled = np.where(peak > 0, t * (THETA_BOUND / np.where(peak > 0, peak, 1.0)), t)
    return scaled.reshape(np.shape(theta))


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
            cand,
            workers,
            seed=polish_ss,
            trials=polish_trials,
            steps=polish_steps,
            noise=noise,
            warmup=warmup,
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
        np.stack([best_theta] * 2),
        workers,
        seed=fresh_ss,
        trials=final_trials // 2,
        steps=final_steps,
        noise=noise,
        warmup=warmup,
    ).ravel()
    fresh_nf = evaluate_thetas(
        best_theta[None, :],
        seed=fresh_nf_ss,
        trials=8,
        steps=final_steps,
        noise=False,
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
    # Logistic CEM (see `logistic_cem`).
    cem_restarts: int = 24
    cem_iterations: int = 10
    cem_population: int = 24
    cem_elite: int = 5
    cem_trials: int = 8
    cem_steps: int = 500
    cem_polish_iterations: int = 15
    cem_polish_population: int = 32
    cem_polish_elite: int = 6
    cem_polish_trials: int = 32
    cem_polish_steps: int = 2000
    cem_final_trials: int = 128
    cem_final_steps: int = 5000
    cem_warmup: int = 100
    workers: int = 2

    def cem_kwargs(self) -> dict:
        names = [f.name for f in dataclasses.fields(self) if f.name.startswith("cem_")]
        return {n[len("cem_") :]: getattr(self, n) for n in names} | {"workers": self.workers}


#: `--quick`: coarser grids and a short search, for tests (a few seconds).
QUICK_KINEMATIC = KinematicSettings(
    resolutions_deg=(2.0, 1.0),
    quad_nodes=6,
    quad_check_nodes=8,
    vi_tol=1e-6,
    check_trials=32,
    check_steps=2000,
    cem_restarts=4,
    cem_iterations=4,
    cem_population=12,
    cem_elite=3,
    cem_trials=4,
    cem_steps=200,
    cem_polish_iterations=3,
    cem_polish_population=12,
    cem_polish_elite=3,
    cem_polish_trials=8,
    cem_polish_steps=400,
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
    cem = logistic_cem(seed=seeds["cem"], log=log, **settings.cem_kwargs())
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
    start = np.tile(spec.JOINT_HOME_DEG, (len(words), 1))
    if prefixes is not None:
        for k, pre in enumerate(prefixes):
            for a in pre:
                start[k] = next_angles(start[k], ACTIONS[a], np.zeros(2))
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


@dataclasses.dataclass(frozen=True)
class MujocoJob:
    """One evaluation in MuJoCo, run by a pool worker.

    kind: "cycle" (open loop: `prefix` once, then `actions` repeated), "grid" (the
    greedy policy of a `GridSolution`, given as g1, g2, q), "logistic" (theta,
    stochastic, policy uniforms from the job's seed) or "threshold" (theta's
    deterministic limit: a_i = +1 iff theta_i^T s > 0). The job returns the mean
    reward of steps warmup .. warmup + steps - 1 and, with `record`, every action
    taken (as indices into `ACTIONS`) and every step's reward.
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
    record: bool = False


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
    """Runs one `MujocoJob`; {"mean", "error" (None or the failure message), "actions",
    "rewards"} (the last two empty unless `job.record`)."""
    if job.kind not in ("cycle", "grid", "logistic", "threshold"):
        raise ValueError(f"job kind {job.kind!r} is not cycle, grid, logistic or threshold")
    env = _worker_env(job.noise)
    env_ss, pol_ss = trial_seeds(job.seed, 1)[0]
    obs = env.reset(seed=env_ss).observation["joint_angles"]
    total = 0.0
    uniforms = BlockUniform([pol_ss], (spec.NUM_JOINTS,))
    theta = np.asarray(job.theta, dtype=np.float64).reshape(1, spec.NUM_JOINTS, -1)
    taken: list[int] = []
    rewards: list[float] = []
    try:
        for t in range(job.warmup + job.steps):
            if job.kind == "cycle":
                if t < len(job.prefix):
                    k = job.prefix[t]
                else:
                    k = job.actions[(t - len(job.prefix)) % len(job.actions)]
                a = ACTIONS[k]
            elif job.kind == "grid":
                assert job.grid is not None
                g1, g2, q = job.grid
                qa = interp_grid(g1, g2, q, _angles_from_obs(obs)[None, :])
                a = ACTIONS[int(np.argmax(qa[0]))]
            else:
                s = spec.features(obs[None, :])
                if job.kind == "logistic":
                    a = policy.sample(theta, s, uniforms.next())[0]
                else:
                    a = np.where((theta * s[:, None, :]).sum(axis=-1)[0] > 0, 1.0, -1.0)
            if job.record:
                taken.append(_action_index(a))
            ts = env.step(a)
            obs = ts.observation["joint_angles"]
            if job.record:
                rewards.append(float(ts.reward))
            if t >= job.warmup:
                total += float(ts.reward)
    except RuntimeError as err:  # crawler.PhysicsFailure is a RuntimeError
        return {
            "mean": float("nan"),
            "error": str(err).splitlines()[0],
            "actions": taken,
            "rewards": rewards,
        }
    return {"mean": total / job.steps, "error": None, "actions": taken, "rewards": rewards}


def run_mujoco_jobs(jobs: Sequence[MujocoJob], workers: int = 2, chunksize: int = 8) -> list[dict]:
    """`run_mujoco_job` over a process pool (in order)."""
    if workers <= 1 or len(jobs) <= 1:
        return [run_mujoco_job(j) for j in jobs]
    import multiprocessing

    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with ctx.Pool(workers) as pool:
        return list(pool.imap(run_mujoco_job, jobs, chunksize=chunksize))


def _int_seed(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, np.uint32)[0])


#: An open-loop gait: (prefix, cycle), as action indices; the prefix is run once from the
#: home pose, then the cycle repeats. Without a prefix the cycle is canonical (its
#: smallest rotation); with one, its rotation matters and is kept.
Gait = tuple[tuple[int, ...], tuple[int, ...]]


def _cycle_jobs(
    gaits: Sequence[Gait],
    *,
    noise: bool,
    seeds: Sequence[int],
    extra_warmup_periods: int,
    min_measure_steps: int,
) -> list[MujocoJob]:
    """One job per (gait, seed): the prefix, the targets' transient plus a few periods as
    warm-up, then whole periods measured (at least two, at least `min_measure_steps`)."""
    trans = target_transient([w for _, w in gaits], [pre for pre, _ in gaits])
    jobs = []
    for (pre, w), tr in zip(gaits, trans, strict=True):
        length = len(w)
        warm = len(pre) + (int(tr) + extra_warmup_periods) * length
        periods = max(2, math.ceil(min_measure_steps / length))
        for sd in seeds:
            jobs.append(
                MujocoJob(
                    "cycle",
                    int(sd),
                    noise,
                    warm,
                    periods * length,
                    actions=tuple(w),
                    prefix=tuple(pre),
                )
            )
    return jobs


def _neighbours(gait: Gait, max_len: int) -> set[Gait]:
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


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    max_len: int = 8
    """Every primitive cycle up to this length is run (noise-free)."""
    extra_warmup_periods: int = 2
    min_measure_steps: int = 24
    local_search_rounds: int = 12
    local_search_top: int = 6
    """Each round expands (all one-step edits of) the best cycles not expanded yet."""
    local_search_max_len: int = 20
    noisy_top: int = 24
    noisy_trials: int = 16
    noisy_steps: int = 400
    noisy_warmup: int = 50
    replay_trials: int = 8
    replay_steps: int = 500
    replay_warmup: int = 50
    vi_resolution_deg: float = 0.5
    cem_iterations: int = 10
    cem_population: int = 16
    cem_elite: int = 4
    cem_trials: int = 4
    cem_steps: int = 300
    cem_std: float = 10.0
    workers: int = 2


QUICK_MUJOCO = MujocoSettings(
    max_len=4,
    extra_warmup_periods=1,
    min_measure_steps=12,
    local_search_rounds=1,
    local_search_top=1,
    local_search_max_len=13,
    noisy_top=3,
    noisy_trials=2,
    noisy_steps=60,
    noisy_warmup=20,
    replay_trials=2,
    replay_steps=60,
    replay_warmup=20,
    vi_resolution_deg=2.0,
    cem_iterations=0,
)


def _cycle_row(gait: Gait, value: float, **extra) -> dict:
    pre, word = gait
    return {
        "value": value,
        "length": len(word),
        "actions": [[int(a) for a in ACTIONS[k]] for k in word],
        "prefix": [[int(a) for a in ACTIONS[k]] for k in pre],
        "action_indices": [int(k) for k in word],
        "prefix_indices": [int(k) for k in pre],
    } | extra


def _load_kinematic_theta(path: str | os.PathLike | None) -> tuple[list | None, str]:
    """The best logistic theta of a kinematic run: from `path` (a `--json` of
    `--sim kinematic`), else from the committed limits, else None."""
    if path is not None:
        with open(path) as f:
            data = json.load(f)
        return data["logistic"]["theta"], str(path)
    try:
        with open(LIMITS_FILE) as f:
            entry = json.load(f).get("kinematic", {})
    except (OSError, json.JSONDecodeError):
        return None, ""
    theta = entry.get("logistic_theta")
    return theta, (str(LIMITS_FILE) if theta is not None else "")


def mujoco_limits(
    settings: MujocoSettings = MujocoSettings(),
    seed: int = 0,
    kinematic_json: str | os.PathLike | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Best open-loop cycles in MuJoCo, with and without noise, the kinematic policies
    replayed, and the best logistic theta (see the module docstring), as a JSON-ready dict.

    Steps: (1) every primitive cycle up to `max_len` plus seeded ones (the kinematic
    optimum, `crawler.CRAWL_GAIT`), noise-free; (2) the kinematic policies replayed
    (open-loop kinematic cycle, greedy noisy-VI policy, logistic theta and its
    deterministic threshold limit); (3) a short CEM over theta in MuJoCo from the
    kinematic theta; (4) the cycles the deterministic replayed policies settle into are
    added; (5) best-first local search by one-step edits; (6) the best cycles with noise.
    """
    t0 = time.perf_counter()
    names = ["noisy_search", "noisy_fresh", "replay", "cem_crn", "cem_sample", "cem_fresh"]
    seeds = _child_seeds(seed, names)
    workers = settings.workers

    def say(msg: str) -> None:
        if log is not None:
            log(msg)

    evaluated: dict[Gait, float] = {}
    sources: dict[Gait, str] = {}

    def run_gaits(ws) -> None:
        ws = sorted({w for w in ws if w not in evaluated})
        if not ws:
            return
        jobs = _cycle_jobs(
            ws,
            noise=False,
            seeds=[0],
            extra_warmup_periods=settings.extra_warmup_periods,
            min_measure_steps=settings.min_measure_steps,
        )
        for w, res in zip(ws, run_mujoco_jobs(jobs, workers), strict=True):
            evaluated[w] = res["mean"] if res["error"] is None else -math.inf

    # 1. Every primitive cycle up to max_len, noise-free (MuJoCo is deterministic).
    t_step = time.perf_counter()
    nf_kin = noise_free_limit()
    kin_gait: Gait = (
        (),
        canonical_cycle([_action_index(row["action"]) for row in nf_kin["cycle"]]),
    )
    sources[kin_gait] = "kinematic-optimal cycle"
    try:
        from rlsnac.crawler import CRAWL_GAIT

        crawl = canonical_cycle([_action_index(a) for a in CRAWL_GAIT])
        sources[((), crawl)] = "crawler.CRAWL_GAIT"
    except ImportError:  # pragma: no cover - the constant is optional
        pass
    words = lyndon_words(len(ACTIONS), settings.max_len)
    run_gaits([((), w) for w in words] + list(sources))
    say(
        f"  {len(words)} primitive cycles of length <= {settings.max_len} (+ {len(sources)} "
        f"seeded) in {time.perf_counter() - t_step:.0f} s; best "
        f"{max(evaluated.values()):.4f} cm/step"
    )

    # 2. Replays of the kinematic policies.
    replay_ints = [_int_seed(s) for s in seeds["replay"].spawn(settings.replay_trials)]
    sol = solve_grid(settings.vi_resolution_deg)
    theta, theta_source = _load_kinematic_theta(kinematic_json)
    if theta is None:
        say("  no kinematic logistic theta on file: running a short kinematic CEM")
        cem = logistic_cem(
            seed=seeds["cem_sample"],
            restarts=8,
            iterations=6,
            polish_iterations=4,
            final_trials=8,
            final_steps=500,
            workers=workers,
        )
        theta, theta_source = cem["theta"], "short kinematic CEM (no kinematic run on file)"
    kin_theta = tuple(float(x) for x in np.ravel(theta))
    prefix = tuple(_action_index(row["action"]) for row in nf_kin["prefix"])
    kin_actions = tuple(_action_index(row["action"]) for row in nf_kin["cycle"])
    policies = {
        "kinematic_cycle": dict(kind="cycle", actions=kin_actions, prefix=prefix),
        "vi_policy": dict(kind="grid", grid=(sol.g1, sol.g2, sol.q)),
        "kinematic_logistic": dict(kind="logistic", theta=kin_theta),
        "kinematic_threshold": dict(kind="threshold", theta=kin_theta),
    }
    replays: dict[str, dict] = {}
    settled: dict[str, Gait | None] = {}

    def replay(name: str, kw: dict, sds_noisy: list[int]) -> dict:
        row = {}
        for noise in (False, True):
            stochastic = noise or kw["kind"] == "logistic"
            sds = sds_noisy if stochastic else sds_noisy[:1]
            warm, steps = settings.replay_warmup, settings.replay_steps
            if kw["kind"] == "cycle":  # whole periods, from the cycle's first step
                length = len(kw["actions"])
                warm = len(kw["prefix"]) + max(2, math.ceil(warm / length)) * length
                steps = max(1, steps // length) * length
            jobs = [
                MujocoJob(
                    seed=sd,
                    noise=noise,
                    warmup=warm,
                    steps=steps,
                    record=not stochastic,
                    **kw,
                )
                for sd in sds
            ]
            out = run_mujoco_jobs(jobs, workers, chunksize=1)
            st = _mean_se([r["mean"] for r in out]) | {"trials": len(sds)}
            st["errors"] = [r["error"] for r in out if r["error"] is not None]
            if not stochastic and kw["kind"] != "cycle":
                gait = settled_gait(out[0]["actions"])
                settled[name] = gait
                if gait is not None and out[0]["error"] is None:
                    # Whole periods only: the reward varies a lot within a gait cycle.
                    n = (steps // len(gait[1])) * len(gait[1])
                    st["mean"] = float(np.mean(out[0]["rewards"][-n:]))
                    st["whole_periods"] = n // len(gait[1])
                st["settled_cycle"] = None if gait is None else _cycle_row(gait, st["mean"])
            row["noisy" if noise else "noise_free"] = st
        say(
            f"  replay {name}: noise-free {row['noise_free']['mean']:.4f}, with noise "
            f"{_fmt_pm(row['noisy'])} cm/step"
        )
        return row

    for name, kw in policies.items():
        replays[name] = replay(name, kw, replay_ints)

    # 3. Logistic: the kinematic theta, refined by a short CEM in MuJoCo.
    best_theta = np.array(kin_theta)
    cem_info: dict = {"iterations": settings.cem_iterations}
    if settings.cem_iterations > 0:
        crn = [_int_seed(s) for s in seeds["cem_crn"].spawn(settings.cem_trials)]

        def score(cand: np.ndarray) -> np.ndarray:
            jobs = [
                MujocoJob(
                    "logistic",
                    sd,
                    True,
                    settings.replay_warmup,
                    settings.cem_steps,
                    theta=tuple(float(x) for x in c),
                )
                for c in cand
                for sd in crn
            ]
            out = run_mujoco_jobs(jobs, workers, chunksize=1)
            means = np.array([r["mean"] for r in out]).reshape(len(cand), -1).mean(axis=1)
            return np.nan_to_num(means, nan=-np.inf)

        history: list[dict] = []
        rng = np.random.Generator(np.random.PCG64(seeds["cem_sample"]))
        start_score = float(score(best_theta[None, :])[0])
        cem_theta, cem_score, _, _ = _cem(
            best_theta[None, :],
            np.full((1, best_theta.size), settings.cem_std),
            score,
            rng,
            iterations=settings.cem_iterations,
            population=settings.cem_population,
            elite=settings.cem_elite,
            min_std=1.0,
            stage="mujoco",
            history=history,
            log=log,
        )
        if cem_score > start_score:
            best_theta = cem_theta
        cem_info |= {"score": cem_score, "start_score": start_score, "history": history}
    fresh_ints = [_int_seed(s) for s in seeds["cem_fresh"].spawn(settings.replay_trials)]
    best_theta_t = tuple(float(x) for x in best_theta)
    logistic_row = replay("best_logistic", dict(kind="logistic", theta=best_theta_t), fresh_ints)
    threshold_row = replay("best_threshold", dict(kind="threshold", theta=best_theta_t), fresh_ints)

    # 4. The gaits the deterministic policies settle into, as open-loop candidates: their
    # transient as the prefix (it sets where a joint without net drift oscillates), and
    # also without it.
    for name, gait in settled.items():
        if gait is not None:
            sources.setdefault(gait, f"settled gait of {name} (noise-free), with its transient")
            sources.setdefault(((), canonical_cycle(gait[1])), f"settled cycle of {name}")
    run_gaits(list(sources))

    # 5. Best-first local search: one-step edits of the best cycles not expanded yet.
    t_step = time.perf_counter()
    expanded: set[Gait] = set()
    for rnd in range(settings.local_search_rounds):
        ranked = sorted(evaluated, key=evaluated.get, reverse=True)
        todo = [w for w in ranked[: settings.local_search_top] if w not in expanded]
        if not todo:
            break
        expanded |= set(todo)
        cand: set[Gait] = set()
        for w in todo:
            cand |= _neighbours(w, settings.local_search_max_len)
        n_new = len(cand - set(evaluated))
        run_gaits(cand)
        say(
            f"  local search round {rnd + 1}: {n_new} new cycles, best "
            f"{max(evaluated.values()):.4f} cm/step"
        )
    ranked = sorted(evaluated, key=evaluated.get, reverse=True)
    best_gait = ranked[0]
    say(f"  local search {time.perf_counter() - t_step:.0f} s; {len(evaluated)} cycles in all")

    # 6. With noise: the best noise-free cycles and the kinematic one, several seeds each.
    noisy_gaits = list(dict.fromkeys(ranked[: settings.noisy_top] + [kin_gait]))
    noisy_ints = [_int_seed(s) for s in seeds["noisy_search"].spawn(settings.noisy_trials)]

    def noisy_jobs(g: Gait, sds: list[int]) -> list[MujocoJob]:
        # Whole periods: open loop, every trial is at the same phase of the gait.
        pre, w = g
        warm = len(pre) + math.ceil(settings.noisy_warmup / len(w)) * len(w)
        steps = max(1, settings.noisy_steps // len(w)) * len(w)
        return [MujocoJob("cycle", sd, True, warm, steps, actions=w, prefix=pre) for sd in sds]

    res = run_mujoco_jobs([j for g in noisy_gaits for j in noisy_jobs(g, noisy_ints)], workers)
    noisy_means = np.array([r["mean"] for r in res]).reshape(len(noisy_gaits), -1)
    noisy_rank = np.argsort(-np.nan_to_num(noisy_means.mean(axis=1), nan=-np.inf))
    best_noisy_gait = noisy_gaits[int(noisy_rank[0])]
    fresh_ints = [_int_seed(s) for s in seeds["noisy_fresh"].spawn(settings.noisy_trials)]
    fresh = run_mujoco_jobs(noisy_jobs(best_noisy_gait, fresh_ints), workers)
    fresh_stats = _mean_se([r["mean"] for r in fresh])
    say(
        f"  best cycle with noise: {_fmt_pm(fresh_stats)} cm/step (fresh seeds; "
        f"length {len(best_noisy_gait[1])})"
    )

    best_cycle_value = evaluated[best_gait]
    noisy_rows = [
        _cycle_row(
            noisy_gaits[int(k)],
            float(np.nanmean(noisy_means[k])),
            se=_mean_se(noisy_means[k])["se"],
            noise_free=evaluated[noisy_gaits[int(k)]],
        )
        for k in noisy_rank
    ]
    return {
        "sim": "mujoco",
        "units": "cm per control step",
        "best_cycle": best_cycle_value,
        "best_cycle_noisy": fresh_stats["mean"],
        "best_logistic": logistic_row["noisy"]["mean"],
        "cycle": _cycle_row(best_gait, best_cycle_value, source=sources.get(best_gait, "search")),
        "cycle_noisy": _cycle_row(
            best_noisy_gait,
            fresh_stats["mean"],
            se=fresh_stats["se"],
            trials=settings.noisy_trials,
            steps=settings.noisy_steps,
            noise_free=evaluated[best_noisy_gait],
        ),
        "logistic": {
            "theta": np.reshape(best_theta_t, (spec.NUM_JOINTS, -1)).tolist(),
            "kinematic_theta": np.reshape(kin_theta, (spec.NUM_JOINTS, -1)).tolist(),
            "kinematic_theta_source": theta_source,
            "noisy": logistic_row["noisy"],
            "noise_free": logistic_row["noise_free"],
            "threshold": threshold_row,
            "cem": cem_info,
        },
        "top_cycles": [_cycle_row(w, evaluated[w], source=sources.get(w)) for w in ranked[:20]],
        "noisy_cycles": noisy_rows,
        "replays": replays,
        "cycles_evaluated": len(evaluated),
        "model_sha256": mujoco_model_hash(),
        "seeded_cycles": [
            {"prefix": list(pre), "cycle": list(w), "source": why}
            for (pre, w), why in sources.items()
        ],
        "seed": seed,
        "seeds": {name: list(ss.spawn_key) for name, ss in seeds.items()},
        "settings": dataclasses.asdict(settings),
        "wall_time_s": time.perf_counter() - t0,
    }


def mujoco_model_hash() -> dict[str, str]:
    """sha256 of the MuJoCo model and task files, so stored MuJoCo limits can be traced
    to (and checked against) the model they were computed for."""
    import hashlib

    from rlsnac import crawler

    out = {}
    for path in (Path(crawler.MODEL_PATH), Path(crawler.__file__)):
        out[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _action_index(action: Sequence[float]) -> int:
    a = np.asarray(action, dtype=np.float64)
    hit = np.nonzero((ACTIONS == a).all(axis=1))[0]
    if hit.size != 1:
        raise ValueError(f"action {list(action)} is not one of {ACTIONS.tolist()}")
    return int(hit[0])


# --------------------------------------------------------------------------------------------
# Committed limits.


def known_limit(sim: str, noise: bool = True) -> float | None:
    """The best achievable velocity (cm/step) found for `sim`, from `rlsnac/data/limits.json`.

    With `noise` (the paper's setting): the kinematic noisy limit, or for MuJoCo the best
    of the noisy cycle, logistic and replayed policies. Without: the noise-free limit
    (kinematic, exact) or best noise-free cycle (MuJoCo). None if nothing is on file.
    """
    if sim not in SIMS:
        raise ValueError(f"sim={sim!r} is not one of {', '.join(SIMS)}")
    try:
        with open(LIMITS_FILE) as f:
            entry = json.load(f).get(sim)
    except (OSError, json.JSONDecodeError):
        return None
    if not entry:
        return None
    value = entry.get("limit" if noise else "limit_noise_free")
    return None if value is None else float(value)


def limits_entry(result: dict) -> dict:
    """The summary of a `kinematic_limits` / `mujoco_limits` result kept in limits.json."""
    if result["sim"] == "kinematic":
        return {
            "limit": result["limit_noisy"],
            "limit_noise_free": result["limit_noise_free"],
            "limit_noisy": result["limit_noisy"],
            "limit_noisy_simulated": result["limit_noisy_simulated"],
            "limit_logistic": result["limit_logistic"],
            "logistic_theta": result["logistic"]["theta"],
            "noise_free_cycle": result["noise_free"]["cycle"],
            "seed": result["seed"],
            "settings": result["settings"],
        }
    policies = dict(result["replays"]) | {
        "best_threshold": result["logistic"]["threshold"],
        "best_logistic": {k: result["logistic"][k] for k in ("noisy", "noise_free")},
    }
    noisy = {"best_cycle_noisy": result["best_cycle_noisy"]} | {
        k: r["noisy"]["mean"] for k, r in policies.items()
    }
    noise_free = {"best_cycle": result["best_cycle"]} | {
        k: r["noise_free"]["mean"] for k, r in policies.items()
    }
    best_noisy = max(noisy, key=lambda k: -math.inf if math.isnan(noisy[k]) else noisy[k])
    best_nf = max(
        noise_free, key=lambda k: -math.inf if math.isnan(noise_free[k]) else noise_free[k]
    )
    return {
        "limit": noisy[best_noisy],
        "limit_source": best_noisy,
        "limit_noise_free": noise_free[best_nf],
        "limit_noise_free_source": best_nf,
        "best_cycle": result["best_cycle"],
        "best_cycle_noisy": result["best_cycle_noisy"],
        "best_logistic": result["best_logistic"],
        "cycle": result["cycle"]["actions"],
        "cycle_prefix": result["cycle"]["prefix"],
        "cycle_noisy": result["cycle_noisy"]["actions"],
        "cycle_noisy_prefix": result["cycle_noisy"]["prefix"],
        "best_logistic_noise_free": result["logistic"]["noise_free"]["mean"],
        "model_sha256": result["model_sha256"],
        "best_logistic_theta": result["logistic"]["theta"],
        "replays": {
            k: {"noise_free": v["noise_free"]["mean"], "noisy": v["noisy"]["mean"]}
            for k, v in result["replays"].items()
        }
        | {
            "best_threshold": {
                "noise_free": result["logistic"]["threshold"]["noise_free"]["mean"],
                "noisy": result["logistic"]["threshold"]["noisy"]["mean"],
            }
        },
        "seed": result["seed"],
        "settings": result["settings"],
    }


# --------------------------------------------------------------------------------------------
# Command line (`scripts/limit.py`).


def _parser():
    # The project's one-line, exit-2 argparse and its integer checks (rlsnac.cli).
    from rlsnac.cli._args import Parser, nonneg_int, positive_int

    p = Parser(
        prog="limit.py",
        description="The best achievable average forward velocity (cm per control step) of "
        "the crawler in each simulator; see rlsnac/limit.py for the methods.",
    )
    p.add_argument("--sim", choices=SIMS, required=True, help="simulator")
    p.add_argument("--json", type=Path, default=None, help="write the full result here")
    p.add_argument("--quick", action="store_true", help="coarse settings (a few seconds)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (0)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes (2)")
    p.add_argument(
        "--max-len",
        type=positive_int,
        default=None,
        help="mujoco: run every primitive cycle up to this length (8; 4 with --quick)",
    )
    p.add_argument(
        "--kinematic-json",
        type=Path,
        default=None,
        help="mujoco: take the logistic theta from this --sim kinematic --json file "
        "(default: the committed rlsnac/data/limits.json)",
    )
    p.add_argument(
        "--update-limits",
        action="store_true",
        help=f"store the result's summary under the sim's key in {LIMITS_FILE.name}",
    )
    return p


def _fmt_pm(stats: dict, digits: int = 4) -> str:
    return f"{stats['mean']:.{digits}f} ± {stats['se']:.{digits}f}"


def format_kinematic(r: dict) -> str:
    """A readable table of a `kinematic_limits` result."""
    nf, noisy, lg = r["noise_free"], r["noisy"], r["logistic"]
    lines = [
        "Kinematic crawler: best average forward velocity, cm per control step",
        "",
        f"noise-free, exact (Karp max mean cycle, {nf['n_states']} reachable states): "
        f"{nf['value']:.6f}",
        f"  cycle, {len(nf['cycle'])} steps (reached from (15.5, -55) by "
        f"{len(nf['prefix'])} steps):",
        "    shoulder  elbow    action    reward",
    ]
    for row, rew in zip(nf["cycle"], nf["cycle_rewards"], strict=True):
        (j1, j2), (a1, a2) = row["angles_deg"], row["action"]
        lines.append(f"    {j1:7.1f} {j2:7.1f}   ({a1:+d}, {a2:+d})  {rew:8.4f}")
    lines += [
        "",
        f"with noise eps ~ U[-{noisy['noise_deg']:g}, {noisy['noise_deg']:g}] deg "
        f"(relative value iteration): {noisy['value']:.5f}",
        "    grid deg   points    quad   gain at start   bounds               iters   time",
    ]
    for row in noisy["grid_convergence"] + [noisy["quadrature_check"]]:
        shape = "x".join(str(n) for n in row["grid_shape"])
        lines.append(
            f"    {row['resolution_deg']:8.3g}   {shape:>8s}  {row['quad_nodes']:2d}^2  "
            f"{row['gain_start']:13.5f}   [{row['gain_lower']:.5f}, {row['gain_upper']:.5f}]"
            f"  {row['iterations']:5d}  {row['time_s']:5.1f} s"
        )
    sim = noisy["simulated"]
    lines += [
        f"  greedy policy of the finest grid in KinematicCrawler: {_fmt_pm(sim, 5)} "
        f"({sim['trials']} trials x {sim['steps']} steps after {sim['warmup']})",
        "",
        f"logistic policy class, theta in [-100, 100]^6 (CEM): {lg['value']:.4f} ± "
        f"{lg['se']:.4f} with noise, {_fmt_pm(lg['noise_free'])} without",
        "  theta = " + json.dumps(np.round(np.array(lg["theta"]), 2).tolist()),
        "",
        f"seed {r['seed']}, wall time {r['wall_time_s']:.1f} s",
    ]
    return "\n".join(lines)


def _actions_str(actions: list) -> str:
    return " ".join(f"({a1:+d},{a2:+d})" for a1, a2 in actions)


def format_mujoco(r: dict) -> str:
    """A readable table of a `mujoco_limits` result."""
    c, cn, lg = r["cycle"], r["cycle_noisy"], r["logistic"]

    def pre(row: dict) -> str:
        return f" after a {len(row['prefix'])}-step prefix" if row["prefix"] else ""

    lines = [
        "MuJoCo crawler: best average forward velocity, cm per control step",
        "",
        f"open-loop cycles: {r['cycles_evaluated']} evaluated (all primitive cycles up to "
        f"length {r['settings']['max_len']}, seeded ones, then one-step edits)",
        f"  best noise-free: {c['value']:.4f}  ({c['length']} steps{pre(c)}) "
        f"{_actions_str(c['actions'])}",
        f"  best with noise: {cn['value']:.4f} ± {cn['se']:.4f} ({cn['length']} steps{pre(cn)}, "
        f"{cn['noise_free']:.4f} noise-free) {_actions_str(cn['actions'])}",
        "  top cycles without noise:",
    ]
    for row in r["top_cycles"][:8]:
        lines.append(f"    {row['value']:.4f}  {_actions_str(row['actions'])}{pre(row)}")
    lines += ["", "replayed policies          noise-free      with noise"]
    for name, row in r["replays"].items():
        nf = row["noise_free"]
        nf_txt = f"{nf['mean']:.4f}" if nf["trials"] == 1 else _fmt_pm(nf)
        lines.append(f"  {name:22s}  {nf_txt:>15s}  {_fmt_pm(row['noisy']):>15s}")
    lines.append(
        f"  {'best logistic theta':22s}  {_fmt_pm(lg['noise_free']):>15s}  "
        f"{_fmt_pm(lg['noisy']):>15s}"
    )
    th = lg["threshold"]
    lines.append(
        f"  {'  its threshold limit':22s}  {th['noise_free']['mean']:>15.4f}  "
        f"{_fmt_pm(th['noisy']):>15s}"
    )
    lines += [
        "  theta = " + json.dumps(np.round(np.array(lg["theta"]), 2).tolist()),
        "",
        f"seed {r['seed']}, wall time {r['wall_time_s']:.1f} s",
    ]
    return "\n".join(lines)


def update_limits_file(result: dict, path: str | os.PathLike = LIMITS_FILE) -> None:
    """Stores `limits_entry(result)` under the result's sim in `path` (atomically)."""
    from rlsnac.io import write_json_atomic

    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        data = {}
    data[result["sim"]] = limits_entry(result) | {"units": "cm per control step"}
    write_json_atomic(path, data)


def main(argv: list[str] | None = None) -> int:
    """`scripts/limit.py`; returns the exit status."""
    import sys

    from rlsnac.errors import UsageError
    from rlsnac.io import write_json_atomic

    parser = _parser()
    try:
        args = parser.parse_args(argv)
        if args.json is not None and args.json.is_dir():
            raise UsageError(f"--json {args.json} is a directory; expected a file path")
        if args.update_limits and args.quick:
            raise UsageError("--update-limits with --quick would store coarse values; drop one")
        if args.sim == "kinematic" and (args.max_len is not None or args.kinematic_json):
            bad = "--max-len" if args.max_len is not None else "--kinematic-json"
            raise UsageError(f"{bad} applies to --sim mujoco, not kinematic")
        if args.kinematic_json is not None and not args.kinematic_json.is_file():
            raise UsageError(f"--kinematic-json {args.kinematic_json} is not a file")
    except UsageError as err:
        print(f"{parser.prog}: error: {err}", file=sys.stderr)
        return 2

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.sim == "kinematic":
        settings = QUICK_KINEMATIC if args.quick else KinematicSettings()
        settings = dataclasses.replace(settings, workers=args.workers)
        result = kinematic_limits(settings, seed=args.seed, log=log)
        text = format_kinematic(result)
    else:
        settings_m = QUICK_MUJOCO if args.quick else MujocoSettings()
        settings_m = dataclasses.replace(settings_m, workers=args.workers)
        if args.max_len is not None:
            settings_m = dataclasses.replace(settings_m, max_len=args.max_len)
        result = mujoco_limits(
            settings_m, seed=args.seed, kinematic_json=args.kinematic_json, log=log
        )
        text = format_mujoco(result)
    result["quick"] = bool(args.quick)
    print(text)
    if args.json is not None:
        write_json_atomic(args.json, result)
    if args.update_limits:
        update_limits_file(result)
    return 0

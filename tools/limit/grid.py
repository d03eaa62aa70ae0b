"""Kinematic crawler with motor noise: average-reward value iteration on a joint grid.

``limit_noisy`` (eps_i ~ U[-4, 4] deg, independent per joint and step).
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
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from rlsnac.core import robot
from rlsnac.core.seeding import trial_seeds
from rlsnac.experiments.limit.common import ACTIONS, mean_se
from rlsnac.sims.kinematic import DEFAULT_SUBSTEPS, KinematicCrawler, body_displacement, next_angles
from tools.limit.graph import relative_value_iteration
from tools.limit.progress import Progress

__all__ = [
    "GridSolution",
    "expected_reward",
    "interp_grid",
    "interp_weights",
    "joint_grid",
    "joint_transition",
    "simulate_grid_policy",
    "solve_grid",
]


def joint_grid(resolution_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid points of each joint: its range cut into equal cells of at most `resolution_deg`."""
    if not (math.isfinite(resolution_deg) and resolution_deg > 0):
        raise ValueError(f"resolution_deg={resolution_deg!r} is not a positive number")
    out = []
    for lo, hi in zip(robot.JOINT_LOWER_DEG, robot.JOINT_UPPER_DEG, strict=True):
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
    centre = points + direction * robot.STEP_DEG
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


def _may_touch(angles: np.ndarray, act: np.ndarray, noise_deg: float) -> np.ndarray:
    """Indices of the states from which move `act` may bring the tip to the ground (a
    lower bound on its height over the swept joint box is <= 0); elsewhere it earns 0."""
    far = next_angles(angles, act, np.full(2, noise_deg))
    near = next_angles(angles, act, np.full(2, -noise_deg))
    box_lo = np.minimum(angles, np.minimum(near, far))
    box_hi = np.maximum(angles, np.maximum(near, far))
    z_lb = (
        robot.SHOULDER_CM[1]
        + robot.UPPER_ARM_CM * np.sin(np.deg2rad(box_lo[:, 0]))
        + robot.FOREARM_CM * _min_sin_deg(box_lo.sum(axis=1), box_hi.sum(axis=1))
    )
    return np.nonzero(z_lb <= 1e-9)[0]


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
    per_chunk = max(1, chunk // len(eps))
    for a_idx, act in enumerate(ACTIONS):
        cand = _may_touch(angles, act, noise_deg)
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


def _grid_expectation(g1: np.ndarray, g2: np.ndarray, noise_deg: float):
    """V (n1 n2,) -> (n1 n2, 4) expected next value, as P1[a1] V P2[a2]^T per action."""
    n1, n2 = len(g1), len(g2)
    p1 = {d: joint_transition(g1, d, noise_deg) for d in (-1.0, 1.0)}
    p2t = {d: np.ascontiguousarray(joint_transition(g2, d, noise_deg).T) for d in (-1.0, 1.0)}

    def expect(v: np.ndarray) -> np.ndarray:
        vm = v.reshape(n1, n2)
        out = np.empty((n1, n2, len(ACTIONS)))
        for d1 in (-1.0, 1.0):
            left = p1[d1] @ vm
            for d2 in (-1.0, 1.0):
                a_idx = int(np.nonzero((ACTIONS[:, 0] == d1) & (ACTIONS[:, 1] == d2))[0][0])
                out[:, :, a_idx] = left @ p2t[d2]
        return out.reshape(n1 * n2, -1)

    return expect


def solve_grid(
    resolution_deg: float,
    *,
    noise_deg: float = robot.NOISE_DEG,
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
    expect = _grid_expectation(g1, g2, noise_deg)
    reward = expected_reward(g1, g2, noise_deg, quad_nodes, substeps).reshape(n1 * n2, -1)
    v0 = None
    if init is not None:  # start from the coarser solution, interpolated
        pts = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
        v0 = interp_grid(init.g1, init.g2, init.values, pts)
    home_1 = int(np.argmin(np.abs(g1 - robot.JOINT_HOME_DEG[0])))
    home_2 = int(np.argmin(np.abs(g2 - robot.JOINT_HOME_DEG[1])))
    res = relative_value_iteration(
        reward, expect, tol=tol, max_iter=max_iter, v0=v0, ref=home_1 * n2 + home_2, stop=stop
    )
    gain = res.gain.reshape(n1, n2)
    gain_start = float(interp_grid(g1, g2, gain, robot.JOINT_HOME_DEG[None, :])[0])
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
    progress: Progress | None = None,
) -> dict:
    """Runs the greedy policy of `sol` in `KinematicCrawler` from the mid-range start;
    per-trial mean reward after `warmup` steps, and its mean +- standard error."""
    sim = KinematicCrawler([s for s, _ in trial_seeds(seed, trials)], noise=noise)
    total = np.zeros(trials)
    ticks = Progress.of(progress).track(range(warmup + steps), warmup + steps, "greedy steps")
    for t in ticks:
        r = sim.step(sol.greedy_actions(sim.angles_deg, mode=mode))
        if t >= warmup:
            total += r
    return mean_se(total / steps) | {"trials": trials, "steps": steps, "warmup": warmup}

"""The kinematic crawler's limits (`rlsnac.sims.kinematic`), three numbers.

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
* ``limit_noisy``: value iteration on a joint-angle grid, see `tools.limit.grid`.
* ``limit_logistic``: the paper's policy class by the cross-entropy method, see
  `tools.limit.search`.

`kinematic_limits` computes all three, as a JSON-ready dict.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from rlsnac.core import robot
from rlsnac.experiments.limit.common import ACTIONS, child_seeds
from rlsnac.sims.kinematic import DEFAULT_SUBSTEPS, body_displacement, next_angles
from tools.limit.graph import cycle_mean, max_mean_cycle
from tools.limit.grid import GridSolution, simulate_grid_policy, solve_grid
from tools.limit.progress import Progress, time_left
from tools.limit.search import logistic_cem

__all__ = [
    "QUICK_KINEMATIC",
    "KinematicSettings",
    "ReachableGraph",
    "describe_cycle",
    "kinematic_limits",
    "noise_free_limit",
    "noisy_limit",
    "reachable_graph",
]


# --------------------------------------------------------------------------------------------
# Noise-free: the reachable graph.


@dataclasses.dataclass
class ReachableGraph:
    angles_deg: np.ndarray
    """(n, 2) reachable joint angles; node 0 is the start."""
    succ: np.ndarray
    """(n, 4) successor under `ACTIONS[a]`."""
    reward: np.ndarray
    """(n, 4) body displacement of that move, cm."""


def reachable_graph(
    start_deg: Sequence[float] = tuple(robot.JOINT_HOME_DEG),
    substeps: int = DEFAULT_SUBSTEPS,
) -> ReachableGraph:
    """Breadth-first search of the noise-free motor from `start_deg` with `next_angles`."""
    start = np.asarray(start_deg, dtype=np.float64)
    index = {tuple(start): 0}
    nodes = [start]
    succ_rows = []
    frontier = 0
    zeros = np.zeros((len(ACTIONS), robot.NUM_JOINTS))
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


# --------------------------------------------------------------------------------------------
# The whole computation.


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


def _refine_grids(settings: KinematicSettings, progress: Progress) -> list[GridSolution]:
    """The noisy value iteration on each grid of `settings.resolutions_deg`, each started
    from the previous (coarser) solution."""
    sols: list[GridSolution] = []
    # Each halving of the cell roughly quadruples the work (points; iterations fall).
    cost = [1.0 / r**2 for r in settings.resolutions_deg]
    t0 = time.perf_counter()
    for k, res in enumerate(settings.resolutions_deg):
        sol = solve_grid(
            res,
            quad_nodes=settings.quad_nodes,
            tol=settings.vi_tol,
            init=sols[-1] if sols else None,
        )
        sols.append(sol)
        left = time_left(time.perf_counter() - t0, sum(cost[: k + 1]), sum(cost))
        progress(
            f"  grid {res:g} deg {len(sol.g1)}x{len(sol.g2)}: gain {sol.gain_start:.5f} "
            f"[{sol.lower:.5f}, {sol.upper:.5f}] cm/step, {sol.iterations} iterations, "
            f"{sol.time_s:.1f} s" + ("" if k + 1 == len(cost) else f" (grids: {left})")
        )
    return sols


def noisy_limit(
    settings: KinematicSettings,
    seed: int | np.random.SeedSequence,
    log: Progress | Callable[[str], None] | None = None,
) -> tuple[dict, GridSolution]:
    """Grid refinement of the noisy value iteration and the simulated check of its policy."""
    t0 = time.perf_counter()
    progress = Progress.of(log)
    sols = _refine_grids(settings, progress)
    sol = sols[-1]
    quad = solve_grid(
        settings.resolutions_deg[0], quad_nodes=settings.quad_check_nodes, tol=settings.vi_tol
    )
    progress(
        f"  quadrature check at {quad.resolution_deg:g} deg with {quad.quad_nodes}^2 nodes: "
        f"{quad.gain_start:.5f} cm/step"
    )
    check = simulate_grid_policy(
        sol,
        seed=seed,
        trials=settings.check_trials,
        steps=settings.check_steps,
        warmup=settings.check_warmup,
        progress=progress,
    )
    progress(
        f"  greedy policy of the {sol.resolution_deg:g} deg grid in KinematicCrawler: "
        f"{check['mean']:.5f} +- {check['se']:.5f} cm/step "
        f"({check['trials']} trials x {check['steps']} steps)"
    )
    out = {
        "value": sol.gain_start,
        "grid_convergence": [_grid_row(s) for s in sols],
        "quadrature_check": _grid_row(quad),
        "simulated": check | {"policy": "argmax of bilinearly interpolated Q, finest grid"},
        "noise_deg": robot.NOISE_DEG,
        "method": "relative value iteration (aperiodicity transform tau = 0.5) on a joint-angle "
        "grid, exact hat-function integration of the uniform noise per joint, "
        "Gauss-Legendre product rule for the expected reward",
        "time_s": time.perf_counter() - t0,
    }
    return out, sol


def kinematic_limits(
    settings: KinematicSettings = KinematicSettings(),
    seed: int = 0,
    log: Progress | Callable[[str], None] | None = None,
) -> dict:
    """All three kinematic limits (see the module docstring), as a JSON-ready dict."""
    t0 = time.perf_counter()
    progress = Progress.of(log)
    seeds = child_seeds(seed, ["vi_check", "cem"])
    progress("[1/3] noise-free: Karp's maximum mean cycle on the reachable graph")
    nf = noise_free_limit()
    progress(f"  noise-free: {nf['n_states']} reachable states, best cycle {nf['value']:.6f}")
    progress(
        f"[2/3] with noise: value iteration on {len(settings.resolutions_deg)} grids, "
        "then its greedy policy simulated"
    )
    noisy, _ = noisy_limit(settings, seeds["vi_check"], progress)
    progress("[3/3] logistic policy class: cross-entropy search")
    cem = logistic_cem(seed=seeds["cem"], log=progress, **settings.cem_kwargs())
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

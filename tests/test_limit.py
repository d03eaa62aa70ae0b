"""The physical limit: the searches (tools/limit/: value iteration, oracles, CLI) and the
committed limits the package reads (`rlsnac.core.limits_file`)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rlsnac.core import limits_file, robot
from rlsnac.core.limits_file import known_limit
from rlsnac.core.seeding import trial_seeds
from rlsnac.experiments.limit.common import ACTIONS
from rlsnac.sims.kinematic import KinematicCrawler, body_displacement, next_angles
from tools.limit.cli import limit_main
from tools.limit.graph import (
    _tight_cycle,
    cycle_mean,
    max_mean_cycle,
    relative_value_iteration,
)
from tools.limit.grid import expected_reward, joint_grid, joint_transition, solve_grid
from tools.limit.jobs import MujocoJob, run_mujoco_job, run_mujoco_jobs
from tools.limit.kinematic import (
    QUICK_KINEMATIC,
    noise_free_limit,
    noisy_limit,
    reachable_graph,
)
from tools.limit.mujoco import QUICK_MUJOCO, mujoco_limits, settled_gait
from tools.limit.search import THETA_BOUND, _scale_to_box, evaluate_thetas

# --------------------------------------------------------------------------------------------
# Test-only references.


def graph_value_iteration(succ: np.ndarray, reward: np.ndarray, **kwargs):
    """`relative_value_iteration` on a deterministic graph (succ, reward as in
    `max_mean_cycle`), with the multichain-safe pointwise stop."""
    succ = np.asarray(succ, dtype=np.intp)
    reward = np.asarray(reward, dtype=np.float64)
    kwargs.setdefault("stop", "pointwise")
    return relative_value_iteration(reward, lambda v: v[succ], **kwargs)


def replay_cycle(cycle: list[dict], periods: int = 10) -> np.ndarray:
    """The rewards, (1, periods * len(cycle)), of a cycle run open loop and noise-free in
    `KinematicCrawler` from its first state."""
    sim = KinematicCrawler([s for s, _ in trial_seeds(0, 1)], noise=False)
    sim.angles_deg = np.array([cycle[0]["angles_deg"]], dtype=np.float64)
    acts = np.array([row["action"] for row in cycle], dtype=np.float64)
    return np.stack([sim.step(a[None, :]) for _ in range(periods) for a in acts], axis=1)


# --------------------------------------------------------------------------------------------
# Maximum mean cycle against a brute-force oracle.


def _brute_force_max_mean(succ: np.ndarray, reward: np.ndarray) -> float:
    """Enumerates every simple cycle (as node sequences through parallel edges, self-loops
    included) of a small graph and returns the largest mean reward."""
    n, m = succ.shape
    best = -math.inf

    def dfs(start, u, visited, total, length):
        nonlocal best
        for a in range(m):
            v = int(succ[u, a])
            w = total + reward[u, a]
            if v == start:
                best = max(best, w / (length + 1))
            elif v > start and v not in visited:  # each cycle from its smallest node
                dfs(start, v, visited | {v}, w, length + 1)

    for s in range(n):
        dfs(s, s, {s}, 0.0, 0)
    return best


@pytest.mark.parametrize("trial", range(40))
def test_max_mean_cycle_equals_brute_force_on_small_random_graphs(trial):
    rng = np.random.default_rng(trial)
    n = int(rng.integers(1, 8))
    m = int(rng.integers(1, 4))
    succ = rng.integers(0, n, size=(n, m))
    reward = rng.normal(size=(n, m))
    if trial % 4 == 0:
        reward = np.round(reward)  # ties
    oracle = _brute_force_max_mean(succ, reward)
    cyc = max_mean_cycle(succ, reward)
    assert cyc.value == pytest.approx(oracle, abs=1e-12)
    # The returned cycle is a real cycle of the graph with that mean.
    assert cycle_mean(succ, reward, cyc.nodes, cyc.actions) == pytest.approx(oracle, abs=1e-12)
    # The fallback cycle extraction (tight edges of the potentials) agrees too.
    tight = _tight_cycle(succ, reward, cyc.value)
    assert tight.value == pytest.approx(oracle, abs=1e-12)
    # Value iteration (multichain-safe) finds the same best gain.
    vi = graph_value_iteration(succ, reward, tol=1e-12)
    assert vi.converged
    assert vi.gain.max() == pytest.approx(oracle, abs=1e-8)


def test_cycle_mean_rejects_a_non_cycle():
    succ = np.array([[1], [0]])
    reward = np.zeros((2, 1))
    with pytest.raises(ValueError, match="does not follow"):
        cycle_mean(succ, reward, [0, 0], [0, 0])


# --------------------------------------------------------------------------------------------
# Kinematic, noise-free.


@pytest.fixture(scope="module")
def noise_free():
    return noise_free_limit()


def test_reachable_graph_is_closed_and_uses_the_exact_motor():
    g = reachable_graph()
    assert np.array_equal(g.angles_deg[0], robot.JOINT_HOME_DEG)
    zeros = np.zeros(2)
    for u in range(0, len(g.angles_deg), 7):
        for a, act in enumerate(ACTIONS):
            nxt = next_angles(g.angles_deg[u], act, zeros)
            assert np.array_equal(g.angles_deg[g.succ[u, a]], nxt)
            expect = body_displacement(g.angles_deg[u][None], nxt[None])[0]
            assert g.reward[u, a] == expect
    # Clipping puts states off the 12-degree lattice of the start.
    off = (g.angles_deg - robot.JOINT_HOME_DEG) % robot.STEP_DEG != 0
    assert off.any()
    # All states distinct.
    assert len({tuple(x) for x in g.angles_deg}) == len(g.angles_deg)


def test_noise_free_limit_equals_its_cycle_replayed_in_the_simulator(noise_free):
    rewards = replay_cycle(noise_free["cycle"], periods=3)
    assert rewards.mean() == pytest.approx(noise_free["value"], abs=1e-9)
    # And from the mid-range start: the printed prefix, then the cycle.
    sim = KinematicCrawler([s for s, _ in trial_seeds(3, 1)], noise=False)
    for row in noise_free["prefix"]:
        assert np.array_equal(sim.angles_deg[0], row["angles_deg"])
        sim.step(np.array([row["action"]], dtype=float))
    got = []
    for _ in range(2):
        for row in noise_free["cycle"]:
            assert np.array_equal(sim.angles_deg[0], row["angles_deg"])
            got.append(sim.step(np.array([row["action"]], dtype=float))[0])
    assert np.mean(got) == pytest.approx(noise_free["value"], abs=1e-9)
    assert noise_free["value"] > 0


def test_value_iteration_agrees_with_the_cycle_search(noise_free):
    g = reachable_graph()
    vi = graph_value_iteration(g.succ, g.reward, tol=1e-12)
    assert vi.converged
    assert vi.gain[0] == pytest.approx(noise_free["value"], abs=1e-8)
    # The grid VI without noise, on a 0.5-degree grid that holds every reachable state.
    sol = solve_grid(0.5, noise_deg=0.0, stop="pointwise", tol=1e-11)
    grid_pts = {(a, b) for a in sol.g1 for b in sol.g2}
    assert {tuple(x) for x in g.angles_deg} <= grid_pts
    assert sol.gain_start == pytest.approx(noise_free["value"], abs=1e-8)


# --------------------------------------------------------------------------------------------
# Kinematic, noisy.


def _expected_clip_uniform(lo, hi, a, b):
    """E[clip(U, lo, hi)] for U ~ U[a, b]."""
    w = b - a
    p_lo = np.clip((lo - a) / w, 0, 1)
    p_hi = np.clip((b - hi) / w, 0, 1)
    left, right = np.clip(a, lo, hi), np.clip(b, lo, hi)
    mid = (right**2 - left**2) / (2 * w)
    return p_lo * lo + p_hi * hi + mid


@pytest.mark.parametrize("res", [2.0, 1.0, 0.7])
@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_joint_transition_is_exact_for_linear_functions(res, joint, direction):
    pts = joint_grid(res)[joint]
    p = joint_transition(pts, direction, robot.NOISE_DEG)
    assert (p >= -1e-15).all()
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-12)
    # Linear interpolation reproduces f(y) = y, so P @ points = E[clip(next)] exactly.
    centre = pts + direction * robot.STEP_DEG
    expect = _expected_clip_uniform(
        pts[0], pts[-1], centre - robot.NOISE_DEG, centre + robot.NOISE_DEG
    )
    np.testing.assert_allclose(p @ pts, expect, atol=1e-10)


def test_expected_reward_skips_only_states_without_contact():
    g1, g2 = joint_grid(3.0)
    got = expected_reward(g1, g2, robot.NOISE_DEG, quad_nodes=3)
    xi, wq = np.polynomial.legendre.leggauss(3)
    xi, wq = robot.NOISE_DEG * xi, wq / 2
    rng = np.random.default_rng(0)
    for _ in range(60):
        i, k, a = rng.integers(len(g1)), rng.integers(len(g2)), rng.integers(4)
        j = np.array([g1[i], g2[k]])
        total = 0.0
        for e1, w1 in zip(xi, wq, strict=True):
            for e2, w2 in zip(xi, wq, strict=True):
                end = next_angles(j, ACTIONS[a], np.array([e1, e2]))
                total += w1 * w2 * body_displacement(j[None], end[None])[0]
        assert got[i, k, a] == pytest.approx(total, abs=1e-12)
    assert (got != 0).any() and (got == 0).any()


def test_noisy_value_iteration_policy_matches_the_continuous_simulator():
    out, sol = noisy_limit(QUICK_KINEMATIC, seed=11)
    rows = out["grid_convergence"]
    assert [r["resolution_deg"] for r in rows] == list(QUICK_KINEMATIC.resolutions_deg)
    for r in rows:
        assert r["converged"]
        assert r["gain_lower"] <= r["gain_start"] + 1e-9 <= r["gain_upper"] + 2e-9
    sim = out["simulated"]
    # The greedy policy in the real simulator earns what value iteration predicts (up to
    # Monte Carlo error and a small discretization error).
    assert abs(sim["mean"] - out["value"]) < 4 * sim["se"] + 0.005
    # Noise cannot help beyond the noise-free optimum by much, nor cost most of it.
    nf = noise_free_limit()["value"]
    assert 0.5 * nf < out["value"] < 1.1 * nf


def test_grid_policy_lookup_modes():
    sol = solve_grid(2.0, quad_nodes=3, tol=1e-5)
    pts = np.stack(np.meshgrid(sol.g1, sol.g2, indexing="ij"), axis=-1).reshape(-1, 2)
    best = ACTIONS[np.argmax(sol.q.reshape(-1, 4), axis=1)]
    # At grid points both lookups give the table's own argmax.
    np.testing.assert_array_equal(sol.greedy_actions(pts, mode="nearest"), best)
    np.testing.assert_array_equal(sol.greedy_actions(pts, mode="interp"), best)
    with pytest.raises(ValueError, match="mode"):
        sol.greedy_actions(pts, mode="cubic")


# --------------------------------------------------------------------------------------------
# Logistic policies.


def test_evaluate_thetas_uses_common_random_numbers_and_matches_a_single_run():
    rng = np.random.default_rng(1)
    theta = rng.uniform(-20, 20, size=(3, 2, 3))
    both = evaluate_thetas(theta, seed=5, trials=4, steps=50, warmup=5)
    one = evaluate_thetas(theta[1:2], seed=5, trials=4, steps=50, warmup=5)
    np.testing.assert_array_equal(both[1], one[0])
    same = evaluate_thetas(np.stack([theta[0]] * 2), seed=5, trials=4, steps=50)
    np.testing.assert_array_equal(same[0], same[1])


def test_scale_to_box_keeps_directions():
    theta = np.array([1.0, -2.0, 0.5, 0.0, 0.0, 0.0])
    out = _scale_to_box(theta)
    np.testing.assert_allclose(out[:3], [50.0, -100.0, 25.0])
    np.testing.assert_array_equal(out[3:], 0.0)


# --------------------------------------------------------------------------------------------
# The gait a deterministic MuJoCo replay settles into (its value is measured over it).


def test_settled_gait_finds_the_transient_and_the_period():
    acts = [3, 3, 3] + [0, 0, 2, 1] * 10
    assert settled_gait(acts) == ((3, 3, 3), (0, 0, 2, 1))
    # The periodic part starts as early as it can: here 2, 1 already belong to it.
    acts = [3, 2, 1] + [0, 0, 2, 1] * 10
    assert settled_gait(acts) == ((3,), (2, 1, 0, 0))
    assert settled_gait([1] * 30) == ((), (1,))
    assert settled_gait(list(range(4)) * 3) is None  # too short to tell


# --------------------------------------------------------------------------------------------
# Committed limits and the command line.


def test_the_policy_that_sets_the_limit_is_committed_and_replays_to_it():
    """A limit set by a learned policy names the policy, kept inside the package (a few kB,
    a one-trial run directory); its per-seed values average to the limit, and playing it
    again over its first seed gives that seed's value bit for bit. (The kinematic limit is
    computed, by value iteration: `scripts/limit.py --sim kinematic` derives its policy.)"""
    import rlsnac
    from rlsnac.experiments.limit.replay import policy_folder, replay_record

    data = json.loads(limits_file.LIMITS_FILE.read_text())
    sourced = {sim: e for sim, e in data.items() if e.get("limit_source")}
    assert "mujoco" in sourced and "limit_source" not in data["kinematic"]
    for sim, entry in sourced.items():
        rec = entry["replays"][entry["limit_source"]]
        folder = policy_folder(rec["policy"])
        assert not Path(rec["policy"]).is_absolute()
        assert folder.is_relative_to(Path(rlsnac.__file__).resolve().parent / "data")
        assert sum(f.stat().st_size for f in folder.iterdir()) < 400_000
        assert entry["limit"] == rec["noisy"] == pytest.approx(np.mean(rec["per_seed"]), 1e-12)
        assert rec["noisy_se"] == pytest.approx(
            np.std(rec["per_seed"], ddof=1) / math.sqrt(rec["seeds"]), 1e-9
        )
        assert replay_record(sim, rec, seeds=[0]) == rec["per_seed"][:1]


def test_known_limit_reads_the_committed_file(monkeypatch, tmp_path, noise_free):
    # The committed values (README, "How fast could it go?"), pinned.
    committed = {
        ("kinematic", True): 1.7421198767694266,
        ("kinematic", False): 1.7549692137482005,
        ("mujoco", True): 1.911031476518335,  # PPO's best, greedy (limit.py --replay --greedy)
        # None: the MuJoCo searches have not run under the pinned MuJoCo (docs/robot.md).
        ("mujoco", False): None,
    }
    for (sim, noise), value in committed.items():
        assert known_limit(sim, noise=noise) == value, (sim, noise)
    data = json.loads(limits_file.LIMITS_FILE.read_text())
    kin, mj = data["kinematic"], data["mujoco"]
    assert kin["limit"] == kin["limit_noisy"]
    # With noise the kinematic crawler cannot beat its exact noise-free best cycle; the
    # logistic class cannot beat the best policy; the simulated VI policy agrees with VI.
    assert kin["limit_logistic"] < kin["limit_noisy"] <= kin["limit_noise_free"]
    assert kin["limit_noisy_simulated"] == pytest.approx(kin["limit_noisy"], abs=1e-3)
    cycle = kin["noise_free_cycle"]
    assert len(cycle) == 12 and all(set(map(abs, c["action"])) == {1} for c in cycle)
    # MuJoCo: the limit is the best of what was found, and it names its source.
    assert mj["limit"] == mj["replays"][mj["limit_source"]]["noisy"]
    assert (mj["limit"], mj["limit_source"]) == limits_file.best_on_file(mj)
    assert mj["limit"] == max(r["noisy"] for r in mj["replays"].values())
    assert (np.abs(kin["logistic_theta"]) <= THETA_BOUND).all()
    # The committed noise-free kinematic limit is the exact one recomputed here.
    assert known_limit("kinematic", noise=False) == pytest.approx(noise_free["value"], abs=1e-9)
    assert known_limit("rabbit") is None  # a simulator with nothing on file yet
    monkeypatch.setattr(limits_file, "LIMITS_FILE", tmp_path / "missing.json")
    assert known_limit("kinematic") is None


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--sim", "rabbit"], "'rabbit'"),
        (["--sim", "kinematic", "--seed", "-3"], "'-3'"),
        (["--sim", "kinematic", "--seed", "x"], "'x'"),
        (["--sim", "mujoco", "--workers", "0"], "'0'"),
        (["--sim", "kinematic", "--max-len", "3"], "--max-len"),
        (["--sim", "kinematic", "--bogus"], "--bogus"),
        (["--sim", "kinematic", "--quick", "--update-limits"], "--update-limits"),
        (["--sim", "kinematic", "--backend", "ray"], "--sim mujoco"),
        (["--sim", "mujoco", "--address", "localhost:6379"], "--backend ray"),
        (["--sim", "kinematic", "--remeasure"], "--sim kinematic has no engine"),
        (["--sim", "mujoco", "--remeasure", "--quick"], "drop --quick"),
        (["--sim", "mujoco", "--remeasure", "--replay", "."], "drop --replay"),
        ([], "--sim"),
    ],
)
def test_bad_flags_exit_2_with_one_line(argv, needle, capsys):
    assert limit_main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("limit.py: error:")
    assert needle in err


def test_bad_json_path_is_refused_before_running(tmp_path, capsys):
    assert limit_main(["--sim", "kinematic", "--quick", "--json", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err


def test_cli_quick_kinematic_writes_the_json(tmp_path, capsys, noise_free):
    path = tmp_path / "sub" / "limit.json"
    assert limit_main(["--sim", "kinematic", "--quick", "--json", str(path), "--seed", "4"]) == 0
    out = capsys.readouterr().out
    assert "noise-free" in out and "(+1, +1)" in out
    data = json.loads(path.read_text())
    for key in ("limit_noise_free", "limit_noisy", "limit_logistic", "wall_time_s", "seed"):
        assert key in data
    assert data["seed"] == 4 and data["quick"] is True
    assert data["limit_noise_free"] == pytest.approx(noise_free["value"], abs=1e-12)
    assert len(data["noise_free"]["cycle"]) == len(noise_free["cycle"])
    assert np.array(data["logistic"]["theta"]).shape == (2, 3)
    assert (np.abs(data["logistic"]["theta"]) <= THETA_BOUND).all()
    assert not list(path.parent.glob(".*tmp"))  # atomic write left no temporary file


# --------------------------------------------------------------------------------------------
# MuJoCo (skipped if the MuJoCo crawler is not available).


def _mujoco_or_skip():
    """Skips only when MuJoCo cannot be imported; a crawler that fails to build fails."""
    from _helpers import mujoco_or_skip

    mujoco_or_skip()
    import rlsnac

    rlsnac.make_env("mujoco", seed=0).reset()


def test_mujoco_cycle_job_is_deterministic_and_matches_stepping_the_env():
    _mujoco_or_skip()
    import rlsnac

    word = (0, 0, 0, 2, 3, 1)
    job = MujocoJob("cycle", 0, False, warmup=6, steps=12, actions=word)
    first = run_mujoco_job(job)
    assert first["error"] is None
    assert run_mujoco_job(job) == first
    env = rlsnac.make_env("mujoco", seed=0, noise=False)
    env.reset()
    rewards = [env.step(ACTIONS[word[t % len(word)]]).reward for t in range(18)]
    assert first["mean"] == pytest.approx(np.mean(rewards[6:]), abs=1e-12)
    pooled = run_mujoco_jobs([job, job], workers=2, chunksize=1)
    assert pooled == [first, first]


def test_mujoco_limits_tiny_run():
    _mujoco_or_skip()
    import dataclasses

    settings = dataclasses.replace(
        QUICK_MUJOCO, replay_steps=10, replay_warmup=2, vi_resolution_deg=3.0
    )
    r = mujoco_limits(settings, seed=1)
    assert math.isfinite(r["best_logistic"])
    assert r["best_logistic"] == r["logistic"]["noisy"]["mean"]
    assert set(r["replays"]) == {
        "kinematic_cycle",
        "vi_policy",
        "kinematic_logistic",
        "kinematic_threshold",
    }
    # What the committed file would keep: the limit is the best policy, and it says which.
    from tools.limit.store import limits_entry

    entry = limits_entry(r)
    noisy = {k: v["noisy"] for k, v in entry["replays"].items()}
    noisy["best_logistic"] = entry["best_logistic"]
    assert entry["limit"] == max(noisy.values()) == noisy[entry["limit_source"]]
    assert set(entry["replays"]) == set(r["replays"]) | {"best_threshold"}


# --------------------------------------------------------------------------------------------
# Package layering and progress.


def test_importing_the_package_loads_none_of_the_searches():
    import subprocess
    import sys

    code = (
        "import sys, rlsnac.experiments.limit; "
        "print(sorted(m for m in sys.modules if m.startswith('rlsnac.experiments.limit')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['rlsnac.experiments.limit']"


def test_no_limit_module_imports_the_cli():
    import pathlib

    import rlsnac.experiments.limit

    for path in pathlib.Path(rlsnac.experiments.limit.__file__).parent.glob("*.py"):
        assert "rlsnac.cli" not in path.read_text().replace("(`rlsnac.cli.limit`)", ""), path


def test_a_bad_kinematic_json_is_refused_before_the_search(tmp_path, capsys):
    bad = tmp_path / "k.json"
    bad.write_text('{"logistic": {}}')
    assert limit_main(["--sim", "mujoco", "--quick", "--kinematic-json", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("limit.py: error:")
    assert str(bad) in err


def test_progress_lines_report_the_time_left():
    import itertools

    from tools.limit.progress import Progress, time_left

    clock = itertools.count(0, 4).__next__  # every item takes 4 s
    lines: list[str] = []
    got = list(Progress(lines.append, clock=clock).track(range(10), 10, "items"))
    assert got == list(range(10))
    # A line at least every 10 s: after 3, 6 and 9 of 10 items (not after the last).
    assert lines == [
        "    items: 3/10 in 12 s, about 28 s left",
        "    items: 6/10 in 24 s, about 16 s left",
        "    items: 9/10 in 36 s, about 4 s left",
    ]
    assert time_left(60.0, 1, 4) == "about 3.0 min left"
    assert list(Progress().track(range(3), 3, "silent")) == [0, 1, 2]

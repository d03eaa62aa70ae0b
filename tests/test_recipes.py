"""The recipes of docs/howto-runs.md work as written: "Adding a learner" and "Adding a
simulator" are each one new module plus one registry entry, and nothing else.

The docs' code blocks are written into a copy of the repository (the module as the file
its first line names; the registry block's imports after the registry's imports, its
entry at the end of the registry's dict), and `scripts/train.py` runs there in processes
of its own (forked from a script server that imported the copy, PYTHONPATH = the copy):
the example learner on every simulator with two workers, on the suite's Ray cluster, and
through SIGKILL + `--resume`; RLS-NAC on the example simulator with one and two workers
and through SIGKILL + `--resume`, and PPO on it with one env and four (`--n-envs`), each
resumed from an intermediate checkpoint. The example simulator also runs through
`gymnasium.make` + `check_env` and `gymnasium.make_vec` in the copy, and what it lacks is
refused in one line. Then the copy's own
tests/test_layers.py and tests/test_registry.py (parametrized over the registries, so
they cover the new entries) must pass there.
"""

import ast
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _helpers import (
    ROOT,
    ScriptProcess,
    ScriptServer,
    alive,
    mujoco_or_skip,
    processes,
    run_script,
    wait_until,
)
from mutants.run import copy_repository

from rlsnac.training.checkpoints import generations

RECIPES = ROOT / "docs" / "howto-runs.md"
#: What the copy holds: the package, the scripts, the tests, the models (and the docs).
COPIED = ("rlsnac", "scripts", "tests", "models", "docs", "pyproject.toml")
_SKIP_DIRS = {"__pycache__", ".git", ".pytest_cache", ".ruff_cache", "runs", "build", "dist"}


# --- the recipes, read from the docs ------------------------------------------------------


def recipe(heading: str) -> SimpleNamespace:
    """The two ```python blocks of `## <heading>`: the module and its registry lines."""
    text = RECIPES.read_text()
    start = text.index(f"\n## {heading}\n")
    end = text.find("\n## ", start + 1)
    section = text[start : end if end >= 0 else len(text)]
    blocks = re.findall(r"^```python\n(.*?)^```", section, flags=re.S | re.M)
    assert len(blocks) == 2, f"## {heading}: expected 2 python blocks, found {len(blocks)}"
    (module_head, module), (registry_head, registry) = (b.split("\n", 1) for b in blocks)
    paths = []
    for head in (module_head, registry_head):
        m = re.fullmatch(r"# (rlsnac/[\w/]+\.py)", head.strip())
        assert m, f"## {heading}: a block's first line must name its file, got {head!r}"
        paths.append(m.group(1))
    lines = [ln for ln in registry.splitlines() if ln.strip()]
    imports = [ln for ln in lines if ln.startswith(("from ", "import "))]
    entry = [ln for ln in lines if ln not in imports]
    name = re.match(r'\s*"([\w-]+)":', entry[0])
    assert imports and name, f"## {heading}: the registry block needs an import and an entry"
    return SimpleNamespace(module_path=paths[0], module=module, registry_path=paths[1],
                           imports=imports, entry=entry, name=name.group(1))  # fmt: skip


def install(root: Path, r: SimpleNamespace, table: str) -> None:
    """Writes the module and inserts the registry lines into the copy at `root`."""
    module = root / r.module_path
    assert not module.exists(), f"{r.module_path} already exists: the recipe would overwrite it"
    module.write_text(r.module)
    path = root / r.registry_path
    source = path.read_text()
    tree = ast.parse(source)
    last_import = max(n.end_lineno for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom))
    (table_node,) = [
        n for n in tree.body
        if isinstance(n, ast.AnnAssign) and getattr(n.target, "id", None) == table
    ]  # fmt: skip
    lines = source.splitlines(keepends=True)
    closing = table_node.value.end_lineno - 1  # the line of the dict's closing brace
    assert lines[closing].lstrip().startswith("}"), lines[closing]
    lines[closing:closing] = [ln + "\n" for ln in r.entry]
    lines[last_import:last_import] = [ln + "\n" for ln in r.imports]
    path.write_text("".join(lines))


# --- the copy ---------------------------------------------------------------------------


def _files(root: Path) -> list[str]:
    """The repository's files, as tests/mutants/run.py copies them (git ls-files), or every
    file under `root` but caches when it is not a git work tree (a mutant's copy)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=root, capture_output=True, check=True,
        )  # fmt: skip
        files = [p for p in out.stdout.decode().split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = []
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = [d for d in dirnames if d not in _SKIP_DIRS]
            here = Path(dirpath).relative_to(root)
            files += [str(here / f) for f in filenames if not f.endswith(".pyc")]
    return sorted(p for p in files if p.split("/")[0] in COPIED)


def _copy_numba_cache(dest: Path) -> None:
    """The compiled kernels of this checkout's in-tree numba cache, so the copy loads them
    instead of compiling for ~20 s: numba checks each against its source's mtime and size
    (kept by the copy) and its bytecode, so a changed module still compiles afresh."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return  # cached elsewhere, by path: the copy compiles once
    for f in (ROOT / "rlsnac").glob("**/__pycache__/*.nb[ic]"):
        target = dest / f.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, target)


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    root = tmp_path_factory.mktemp("recipes") / "repo"
    copy_repository(root, _files(ROOT), ROOT)
    _copy_numba_cache(root)
    learner, sim = recipe("Adding a learner"), recipe("Adding a simulator")
    install(root, learner, "LEARNERS")
    install(root, sim, "SIMULATORS")
    env = {**os.environ, "PYTHONPATH": str(root)}
    env.setdefault("MUJOCO_GL", "egl")
    env.pop("RAY_ADDRESS", None)  # --backend ray joins the suite's cluster by --address
    runs: dict[tuple, Path] = {}
    server = ScriptServer(root, env)  # the copy's scripts, forked with the copy imported

    def train(*args: str) -> Path:
        """`scripts/train.py ARGS --quiet --out <new dir>` in the copy (once per ARGS)."""
        if args not in runs:
            out = root.parent / f"run-{len(runs)}"
            proc = run_script("train", *args, "--quiet", "--out", str(out), server=server)
            assert proc.returncode == 0, f"train.py {' '.join(args)}: {proc.stderr[-3000:]}"
            runs[args] = out
        return runs[args]

    def start(*args: str) -> ScriptProcess:
        return ScriptProcess("train", *args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             server=server)  # fmt: skip

    yield SimpleNamespace(root=root, env=env, train=train, start=start, server=server,
                          algo=learner.name, sim=sim.name)  # fmt: skip
    server.stop()


def _rewards(run: Path) -> bytes:
    return (run / "rewards.npy").read_bytes()


def _summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def kill_after_first_checkpoint(repo, args: list[str], out: Path) -> None:
    """Starts `train.py ARGS --out OUT`, SIGKILLs it once unit 0 has a checkpoint, and
    checks that it died mid-run and that its worker processes died with it."""
    proc = repo.start(*args, "--quiet", "--out", str(out))
    folder = out / "checkpoints" / "unit-000"
    wait_until(lambda: generations(folder), "a checkpoint", proc=proc, interval=0.02)
    workers = [p.pid for p in processes(parent=proc.pid)]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()  # it really died mid-run
    wait_until(lambda: not [p for p in workers if alive(p)], "its workers to die", 10)


def resume(repo, out: Path, *more: str) -> None:
    proc = run_script("train", "--resume", str(out), "--quiet", *more, server=repo.server)
    assert proc.returncode == 0, proc.stderr[-3000:]


# --- the tests ---------------------------------------------------------------------------


def test_the_recipes_are_complete_and_new():
    learner, sim = recipe("Adding a learner"), recipe("Adding a simulator")
    assert learner.module_path.startswith("rlsnac/learners/")
    assert learner.registry_path == "rlsnac/learners/registry.py"
    assert sim.module_path.startswith("rlsnac/sims/")
    assert sim.registry_path == "rlsnac/sims/registry.py"
    for r in (learner, sim):
        assert not (ROOT / r.module_path).exists()  # an example, not a module of the package
        compile(r.module, r.module_path, "exec")


def _learner_args(repo, sim: str) -> tuple[str, ...]:
    """The example learner's run on `sim`: its own flag --alpha, and for the compiled
    kinematic loop (~700k trial-steps/s) long enough (~0.6 s) for a kill to land mid-run."""
    size = (
        ["--trials", "4", "--steps", "100000"]
        if sim == "kinematic"
        else ["--trials", "2", "--steps", "150"]
    )
    return ("--algo", repo.algo, "--sim", sim, *size, "--checkpoint-every", "10000",
            "--seed", "5", "--alpha", "0.02", "--workers", "2")  # fmt: skip


SIMS = ["kinematic", "mujoco", "recipe"]  # "recipe": the simulator of the docs' recipe


@pytest.mark.parametrize("sim", SIMS)
def test_recipe_learner_trains_with_two_workers(repo, sim):
    if sim == "mujoco":
        mujoco_or_skip()
    sim = repo.sim if sim == "recipe" else sim
    run = repo.train(*_learner_args(repo, sim))
    config = json.loads((run / "config.json").read_text())["config"]
    assert config["algo"] == repo.algo and config["learner"]["alpha"] == 0.02  # its own flag
    rewards = np.load(run / "rewards.npy")
    assert np.isfinite(rewards).all()
    assert np.abs(np.load(run / "policy.npz")["theta"]).max() > 0  # it learned something
    if sim != "kinematic":  # the compiled kinematic loop runs all trials in one process
        assert _summary(run)["workers"] == 2


@pytest.mark.xdist_group("ray")  # the suite's Ray cluster: one test at a time
def test_recipe_learner_on_ray_is_bit_identical_to_local(repo, ray_cluster):
    """On the suite's two-node cluster: the driver's runtime environment puts the copy on
    the Ray workers' path, so both new modules reach them."""
    args = _learner_args(repo, repo.sim)
    local = repo.train(*args)
    remote = repo.train(*args, "--backend", "ray", "--address", ray_cluster.address)
    assert _rewards(remote) == _rewards(local)
    assert _summary(remote)["workers"] == 2


def test_recipe_learner_resumes_bit_identical_after_sigkill(repo, tmp_path):
    args = _learner_args(repo, "kinematic")
    ref = repo.train(*args)
    kill_after_first_checkpoint(repo, list(args), tmp_path / "killed")
    resume(repo, tmp_path / "killed")
    assert _rewards(tmp_path / "killed") == _rewards(ref)


def test_nac_on_recipe_simulator_one_and_two_workers_and_sigkill_resume(repo, tmp_path):
    """One worker, and two workers killed by SIGKILL and resumed: the same rewards."""
    args = ["--algo", "nac", "--lam", "0.9", "--sim", repo.sim, "--trials", "2", "--steps",
            "1500", "--checkpoint-every", "100", "--seed", "3"]  # fmt: skip
    one = repo.train(*args, "--workers", "1")
    rewards = np.load(one / "rewards.npy")
    assert np.isfinite(rewards).all() and rewards.sum() > 0  # the body moved forward
    two = tmp_path / "two"
    kill_after_first_checkpoint(repo, [*args, "--workers", "2"], two)
    resume(repo, two, "--workers", "2")
    assert _rewards(two) == _rewards(one)
    assert _summary(two)["workers"] == 2


def test_layer_and_registry_tests_pass_in_the_copy(repo):
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-v", "-p", "no:cacheprovider",
         "tests/test_layers.py", "tests/test_registry.py"],
        cwd=repo.root, env=repo.env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    # They are parametrized over the registries: the new entries were among their cases.
    assert f"[{repo.algo}]" in proc.stdout and f"[{repo.sim}]" in proc.stdout


# --- the recipe simulator through Gymnasium and Stable-Baselines3 -----------------------

#: Run in the copy (its rlsnac, with the recipe installed): the Gymnasium env, the vector
#: env and the refusals of what the recipe's simulator lacks; prints one JSON object.
_GYMNASIUM = r"""
import json, sys, warnings
import gymnasium
import numpy as np
import rlsnac
from gymnasium.utils.env_checker import check_env
from rlsnac.core.seeding import trial_seeds
from rlsnac.sims.gym_env import CrawlerGymEnv, directions_of
from rlsnac.sims.gym_vector_env import CrawlerVectorEnv

sim, n, steps = sys.argv[1], 3, 40
out = {"rlsnac": rlsnac.__file__, "refused": {}}
env = gymnasium.make("rlsnac/Crawler-v0", sim=sim)
with warnings.catch_warnings():
    warnings.simplefilter("error")  # the checker's warnings count as failures
    check_env(env.unwrapped)
actions = np.random.default_rng(1).integers(0, 4, size=(steps, n))
# The single env against the dm_env env of the same seed, bit for bit.
env.reset(seed=7)
dm = rlsnac.make_env(sim, seed=7)
dm.reset()
single = {"same": True, "x_is_sum": True, "turns": []}
total = 0.0
for a in actions[:, 0]:
    obs, r, terminated, truncated, info = env.step(int(a))
    ts = dm.step(directions_of(int(a)))
    total += r
    single["same"] &= r == ts.reward and bool((obs == ts.observation["joint_angles"]).all())
    single["x_is_sum"] &= info["x_position"] == total and not (terminated or truncated)
    single["turns"] += np.abs(info["turn_deg"]).tolist()
out["single"] = single
# make_vec (its default mode for this id: the vector entry point): env k is trial k.
vec = gymnasium.make_vec("rlsnac/Crawler-v0", num_envs=n, sim=sim)
out["vector_class"] = type(vec).__name__
vec.reset(seed=5)
ref = [CrawlerGymEnv(sim, dm_seed=trial_seeds(5, n)[k][0]) for k in range(n)]
for e in ref:
    e.reset()
vector = {"same": True, "x_is_sum": True, "moved": 0.0}
sums = np.zeros(n)
for a in actions:
    obs, r, terminated, truncated, info = vec.step(a)
    sums += r
    for k, e in enumerate(ref):
        o, rk = e.step(int(a[k]))[:2]
        vector["same"] &= rk == r[k] and bool((o == obs[k]).all())
    vector["x_is_sum"] &= bool((info["x_position"] == sums).all()) and not truncated.any()
vector["moved"] = float(np.abs(sums).max())
out["vector"] = vector


def refused(name, make):
    try:
        make()
    except (ValueError, TypeError) as err:
        out["refused"][name] = str(err)
    else:
        out["refused"][name] = None


refused("render", lambda: gymnasium.make("rlsnac/Crawler-v0", sim=sim, render_mode="rgb_array"))
refused("time limit", lambda: CrawlerVectorEnv(2, sim, max_episode_steps=10))
refused("vector render", lambda: CrawlerVectorEnv(2, sim, render_mode="rgb_array"))
refused("vector reset", lambda: vec.reset())
refused("camera", lambda: gymnasium.make("rlsnac/Crawler-v0", sim=sim, camera_name="tracking"))
print(json.dumps(out))
"""


def test_recipe_simulator_runs_through_gymnasium_make_check_env_and_make_vec(repo, tmp_path):
    """`gymnasium.make("rlsnac/Crawler-v0", sim=...)` passes `check_env` and equals the
    simulator's dm_env env bit for bit; `make_vec` builds the batched vector env, whose
    env k is the single env of trial k's seed; what it lacks is refused in one line."""
    proc = subprocess.run(
        [sys.executable, "-c", _GYMNASIUM, repo.sim],
        cwd=tmp_path, env=repo.env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["rlsnac"].startswith(str(repo.root))  # the copy, with the recipe in it
    single, vector = out["single"], out["vector"]
    assert single["same"] and single["x_is_sum"]
    # turn_deg: 12 +- 4 degrees per joint, or less where the joint's range clipped it
    assert max(single["turns"]) <= 16.0 and sum(t >= 8.0 for t in single["turns"]) > 40
    assert out["vector_class"] == "CrawlerVectorEnv"
    assert vector["same"] and vector["x_is_sum"] and vector["moved"] > 0
    for what, message in out["refused"].items():
        assert message is not None, f"{what} was not refused"
        assert "\n" not in message and repr(repo.sim) in message, (what, message)
    assert "cannot render" in out["refused"]["render"]
    assert "cannot reset a trial" in out["refused"]["time limit"]
    assert "cannot reset a trial" in out["refused"]["vector reset"]


@pytest.mark.parametrize("n_envs", ["1", "4"])
def test_ppo_trains_on_recipe_simulator_and_resumes_bit_identical(repo, n_envs, tmp_path):
    """`train.py --algo ppo --n-envs N` on the recipe's simulator: one env (the Gymnasium
    env) or N in one batch (the vector env). Continued from its intermediate checkpoint
    (the files written after it removed, as if killed there: the simulator's state came
    from its env's get_state, or its batch's), it ends bit for bit as it did."""
    run = repo.train("--algo", "ppo", "--sim", repo.sim, "--n-envs", n_envs, "--trials", "1",
                     "--steps", "96", "--n-steps", "8", "--n-epochs", "1",
                     "--checkpoint-every", "32", "--seed", "3")  # fmt: skip
    config = json.loads((run / "config.json").read_text())["config"]
    assert config["sim"] == repo.sim and config["learner"]["n_envs"] == int(n_envs)
    rewards = np.load(run / "rewards.npy")
    assert rewards.shape == (1, 96) and np.isfinite(rewards).all()
    assert np.abs(rewards).sum() > 0  # the body moved
    assert _summary(run)["trials_ok"] == 1
    with np.load(run / "policy.npz") as f:
        assert str(f["sim"]) == repo.sim and "sb3_zip_0" in f.files
    killed = tmp_path / "killed"
    shutil.copytree(run, killed)
    unit = killed / "checkpoints" / "unit-000"
    newest = sorted(unit.glob("sb3-*.npz"))[-1].name[: -len(".npz")]
    for f in [*unit.glob(newest + "*"), *(p for p in killed.iterdir() if p.is_file())]:
        if f.name != "config.json":
            f.unlink()
    resume(repo, killed)
    assert _summary(killed)["resumed_from_step"] == [64]
    assert _rewards(killed) == _rewards(run)

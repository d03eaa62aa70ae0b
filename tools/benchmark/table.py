"""Speed measurements behind `scripts/benchmark.py`; each is a median over repeats.

Targets (on the project's 2-core machine):
  * MuJoCo env control-step rate >= 0.95 x a raw mj_step loop of the same
    model, substeps and actions; learner update <= 5 % of a control step;
  * speed-up with 2 workers >= 1.8 x;
  * full Fig. 1 reproduction (2 learners x 10 trials x 20,000 steps):
    MuJoCo <= 120 s, kinematic <= 2 s;
  * peak RSS of a 10 x 10M-step kinematic CLI run < 300 MB (rewards stream to disk).
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from rlsnac.core.robot import STEP_DEG
from rlsnac.learners.registry import LEARNERS
from rlsnac.training.run_config import TrainConfig
from tools import ROOT
from tools.benchmark.sb3 import sb3_installed, sb3_rows
from tools.benchmark.vector import mujoco_vector_vs_raw


def machine() -> dict:
    from tools.timings import cpu_model

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": importlib.metadata.version("numba"),
        "load": round(os.getloadavg()[0], 1) if hasattr(os, "getloadavg") else None,
    }


def _repeat(fn: Callable[[], float], repeats: int) -> dict:
    """fn returns a rate (or a time); the median and the spread (min, max) over repeats."""
    return _stats([fn() for _ in range(repeats)])


def _stats(vals: list[float]) -> dict:
    return {"median": statistics.median(vals), "min": min(vals), "max": max(vals), "n": len(vals)}


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).choice([-1.0, 1.0], size=(n, 2))


def mujoco_env_vs_raw(steps: int, seed: int = 0) -> tuple[float, float]:
    """(env, raw) control steps/s, measured in alternation on one physics.

    Each control step is timed twice in a row: once through the dm_env `step`,
    once as the bare `mj_step` calls of a control step (same model, same phases
    and substeps, the ctrl schedule of the same action prepared untimed). This
    VM's speed drifts by tens of percent within a second; timing the two side by
    side, step by step, cancels that out of the ratio (separate runs of each did
    not: their ratio ranged 0.70-1.0 over one minute).
    """
    import mujoco

    from rlsnac.sims.mujoco_crawler import load

    env = load(seed)
    env.reset()
    task, physics = env.task, env.physics
    m, d = physics.model.ptr, physics.data.ptr
    counts = task.phase_steps
    clock = time.perf_counter_ns
    t_env = t_raw = 0
    for a in _actions(steps, seed):
        t0 = clock()
        env.step(a)
        t1 = clock()
        task.before_step(a, physics)  # the same action's ctrl schedule (untimed)
        ctrls = task.phase_ctrls
        t2 = clock()
        for ctrl, n in zip(ctrls, counts, strict=True):
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d, n)
        t_raw += clock() - t2
        t_env += t1 - t0
    return steps / t_env * 1e9, steps / t_raw * 1e9


def mujoco_rollout_rate(trials: int, steps: int, nthread: int, seed: int = 0) -> float:
    """Trial-steps/s of the alternative to worker processes: all trials in lock-step,
    each control step one `mujoco.rollout` call over `nthread` threads (physics only:
    random actions, no learner, no warning checks, so an upper bound for that design)."""
    import mujoco
    from mujoco import rollout

    from rlsnac.sims.mujoco_crawler import load

    env = load(seed)
    env.reset()
    m, task = env.physics.model.ptr, env.task
    ramp, hold = task.phase_steps
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    x0 = np.empty(mujoco.mj_stateSize(m, kind))
    mujoco.mj_getState(m, env.physics.data.ptr, x0, kind)
    states = np.tile(x0, (trials, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    ctrl = np.zeros((trials, ramp + hold, m.nu))
    out = np.empty((trials, ramp + hold, x0.size))
    sens = np.empty((trials, ramp + hold, m.nsensordata))
    rate = np.deg2rad(STEP_DEG) / (ramp * m.opt.timestep)
    acts = np.random.default_rng(seed).choice([-1.0, 1.0], size=(steps, trials, 2))
    t0 = time.perf_counter()
    for a in acts:
        ctrl[:, :ramp, :] = (a * rate)[:, None, :]
        rollout.rollout([m] * trials, datas, states, ctrl, nstep=ramp + hold, state=out,
                        sensordata=sens, persistent_pool=True)  # fmt: skip
        states[:] = out[:, -1]
    return trials * steps / (time.perf_counter() - t0)


def raw_loop_rate(steps: int) -> float:
    """Control steps/s of the bare mj_step loop (the row "mujoco raw mj_step loop"): this
    machine's speed at this moment, whatever our code does."""
    # The raw half of the side-by-side measurement: its process is busy throughout
    # (env steps in between), so N of them load N cores as N bare loops would.
    return mujoco_env_vs_raw(steps)[1]


def machine_scaling(procs: int, steps: int) -> float:
    """Aggregate rate of `procs` processes each running the bare mj_step loop, over the
    rate of one: what this machine's cores give at this moment, whatever our code does."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(procs) as pool:
        single = [pool.apply(raw_loop_rate, (steps,))]  # one process busy, the rest idle
        many = sum(pool.map(raw_loop_rate, [steps] * procs, chunksize=1))
        single.append(pool.apply(raw_loop_rate, (steps,)))  # 1, N, 1: drift averages out
    return many / statistics.fmean(single)


def learner_update_time(algo: str, steps: int = 5000, trials: int = 1) -> float:
    """Seconds per trial-step of act + update + health check, `trials` learners batched."""
    from rlsnac.training import kinematic_loop
    from rlsnac.training.trainer import make_learner

    cfg = TrainConfig(algo=algo, trials=trials, learner=_learner(algo))
    # Its kernels compiled or loaded first (a learner's are, when a run first uses them).
    kinematic_loop.warm_up(lambda n: make_learner(cfg, n), kinematic=False)
    learner = make_learner(cfg)
    rng = np.random.default_rng(0)
    n = trials
    s = np.concatenate([rng.uniform(-1, 1, (steps + 1, n, 2)), np.ones((steps + 1, n, 1))], -1)
    u = rng.random((steps, n, 2))
    r = rng.normal(size=(steps, n))
    t0 = time.perf_counter()
    for t in range(steps):
        a = learner.act(s[t], u[t])
        learner.update(s[t], a, r[t], s[t + 1])
        learner.healthy(1e100)
    return (time.perf_counter() - t0) / steps / trials


def _lockstep() -> list[str]:
    """The learners stepped by the trainer (SB3's own their loop: not benchmarked here)."""
    return [algo for algo, entry in LEARNERS.items() if entry.trial_trainer is None]


def _learner(algo: str):
    return LEARNERS[algo].config()


def train_rate(sim: str, trials: int, steps: int, workers: int, algo: str = "nac") -> float:
    """Trial-steps/s of a whole training run (simulator + learner + bookkeeping)."""
    from rlsnac.training.trainer import train

    cfg = TrainConfig(sim=sim, algo=algo, trials=trials, steps=steps, learner=_learner(algo))
    t0 = time.perf_counter()
    train(cfg, workers=workers)
    return trials * steps / (time.perf_counter() - t0)


def render_rate(width: int, height: int, frames: int = 40) -> float:
    """Frames/s of dm_control offscreen rendering of the crawler (EGL)."""
    from rlsnac.sims.mujoco_crawler import load

    env = load(0)
    env.reset()
    physics = env.physics
    physics.render(height=height, width=width, camera_id="tracking")  # context warm-up
    t0 = time.perf_counter()
    for _ in range(frames):
        physics.render(height=height, width=width, camera_id="tracking")
    return frames / (time.perf_counter() - t0)


def fig1_wall_time(sim: str, trials: int = 10, steps: int = 20_000) -> float:
    """Seconds for the full Fig. 1 reproduction: both learners, `trials` x `steps` each."""
    import tempfile

    from rlsnac.experiments.fig1 import reproduce_fig1

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        reproduce_fig1(sim, tmp, trials=trials, steps=steps)
        return time.perf_counter() - t0


def fig1_cli_time(sim: str, steps: int) -> float:
    """Seconds of `python scripts/reproduce_fig1.py --sim SIM --steps N` in a fresh process."""
    import subprocess
    import sys
    import tempfile

    script = ROOT / "scripts" / "reproduce_fig1.py"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, str(script), "--sim", sim, "--steps", str(steps), "--out", tmp]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        return time.perf_counter() - t0


_RUN_CODE = """
import json, resource, sys, tempfile, time
from rlsnac.training.run_config import TrainConfig
from rlsnac.training.trainer import train
cfg = TrainConfig(sim=sys.argv[1], trials=int(sys.argv[2]), steps=int(sys.argv[3]))
with tempfile.TemporaryDirectory() as tmp:
    ckpt = sys.argv[4] == "1"
    res = train(cfg, workers=int(sys.argv[5]), run_dir=tmp if ckpt else None,
                checkpoint_seconds=float(sys.argv[6]) if ckpt else 0.0)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"wall": res.wall_time_s, "peak_mb": peak}))
"""


def train_cost(sim: str, trials: int, steps: int, checkpoints: bool, workers: int = 1,
               seconds: float = 20.0) -> dict:  # fmt: skip
    """{"wall", "peak_mb"} of one `train()` in a fresh process: with the CLI's default
    checkpoints (every `seconds` of wall time, into a temp run dir) or none at all."""
    import json
    import subprocess
    import sys

    args = [sim, str(trials), str(steps), "1" if checkpoints else "0", str(workers), str(seconds)]
    out = subprocess.run([sys.executable, "-c", _RUN_CODE, *args], check=True,
                         capture_output=True, text=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


_PEAK = ("import resource, subprocess, sys, time; t0 = time.perf_counter(); subprocess.run("
         "sys.argv[1:], check=True, capture_output=True); t = time.perf_counter() - t0; "
         "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, t)")  # fmt: skip


def cli_train_run(args: list[str]) -> tuple[float, float]:
    """(seconds, peak MB) of `python scripts/train.py ARGS --quiet`, start to exit, under a
    fresh parent (`RUSAGE_CHILDREN` is the largest child a process ever waited for)."""
    import subprocess
    import sys
    import tempfile

    script = ROOT / "scripts" / "train.py"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, str(script), *args, "--quiet", "--out", f"{tmp}/run"]
        out = subprocess.run([sys.executable, "-c", _PEAK, *cmd], check=True,
                             capture_output=True, text=True).stdout.split()  # fmt: skip
    return float(out[1]), int(out[0]) / 1024


def memory_rows(row, say, quick: bool) -> None:
    """Peak RSS of kinematic sga CLI runs: flat as the steps grow (rewards go to disk)."""
    for trials, steps in [(10, 20_000)] if quick else [(10, 1_000_000), (10, 10_000_000)]:
        say(f"benchmark: peak memory, kinematic sga {trials}x{steps:,} (CLI)")
        wall, mb = cli_train_run(["--sim", "kinematic", "--algo", "sga", "--trials",
                                  str(trials), "--steps", str(steps)])  # fmt: skip
        target = "< 300 MB" if steps >= 10**7 else ""
        ok = ("PASS, " if mb < 300 else "MISS, ") if target else ""
        row(f"peak RSS, kinematic sga {trials}x{steps:,}", {"median": mb, "min": None, "n": 1,
            "max": None}, "MB", target, f"{ok}{8e-6 * trials * steps:.0f} MB of rewards, "
            f"{wall:.0f} s")  # fmt: skip


def ray_task_overhead(tasks: int = 20) -> float | None:
    """Seconds per Ray task of a 1-step kinematic unit beyond the same unit run inline,
    on a local Ray instance started for it (already running: not counted); None without
    ray."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return None
    from rlsnac.training import backend_ray
    from rlsnac.training.trainer import Job, run_unit

    cfg = TrainConfig(sim="kinematic", trials=1, steps=1)
    job = Job(cfg, [0], None, 0, None)
    with backend_ray.ray_session(None):
        backend_ray.run_ray(run_unit, [job], None)  # workers started, kernels loaded
        t0 = time.perf_counter()
        backend_ray.run_ray(run_unit, [job] * tasks, None)
        ray_s = (time.perf_counter() - t0) / tasks
    t0 = time.perf_counter()
    for _ in range(tasks):
        run_unit(job)
    return ray_s - (time.perf_counter() - t0) / tasks


def scale_rows(row, say, quick: bool, full: bool, cores: int) -> None:
    """The scale rows: checkpoint cost, pool start-up, 2-worker speed-up, Ray overhead."""
    # (sim, trials, steps, the checkpoint cost's target): the table's rows name the two
    # simulators whose targets this module states (a kinematic step is ~1 us, so a
    # checkpoint weighs more on it).
    cases = (
        [("kinematic", 2, 20_000, "<= 1.2")] if quick else [("kinematic", 10, 1_000_000, "<= 1.2")]
    )
    if not quick:
        cases.append(("mujoco", 10, 20_000, "<= 1.05") if full else ("mujoco", 2, 2000, "<= 1.05"))
    for sim, trials, steps, target in cases:
        say(f"benchmark: checkpoint cost, {sim} {trials}x{steps}")
        free = train_cost(sim, trials, steps, False, workers=cores)
        ckpt = train_cost(sim, trials, steps, True, workers=cores)
        ratio = ckpt["wall"] / free["wall"]
        ok = ratio <= float(target[3:])
        one = {"min": None, "max": None, "n": 1}
        row(f"{sim} {trials}x{steps}: no checkpoints", {"median": free["wall"], **one}, "s",
            "", f"peak {free['peak_mb']:.0f} MB")  # fmt: skip
        row(f"{sim} {trials}x{steps}: default checkpoints", {"median": ckpt["wall"], **one},
            "s", "", f"every 20 s; peak {ckpt['peak_mb']:.0f} MB")  # fmt: skip
        row(f"{sim} {trials}x{steps}: checkpoint cost", {"median": ratio, **one}, "x", target,
            "PASS" if ok else "MISS")  # fmt: skip
    if quick:
        return
    say("benchmark: pool start-up (1-step MuJoCo run, fresh process)")
    start = {w: _repeat(lambda w=w: cli_train_run(
        ["--sim", "mujoco", "--trials", "2", "--steps", "1", "--workers", str(w)])[0], 3)
        for w in (1, 2)}  # fmt: skip
    row("1-step MuJoCo run, 1 worker (CLI)", start[1], "s")
    row("1-step MuJoCo run, 2 workers (CLI)", start[2], "s")
    extra = start[2]["median"] - start[1]["median"]
    row("pool start-up (2 workers - 1)", {"median": extra, "min": None, "max": None, "n": 3},
        "s", "<= 0.5 s", "PASS" if extra <= 0.5 else "MISS")  # fmt: skip
    say("benchmark: 2-worker speed-up on 2 x 10k MuJoCo (CLI, process start included)")
    ratios, walls, loads = [], {1: [], 2: []}, []
    argv = ["--sim", "mujoco", "--trials", "2", "--steps", "10000", "--workers"]
    for _ in range(3):  # alternating pairs: a change in the machine's load hits both sides
        loads.append(os.getloadavg()[0])
        for w in (1, 2):
            walls[w].append(cli_train_run([*argv, str(w)])[0])
        ratios.append(walls[1][-1] / walls[2][-1])
    speedup = _stats(ratios)
    row("mujoco 2x10k speed-up, 2 workers / 1 (CLI)", speedup, "x", ">= 1.6",
        ("PASS" if speedup["median"] >= 1.6 else "MISS") + f", {statistics.median(walls[1]):.1f}"
        f" s vs {statistics.median(walls[2]):.1f} s, load average {min(loads):.1f}-"
        f"{max(loads):.1f} on {os.cpu_count()} cores")  # fmt: skip
    say("benchmark: Ray per-task overhead")
    over = ray_task_overhead()
    if over is not None:
        row("Ray per-task overhead (local)", {"median": over, "min": None, "max": None, "n": 20},
            "s/task", "", "1-step unit as a task minus inline")  # fmt: skip


def _row_count(quick: bool, cores: int) -> int:
    """How many rows `run` writes (for its time-left estimate)."""
    per_unit = -(-10 // cores)
    return (
        3
        + 3
        + len(_lockstep()) * len({1, per_unit})
        + 2
        + len({1, cores})
        + 3
        + 2
        + 3
        + 2
        + (0 if quick else 2)
        + (3 if quick else 6 + 5 + 1)
        + (1 if quick else 2)  # memory_rows
        + ((3 if quick else 6) if sb3_installed() else 0)  # sb3_rows
    )


class _Table:
    """The result rows, and a progress line with the time left after each one."""

    def __init__(self, quick: bool, cores: int, log: Callable[[str], None] | None,
                 known_count: bool = True):  # fmt: skip
        self.out: dict = {"machine": machine(), "quick": quick, "rows": []}
        self.n_rows = _row_count(quick, cores) if known_count else None
        self.started = time.perf_counter()
        self.log = log

    def say(self, msg: str) -> None:
        if self.log is not None:
            self.log(msg)

    def eta(self) -> str:
        done = len(self.out["rows"])
        spent = time.perf_counter() - self.started
        if done == 0 or self.n_rows is None:
            return f"{spent:.0f} s so far"
        left = spent / done * max(self.n_rows - done, 0)
        return f"{spent:.0f} s so far, about {left / 60:.1f} min left"

    def row(self, name: str, value: dict, unit: str, target: str = "", note: str = "") -> float:
        rows = self.out["rows"]
        rows.append({"name": name, **value, "unit": unit, "target": target, "note": note})
        of = self.n_rows or "?"
        self.say(f"benchmark: [{len(rows)}/{of}] {name}: {value['median']:.4g} {unit} "
                 f"({self.eta()})")  # fmt: skip
        return value["median"]

    def derived(self, name: str, value: float, unit: str, target: str, ok: bool, note: str = ""):
        verdict = "PASS" if ok else "MISS"
        single = {"median": value, "min": None, "max": None, "n": 0}
        self.row(name, single, unit, target, f"{note} ({verdict})" if note else verdict)


#: Crawlers per call in the vector env's rows.
VECTOR_ENVS = 8


def _env_rows(t: _Table, quick: bool, repeats: int) -> float:
    """env.step against the bare mj_step calls, interleaved; returns env.step's rate."""
    pairs = [mujoco_env_vs_raw(100 if quick else 2000, seed) for seed in range(repeats)]
    env_rate = t.row("mujoco env.step", _stats([e for e, _ in pairs]), "steps/s")
    t.row("mujoco raw mj_step loop", _stats([r for _, r in pairs]), "steps/s")
    ratio = _stats([e / r for e, r in pairs])
    t.row(
        "env / raw rate (interleaved)", ratio, "ratio", ">= 0.95",
        "PASS" if ratio["median"] >= 0.95 else "MISS",
    )  # fmt: skip
    # The Gymnasium vector env (make_vec, N = 8 crawlers per call, its default threads: one
    # per core) against the same N bare mj_step loops in one thread: what a vector-env user
    # gets against the plain physics.
    n = VECTOR_ENVS
    threads = min(os.cpu_count() or 1, n)
    vec = [mujoco_vector_vs_raw(n, 25 if quick else 250, seed) for seed in range(repeats)]
    t.row(f"mujoco vector env, N={n} (make_vec)", _stats([v for v, _ in vec]), "env-steps/s",
          "", f"{threads} thread(s)")  # fmt: skip
    t.row(f"mujoco raw mj_step loops, N={n}", _stats([r for _, r in vec]), "env-steps/s",
          "", "one thread")  # fmt: skip
    vratio = _stats([v / r for v, r in vec])
    t.row("vector env / raw rate (interleaved)", vratio, "ratio", ">= 0.95",
          ("PASS" if vratio["median"] >= 0.95 else "MISS") + f", {threads} thread(s)")  # fmt: skip
    return env_rate


def _learner_rows(t: _Table, quick: bool, repeats: int, cores: int, env_rate: float) -> None:
    # Training batches the learners of a worker's trials (Fig. 1: 10 trials on `cores`
    # workers); the target applies to that. One trial alone is shown for reference.
    per_unit = -(-10 // cores)
    for algo in _lockstep():
        for n in sorted({1, per_unit}):
            upd = _repeat(
                lambda a=algo, n=n: learner_update_time(a, 500 if quick else 5000, n), repeats
            )
            frac = upd["median"] * env_rate
            t.row(
                f"{algo} act+update, {n} trial(s) batched",
                {k: (v * 1e6 if isinstance(v, float) else v) for k, v in upd.items()},
                "us/trial-step",
                "<= 5 % of a control step" if n == per_unit else "",
                f"{100 * frac:.1f} % of a control step"
                + (f": {'PASS' if frac <= 0.05 else 'MISS'}" if n == per_unit else ""),
            )


def _mujoco_training_rows(t: _Table, quick: bool, full: bool, repeats: int, cores: int) -> float:
    """Whole MuJoCo runs on 1 and `cores` workers, beside the machine's own scaling;
    returns the `cores`-worker rate."""
    # Fig. 1's shape (10 trials: one batched unit on 1 worker, one unit per worker
    # otherwise), process start-up included: --full uses Fig. 1's 20,000 steps.
    mj_steps = 100 if quick else (20_000 if full else 2000)
    mj_trials = 2 if quick else 10
    pairs, ceilings = [], []
    # Each pair is followed by the machine's own scaling, the same bare mj_step loop in 1
    # and in `cores` processes: on this VM it moves between ~1.7x and 2.0x from one minute
    # to the next, so the speed-up is only readable next to it.
    n_pairs = 2 if full else repeats
    for k in range(n_pairs):
        t.say(f"benchmark: MuJoCo training {mj_trials}x{mj_steps}, 1 vs {cores} workers, "
              f"pair {k + 1} of {n_pairs} ({t.eta()})")  # fmt: skip
        one = train_rate("mujoco", mj_trials, mj_steps, 1)
        pairs.append((one, train_rate("mujoco", mj_trials, mj_steps, cores)))
        ceilings.append(machine_scaling(cores, 100 if quick else 3000))
    t.row(f"mujoco training, 1 worker ({mj_trials}x{mj_steps})", _stats([a for a, _ in pairs]),
          "trial-steps/s")  # fmt: skip
    rate = t.row(f"mujoco training, {cores} workers", _stats([b for _, b in pairs]),
                 "trial-steps/s")  # fmt: skip
    # The alternative to processes (threads in mujoco.rollout), measured rather than assumed.
    roll_steps = 50 if quick else 1000
    for nthread in sorted({1, cores}):
        t.row(f"mujoco.rollout lock-step, {nthread} thread(s)",
              _repeat(lambda k=nthread: mujoco_rollout_rate(mj_trials, roll_steps, k), repeats),
              "trial-steps/s", "", "physics only: an upper bound for that design")  # fmt: skip
    speedup = _stats([b / a for a, b in pairs])
    t.row(
        f"speed-up with {cores} workers (per pair)", speedup, "x", ">= 1.8",
        ("PASS" if speedup["median"] >= 1.8 else "MISS") + ", start-up included",
    )  # fmt: skip
    t.row(f"machine: bare mj_step loop, {cores} procs / 1", _stats(ceilings), "x", "",
          "the ceiling for the speed-up, measured after each pair")  # fmt: skip
    efficiency = [(b / a) / c for (a, b), c in zip(pairs, ceilings, strict=True)]
    t.row("speed-up / machine scaling (per pair)", _stats(efficiency), "ratio")
    return rate


def _render_and_kinematic_rows(t: _Table, quick: bool, repeats: int) -> float:
    """Offscreen render rates and the kinematic trainer's rates; returns N=10's rate."""
    frames = 10 if quick else 40
    for w, h in ((320, 240), (640, 480)):
        rate = _repeat(lambda w=w, h=h: render_rate(w, h, frames), repeats)
        t.row(f"render {w}x{h}", rate, "frames/s")
    kin_steps = 500 if quick else 5000
    kin = {
        n: t.row(
            f"kinematic + RLS-NAC, N={n}",
            _repeat(lambda n=n: train_rate("kinematic", n, kin_steps, 1), repeats),
            "trial-steps/s",
        )
        for n in (1, 10, 100)
    }
    return kin[10]


def _fig1_rows(t: _Table, quick: bool, full: bool, repeats: int, rates: dict) -> None:
    """Full Fig. 1 timed (--full) or estimated from the rates; the CLI's fixed cost."""
    total = 2 * 10 * 20_000
    # The kinematic Fig. 1 runs its two learners one after the other in one process.
    # (sim, its target in s, repeats): a full MuJoCo Fig. 1 takes minutes, so it runs once.
    for sim, target, times in (("kinematic", 2.0, repeats), ("mujoco", 120.0, 1)):
        if full:
            t.say(f"benchmark: full Fig. 1 on {sim} ({t.eta()})")
            s = _repeat(lambda s=sim: fig1_wall_time(s), times)
            t.row(f"Fig. 1 full ({sim}), reproduce_fig1()", s, "s", f"<= {target:g} s",
                  "timed: " + ("PASS" if s["median"] <= target else "MISS"))  # fmt: skip
        else:
            est = total / rates[sim]
            t.derived(
                f"Fig. 1 full ({sim}), estimated", est, "s", f"<= {target:g} s", est <= target,
                "from the rate above; --full times it",
            )  # fmt: skip
    if not quick:
        # What a user waits for at the shell: the script in a fresh process, and the same
        # script for 1 step, i.e. its fixed cost (interpreter, numpy, numba's first use,
        # matplotlib), which no training speed-up can remove.
        for steps in (20_000, 1):
            s = _repeat(lambda n=steps: fig1_cli_time("kinematic", n), repeats)
            label = "Fig. 1 kinematic, CLI" + (" (fixed cost: 1 step)" if steps == 1 else "")
            t.row(label, s, "s", "", "python scripts/reproduce_fig1.py, fresh process")


#: The table's sections, in order; `run(only=...)` measures some of them.
SECTIONS = ("simulators", "learners", "training", "render", "fig1", "scale", "memory", "sb3")
#: What a section's rows are computed from (the learners' share of a control step needs
#: the env's rate; the Fig. 1 estimates need both training rates).
_NEEDS = {"learners": {"simulators"}, "fig1": {"training", "render"}}


def run(
    quick: bool = False,
    full: bool = False,
    repeats: int = 3,
    log: Callable[[str], None] | None = None,
    only: Sequence[str] | None = None,
) -> dict:
    """All measurements, or the sections `only` (names in SECTIONS, with the sections
    they need); `quick` shortens them (for tests), `full` times real Fig. 1 runs.

    `log(line)` gets a line per measurement and before each long one, with the time
    spent and an estimate of the time left (rows so far, averaged; the estimate is rough
    because the rows differ in cost, and the Fig. 1 rows of --full are the longest).
    """
    unknown = sorted(set(only or ()) - set(SECTIONS))
    if unknown:
        raise ValueError(f"section(s) {', '.join(unknown)} not in {', '.join(SECTIONS)}")
    chosen = set(SECTIONS if not only else only)
    for name in list(chosen):
        chosen |= _NEEDS.get(name, set())
    cores = os.cpu_count() or 1
    t = _Table(quick, cores, log, known_count=chosen == set(SECTIONS))
    env_rate = mujoco_rate = kinematic_rate = None
    if "simulators" in chosen:
        env_rate = _env_rows(t, quick, repeats)
    if "learners" in chosen:
        _learner_rows(t, quick, repeats, cores, env_rate)
    if "training" in chosen:
        mujoco_rate = _mujoco_training_rows(t, quick, full, repeats, cores)
    if "render" in chosen:
        kinematic_rate = _render_and_kinematic_rows(t, quick, repeats)
    if "fig1" in chosen:
        _fig1_rows(t, quick, full, repeats, {"kinematic": kinematic_rate, "mujoco": mujoco_rate})
    if "scale" in chosen:
        scale_rows(t.row, t.say, quick, full, cores)
    if "memory" in chosen:
        memory_rows(t.row, t.say, quick)
    if "sb3" in chosen:
        sb3_rows(t, quick, full)
    return t.out

"""The simulators by name: a new simulator is one module plus one entry in `SIMULATORS`
(docs/howto-runs.md, "Adding a simulator", has a complete example; tests/test_recipes.py adds
it to a copy of the repository exactly as written there and trains on it).

    SIMULATORS["mujoco"].make_env(seed, **options)  -> a dm_env.Environment (one trial)
    SIMULATORS["kinematic"].make_batch(seeds, noise) -> a `rlsnac.sims.batch.BatchSimulator`

Everything that offers a choice of simulator reads it from here: the CLI's `--sim`,
the run config, the Gymnasium env, the videos, the baselines and the limits file.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import dm_env
import numpy as np

from rlsnac.core import robot
from rlsnac.core.errors import UsageError
from rlsnac.core.robot import as_seed_sequence
from rlsnac.sims.batch import BatchSimulator, KinematicBatch, MujocoBatch
from rlsnac.sims.kinematic import KinematicEnv
from rlsnac.sims.mujoco_camera import CAMERAS


@dataclass(frozen=True)
class SimulatorEntry:
    """What the rest of the package needs to know about a simulator."""

    make_env: Callable[..., dm_env.Environment]
    """make_env(seed_sequence, **options) -> one trial's dm_env environment."""
    env_options: Callable[[], list[str]]
    """The keyword options make_env accepts (for a clear error on a wrong one)."""
    make_batch: Callable[..., BatchSimulator]
    """make_batch(seeds, noise=...) -> N trials stepped together by the trainer."""
    description: str
    """One line for --help."""
    compiled_loop: bool = False
    """Its batch's `crawler` runs through the compiled loop `rlsnac.training.kinematic_loop`
    (many steps per call); False: the trainer steps the batch one step at a time."""
    frames: Callable[..., Iterator[np.ndarray]] | None = None
    """frames(act, steps, *, seed, noise, width, height, frames_per_step, camera, on_step)
    -> video frames of one trial (`rlsnac.experiments.videos`); None: no videos."""
    cameras: tuple[str, ...] = ()
    """The cameras its frames can be filmed from, the first the default (none: one view)."""
    snapshot: Callable[..., np.ndarray] | None = None
    """snapshot(env, width, height, caption, camera=None) -> one RGB frame of the env as it
    is now (the Gymnasium env's `render()`; camera: a name in `cameras` or a camera index,
    None: the default); None: not renderable."""
    pose: Callable[..., tuple[float, np.ndarray]] | None = None
    """pose(env) -> (body x in cm, the joints' commanded angles in degrees (2,)) of a
    make_env env now: the Gymnasium env's info (x_position; turn_deg is the change of the
    second over a step, i.e. a (12 deg + eps) after clipping to the range)."""
    control_timestep: float = robot.CONTROL_STEP_S
    """Seconds one control step stands for (render_fps = 1 / this)."""
    needs_gl: bool = False
    """Its frames need an OpenGL context (checked before a video file is opened)."""
    physics_failure: tuple[type[BaseException], ...] | Callable[[], tuple] = ()
    """The exception types its env raises when the physics fails (a stopped trial, not a
    crash); a callable is called on use, so a heavy import happens only when needed."""

    check_installed: Callable[[], None] | None = None
    """check_installed() raises ImportError (one line) if its libraries cannot be imported
    here, so that `scripts/train.py` fails before it writes anything; None: nothing to check."""
    label: str = ""
    """Its name in the docs' tables ("MuJoCo"); empty: its key."""
    engines: tuple[str, ...] = ()
    """The distributions whose exact release its results depend on (pinned in
    pyproject.toml); a committed result of it names their versions (`engine_versions`)."""
    gym_id: str | None = None
    """Its own Gymnasium id, with episodes of `rlsnac.sims.gym_env.MAX_EPISODE_STEPS`
    (`rlsnac.sims.gym_env.register`); None: it is reached through rlsnac/Crawler-v0 with
    `sim=<its name>` alone."""
    vector_path: str = "batch"
    """How the batched Gymnasium vector env (`rlsnac.sims.gym_vector_env`) drives its batch:
    "crawler": a `KinematicBatch` (N trials in one compiled call, in lock-step);
    "physics": a `MujocoBatch` (one dm_control env per trial, each reset and stepped on its
    own, over `num_threads` threads); "batch": any other `BatchSimulator`, of which it uses
    `step` and `observe` alone, so it refuses what needs a trial reset (a time limit, a
    reset without a seed after steps) and rendering (see there)."""
    state_holder: Callable[[dm_env.Environment], Any] | None = None
    """state_holder(env) -> the object that holds every bit of a make_env env's state, by
    get_state() / set_state(state): what the SB3 learners' checkpoints of one env save;
    None: the env itself."""

    def failures(self) -> tuple[type[BaseException], ...]:
        f = self.physics_failure
        return f() if callable(f) else f

    def env_state_holder(self, env: dm_env.Environment):
        """The object with get_state()/set_state() of a make_env env (`state_holder`)."""
        return env if self.state_holder is None else self.state_holder(env)


def _keyword_only(factory: Callable) -> list[str]:
    return [
        name
        for name, p in inspect.signature(factory).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]


# MuJoCo and dm_control are imported only when a MuJoCo simulator is asked for.
def _mujoco_env(seed: np.random.SeedSequence, **options) -> dm_env.Environment:
    from rlsnac.sims import mujoco_crawler

    return mujoco_crawler.load(seed, **options)


def _mujoco_env_options() -> list[str]:
    from rlsnac.sims import mujoco_crawler

    return _keyword_only(mujoco_crawler.load)


# Module-level functions, not lambdas: an env holds its entry, and pickle (spawned vector
# envs, copy.deepcopy) stores functions by name.
def _kinematic_env_options() -> list[str]:
    return _keyword_only(KinematicEnv)


def _mujoco_frames(act, steps, **kwargs) -> Iterator[np.ndarray]:
    from rlsnac.sims import mujoco_camera

    return mujoco_camera.film(act, steps, **kwargs)


def _kinematic_frames(act, steps, **kwargs) -> Iterator[np.ndarray]:
    from rlsnac.sims import stick_figure

    return stick_figure.film(act, steps, **kwargs)


def _mujoco_snapshot(
    env, width: int, height: int, caption: str, camera: str | int | None = None
) -> np.ndarray:
    del caption  # the camera image alone, as Gymnasium's MuJoCo envs render
    physics = env.physics
    if camera is None or isinstance(camera, str):
        cam = physics.model.name2id(CAMERAS[0] if camera is None else camera, "camera")
    else:
        cam = int(camera)
    return physics.render(height=height, width=width, camera_id=cam)


def _kinematic_snapshot(
    env, width: int, height: int, caption: str, camera: str | int | None = None
) -> np.ndarray:
    from rlsnac.sims import stick_figure

    del camera  # one view
    return stick_figure.snapshot(env, width, height, caption)


def _mujoco_check() -> None:
    import rlsnac.sims.mujoco_crawler  # noqa: F401 - ImportError if MuJoCo cannot load


def _mujoco_pose(env) -> tuple[float, np.ndarray]:
    physics = env.physics
    return physics.body_x() * 100.0, physics.joint_targets_deg()


def _kinematic_pose(env) -> tuple[float, np.ndarray]:
    return env.body_x_cm, env.angles_deg


def _kinematic_state_holder(env):
    # The KinematicCrawler: every bit of the env's state but its step count, which only its
    # time_limit (off in the Gymnasium env and the SB3 trials) reads.
    return env.sim


def _mujoco_failures() -> tuple:
    from rlsnac.sims.mujoco_crawler import PhysicsFailure

    return (PhysicsFailure,)


SIMULATORS: dict[str, SimulatorEntry] = {
    "kinematic": SimulatorEntry(
        KinematicEnv, _kinematic_env_options, KinematicBatch,
        "the paper's rule, compiled (the body slides, never lifts)",
        compiled_loop=True, frames=_kinematic_frames, snapshot=_kinematic_snapshot,
        pose=_kinematic_pose, gym_id="rlsnac/CrawlerKinematic-v0", vector_path="crawler",
        state_holder=_kinematic_state_holder,
    ),
    "mujoco": SimulatorEntry(
        _mujoco_env, _mujoco_env_options, MujocoBatch, "models/crawler.xml in dm_control",
        frames=_mujoco_frames, snapshot=_mujoco_snapshot, cameras=CAMERAS, needs_gl=True,
        physics_failure=_mujoco_failures, check_installed=_mujoco_check, pose=_mujoco_pose,
        label="MuJoCo", engines=("mujoco", "dm-control"), gym_id="rlsnac/CrawlerMujoco-v0",
        vector_path="physics",
    ),
    # A new simulator's entry goes here, its module's import above (docs/howto-runs.md, "Adding a
    # simulator"; tests/test_recipes.py adds the example there).
}  # fmt: skip


def lookup(table: dict, kind: str, name: str):
    """table[name], or a one-line UsageError naming the allowed names."""
    if name not in table:
        raise UsageError(f"{kind}={name!r} is not one of {', '.join(table)}")
    return table[name]


def simulator_entry(sim: str) -> SimulatorEntry:
    """SIMULATORS[sim], or a one-line UsageError naming the allowed names."""
    return lookup(SIMULATORS, "sim", sim)


def engine_versions(*sims: str) -> dict[str, str]:
    """{distribution: installed version} of the engines of `sims` (empty for the kinematic
    model): what a result of theirs was made with, kept in the result itself because a
    patch release of MuJoCo moves rewards in their last digits."""
    from importlib.metadata import version

    names = dict.fromkeys(e for sim in sims for e in simulator_entry(sim).engines)
    return {name: version(name) for name in names}


def engine_field(*sims: str) -> dict[str, dict[str, str]]:
    """{"engine_versions": ...} for a result of `sims`, or {} if they have no engine (so a
    kinematic result's bytes do not change)."""
    versions = engine_versions(*sims)
    return {"engine_versions": versions} if versions else {}


def make_env(sim: str, seed: int | np.random.SeedSequence = 0, **options) -> dm_env.Environment:
    """A single-trial environment: `sim` is a name in SIMULATORS ("kinematic", "mujoco").

    Options go to the simulator's factory (`rlsnac.sims.kinematic.KinematicEnv` or
    `rlsnac.sims.mujoco_crawler.load`), for example `noise=False`.
    """
    entry = simulator_entry(sim)
    allowed = entry.env_options()
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise UsageError(
            f"option(s) {', '.join(unknown)} not known for sim={sim!r}; "
            f"allowed: {', '.join(allowed)}"
        )
    return entry.make_env(as_seed_sequence(seed), **options)


def make_batch(sim: str, seeds: list[np.random.SeedSequence], noise: bool = True):
    """The batch simulator for `sim` with one env seed per trial."""
    return simulator_entry(sim).make_batch(seeds, noise=noise)

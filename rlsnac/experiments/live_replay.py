"""A trained policy replayed live in a browser (`scripts/render.py --policy RUN --watch`),
as RL Zoo's enjoy does, on MuJoCo's web viewer; then it exits.

The policy acts on one env of the simulator (the run's, by default), `steps` control steps,
each followed by `delay` s (real time is 0.4 s a step); the view shows the pose, the step
and the velocity over the last 100 steps through the same `rlsnac.training.watch` machinery
as a watched training run.

Layer: experiments.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rlsnac.experiments.videos import run_policy_actions
from rlsnac.sims.live_view import pose_of
from rlsnac.sims.registry import make_env
from rlsnac.training.watch import Feed, Watcher

#: Seconds the last pose stays on view before the server stops.
LINGER_S = 2.0


def watcher_for(policy_run: str | Path, trial: int, sim: str | None, steps: int,
                delay: float, host: str, port: int, noise: bool = True,
                seed: int = 0):  # fmt: skip
    """(act, sim, an unstarted Watcher) for trial `trial` of the run in `policy_run`."""
    act, run_sim = run_policy_actions(Path(policy_run), trial, seed)
    sim = sim or run_sim
    label = f"replay of {policy_run}, trial {trial} (trained on {run_sim})"
    watcher = Watcher(sim, "replay", 1, steps, trial=0, delay=delay, host=host, port=port,
                      noise=noise, label=label)  # fmt: skip
    return act, sim, watcher


def replay(act, sim: str, watcher: Watcher, steps: int, seed: int = 0, noise: bool = True,
           linger: float = LINGER_S) -> str:  # fmt: skip
    """Steps `act` on `sim` for `steps` control steps, feeding the started `watcher`;
    returns a one-line summary (the distance travelled)."""
    env = make_env(sim, seed=seed, noise=noise)
    ts = env.reset()
    feed = Feed(watcher.spec, 0)
    feed.flush(0, lambda: pose_of(env))
    travelled = 0.0
    for t in range(steps):
        ts = env.step(act(np.asarray(ts.observation["joint_angles"])))
        travelled += float(ts.reward)
        feed.step(t + 1, float(ts.reward), lambda: pose_of(env))
    time.sleep(max(linger, 2.0 / watcher.fps))  # the last pose reaches the view
    return (f"{watcher.label} on {sim}: {steps} steps live, travelled {travelled:.1f} cm "
            f"({travelled / steps:.2f} cm/step)")  # fmt: skip

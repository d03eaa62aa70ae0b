"""The inline executor: the units one after the other in this process.

Layer: training.
"""

from __future__ import annotations

import threading

from rlsnac.training.backend_common import RunUnit, sigint_sets


def run_inline(run_unit: RunUnit, jobs: list, bar, steps: int) -> list[dict]:
    """Runs the units one after the other in this process; Ctrl-C stops them cleanly."""
    stop = threading.Event()
    done_trials = 0

    def on_progress(i: int, t: int) -> None:
        if bar is not None and (t % 1024 == 0 or t == steps):
            bar.update(done_trials * steps + t * len(jobs[i].trial_ids) - bar.n)

    outs = []
    with sigint_sets(stop):
        for i, job in enumerate(jobs):
            out = run_unit(job, unit_index=i, stop=stop, on_progress=on_progress)
            outs.append(out)
            done_trials += len(job.trial_ids)
            if out["interrupted"]:
                break
    return outs

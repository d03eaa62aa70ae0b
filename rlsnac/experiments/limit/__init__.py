"""The physical limit: the best achievable average forward velocity (cm per control step).

`scripts/limit.py` (`rlsnac.cli.limit`) computes it for each simulator; the values
are committed in `rlsnac/data/limits.json`, so plots and training summaries can show
fractions of the limit. The modules, by layer:

The file itself is read and written by `rlsnac.core.limits_file` (`known_limit(sim)`,
`update_limits_file`), so the layers below read it without the searches. This package
imports none of its submodules, so `import rlsnac.experiments.limit` stays light:

* `graph`: pure algorithms, no robot imports: Karp's maximum mean cycle and
  average-reward relative value iteration.
* `kinematic`: the kinematic limits: the exact noise-free limit (Karp on the
  reachable graph) and `kinematic_limits`, all three numbers.
* `grid`: the noisy kinematic limit by value iteration on a joint-angle grid.
* `search`: the cross-entropy method over the paper's logistic policy class.
* `cycles`: open-loop action cycles (Lyndon words, edits, transients, settled gaits).
* `jobs`: MuJoCo episodes (`MujocoJob`) run in a process pool.
* `mujoco`: the MuJoCo limits: cycle search, replayed kinematic policies, CEM.
* `report`: the text tables printed by `scripts/limit.py`.
* `common`: what these share (the action table, seeds, mean +- s.e.);
  `progress`: stage lines, time-left estimates and bars on stderr.

The library never imports the CLI; where it rejects user input it raises
`rlsnac.core.errors.UsageError`.
"""

from rlsnac.core.limits_file import LIMITS_FILE, known_limit, update_limits_file

__all__ = ["LIMITS_FILE", "known_limit", "update_limits_file"]

#: The simulators with a limit search of their own here (each search is written for its
#: simulator's dynamics); any registered simulator can still be measured by `replay`.
SEARCHES = ("kinematic", "mujoco")

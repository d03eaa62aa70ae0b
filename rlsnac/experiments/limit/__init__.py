"""The physical limit: the best achievable average forward velocity (cm per control step).

`scripts/limit.py` (`rlsnac.cli.limit`) computes it for each simulator; the values
are committed in `rlsnac/data/limits.json`, so plots and training summaries can show
fractions of the limit. The modules, by layer:

Low level (a data reader; the training layer may import it):

* `store`: `LIMITS_FILE`, `known_limit(sim)` (the committed values), `limits_entry`
  and `update_limits_file` (write a result's summary there). This package imports
  only this module, so `import rlsnac.experiments.limit` stays light.

The "experiments" layer (the searches; import the submodules themselves):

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

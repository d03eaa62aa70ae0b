"""The limit searches: the best achievable average forward velocity (cm per control step).

`scripts/limit.py --sim SIM` runs a simulator's search (`cli.SEARCHES`); with
`--update-limits` its summary goes into the committed `rlsnac/data/limits.json`
(`store`), which the package reads (`rlsnac.core.limits_file`) and replays
(`rlsnac.experiments.limit.replay`). The modules:

* `graph`: pure algorithms, no robot imports: Karp's maximum mean cycle and
  average-reward relative value iteration.
* `kinematic`: the kinematic limits: the exact noise-free limit (Karp on the
  reachable graph) and `kinematic_limits`, all three numbers.
* `grid`: the noisy kinematic limit by value iteration on a joint-angle grid.
* `search`: the cross-entropy method over the paper's logistic policy class.
* `jobs`: MuJoCo episodes (`MujocoJob`) run in a process pool or on Ray.
* `mujoco`: the MuJoCo limits: the kinematic policies replayed, and a CEM over theta.
* `report`: the text tables printed by `scripts/limit.py`;
  `progress`: stage lines, time-left estimates and bars on stderr.
* `store`: a search's summary written into the limits file.
* `cli`: `scripts/limit.py`.

What these share with the package's replays (the action table, seeds, mean +- s.e.) is
`rlsnac.experiments.limit.common`.
"""

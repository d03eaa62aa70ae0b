"""The project's workshop: the tools that measure and describe rlsnac, outside the package.

Nothing here is installed with rlsnac (the wheel holds `rlsnac*` only); these modules run
from a checkout, through the thin `scripts/*.py` wrappers, and import rlsnac as any user
would:

* `tools.docs`: the docs' generated tables and numbers (`scripts/docs.py [--check]`);
* `tools.benchmark`: the speed table (`scripts/benchmark.py`);
* `tools.timings`: the committed timings file `renders/timings.json`, which the docs quote;
* `tools.compare_timings`: `scripts/compare.py`, the package's comparison plus
  `--write-timings` (into the timings file and the package's copy of the seconds);
* `tools.time_readme`: the README's two commands timed in a clean clone
  (`scripts/time_readme.py`);
* `tools.limit`: the limit searches, which made the committed `rlsnac/data/limits.json`,
  and writing a search's result there (`scripts/limit.py` without `--replay`/`--remeasure`;
  the package's `rlsnac.cli.limit` replays the committed limits).
"""

from pathlib import Path

#: The checkout these tools belong to (README.md, docs/, renders/, scripts/).
ROOT = Path(__file__).resolve().parent.parent

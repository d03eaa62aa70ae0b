#!/usr/bin/env python
"""Every learner on one simulator, a table and figures: `python scripts/compare.py --help`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's tools/

# The package's command (rlsnac.cli.compare), plus --write-timings into the checkout's files.
from tools.compare_timings import compare_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(compare_main())

#!/usr/bin/env python
"""The README's two commands, timed in a clean clone with a new venv:
`python scripts/time_readme.py demo test [--repeat N] [--write-timings]`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's tools/

from tools.time_readme import time_readme_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(time_readme_main())
